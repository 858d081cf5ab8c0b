"""Headless camera rendering and pinhole projection for the core scenes.

:class:`CameraRenderer` wraps :class:`mujoco.Renderer` with the costly visual flags
off (shadows, reflections, skybox, haze; software EGL rendering spends most of its
time on shadows). ``MUJOCO_GL`` defaults to ``egl`` (set by
:mod:`dsd_bench.envs.core` when it is imported before :mod:`mujoco`).

:func:`camera_intrinsics` and :func:`project_points` map world points to pixel
coordinates ``(u, v)``: ``u`` the column (left to right) and ``v`` the row (top to
bottom) of the rendered image, pixel centres at integers + 0.5.

Every live :class:`CameraRenderer` is closed by an ``atexit`` hook that runs before
MuJoCo's own EGL teardown, so a script that never calls ``env.close()`` still exits
without "Exception ignored" tracebacks from renderers garbage-collected after EGL.

>>> import mujoco, numpy as np
>>> model = mujoco.MjModel.from_xml_string(
...     '<mujoco><worldbody><camera name="c" pos="0 0 1" fovy="90"/></worldbody></mujoco>')
>>> data = mujoco.MjData(model)
>>> mujoco.mj_forward(model, data)
>>> K = camera_intrinsics(model, model.camera("c").id, width=64, height=64)
>>> project_points(np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0]]), data.cam_xpos[0],
...                data.cam_xmat[0].reshape(3, 3), K)
array([[32., 32.],
       [48., 16.]])
"""

from __future__ import annotations

import atexit
import weakref

import mujoco
import numpy as np

from dsd_bench import _exact
__all__ = ["CameraRenderer", "camera_intrinsics", "project_points"]

_OFF_FLAGS = ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG", "mjRND_HAZE")


def camera_intrinsics(model: mujoco.MjModel, camera_id: int, width: int, height: int) -> np.ndarray:
    """3x3 pinhole matrix ``K`` of a fixed camera rendered at ``width`` x ``height``.

    MuJoCo's ``fovy`` is the vertical field of view; pixels are square.
    """
    f = 0.5 * height / np.tan(np.deg2rad(model.cam_fovy[camera_id]) / 2)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


def project_points(points, cam_pos, cam_rot, intrinsics) -> np.ndarray:
    """``(..., 3)`` world points -> ``(..., 2)`` pixel ``(u, v)`` (MuJoCo cameras look along -z, y up)."""
    rel = np.asarray(points, float) - cam_pos
    pc = _exact.dot(rel[..., None, :], np.asarray(cam_rot, float).T)  # world -> camera frame, rel @ cam_rot
    depth = -pc[..., 2]
    u = intrinsics[0, 0] * pc[..., 0] / depth + intrinsics[0, 2]
    v = intrinsics[1, 2] - intrinsics[1, 1] * pc[..., 1] / depth
    return np.stack([u, v], axis=-1)


_LIVE: "weakref.WeakSet[CameraRenderer]" = weakref.WeakSet()
_HOOKED = False


def _close_live_renderers() -> None:
    """Close every renderer still open (the ``atexit`` hook; safe to call at any time)."""
    for renderer in list(_LIVE):
        try:
            renderer.close()
        except Exception:  # noqa: BLE001 -- interpreter exit: nothing left to report to
            pass


def _track(renderer: "CameraRenderer") -> None:
    # Registered after the first GL context exists: atexit runs hooks last-in first-out, so this
    # one runs before the eglTerminate that MuJoCo's EGL backend registers when it opens the display.
    global _HOOKED
    _LIVE.add(renderer)
    if not _HOOKED:
        atexit.register(_close_live_renderers)
        _HOOKED = True


class CameraRenderer:
    """Renders one camera of ``model`` to ``(height, width, 3)`` uint8 arrays."""

    def __init__(self, model: mujoco.MjModel, camera: str | int, width: int, height: int):
        self.camera = model.camera(camera).id if isinstance(camera, str) else int(camera)
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        _track(self)
        flags = self._renderer.scene.flags
        for name in _OFF_FLAGS:
            flags[getattr(mujoco.mjtRndFlag, name)] = False

    def render(self, data: mujoco.MjData) -> np.ndarray:
        self._renderer.update_scene(data, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _LIVE.discard(self)
