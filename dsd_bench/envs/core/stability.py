"""MuJoCo's instability resets, which the envs turn into the end of an episode.

When a position, velocity or acceleration is NaN, infinite or beyond ``mjMAXVAL`` (a
policy that jams an object into the table can cause it), ``mj_step`` prints
"simulation is unstable", counts an ``mjWARN_BADQPOS``, ``BADQVEL`` or ``BADQACC``
warning and resets the state to the model's defaults:
objects jump back to their initial poses. An episode that went on from there would
be scored on a scene the policy never brought about, so the contact-rich envs
(LIBERO-style, Bridge) end it: ``terminated``, no success,
``info["sim_unstable"] = True``; the harness records it as ``sim_unstable``.

>>> import mujoco, numpy as np
>>> model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body>"
...                                        "</worldbody></mujoco>")
>>> data = mujoco.MjData(model)
>>> seen = instability_count(data)
>>> data.qvel[:] = np.inf
>>> mujoco.mj_step(model, data)
>>> instability_count(data) > seen, bool(np.isfinite(data.qvel).all())
(True, True)
"""

from __future__ import annotations

import mujoco

__all__ = ["instability_count", "InstabilityCounter"]


_RESETTING = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
_B0, _B1, _B2 = (int(w) for w in _RESETTING)


def instability_count(data) -> int:
    """How many times MuJoCo has found a bad position, velocity or acceleration (and reset the state) in
    ``data`` so far."""
    return sum(int(data.warning[w].number) for w in _RESETTING)


class InstabilityCounter:
    """:func:`instability_count` of one ``MjData``, read through a view of its warning counters made once.

    The view is live (it follows every ``mj_step`` and ``mj_resetData`` of that ``data``); an env calls
    the counter after each step instead of building the three warning structs again.

    >>> import numpy as np
    >>> model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body>"
    ...                                        "</worldbody></mujoco>")
    >>> data = mujoco.MjData(model)
    >>> counter = InstabilityCounter(data)
    >>> data.qvel[:] = np.inf
    >>> mujoco.mj_step(model, data)
    >>> counter(), instability_count(data)
    (1, 1)
    """

    def __init__(self, data):
        self.data = data
        self._number = data.warning.number

    def __call__(self) -> int:
        n = self._number
        return int(n[_B0]) + int(n[_B1]) + int(n[_B2])
