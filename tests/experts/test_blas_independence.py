"""The scripted experts' actions depend on the observations only, not on the BLAS kernel of the machine.

Each expert runs one episode here; the recorded observations are then fed, in order,
to a fresh expert in a subprocess that forces another OpenBLAS kernel
(``OPENBLAS_CORETYPE``: Prescott has no fused multiply-add, Haswell has AVX2 and FMA),
and the actions must be the same bits. Before :mod:`dsd_bench._exact`, the
experts' ``numpy.linalg.norm`` and ``@`` went through BLAS and differed in the last bit.
"""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from dsd_bench.experts.protocol import TaskInfo

KERNELS = ("Prescott", "Haswell")
# (expert factory source, its TaskInfo arguments, env id or None, env kwargs, reset options)
CASES = {
    "libero-spatial-0": ("from dsd_bench.experts.libero import LiberoSpatialScriptedPolicy as P; p = P()",
                         ("libero-spatial", 0, "", 0), "DSD/LIBERO-Spatial-v0", {"init_state": 0}),
    "libero-long-9-microwave": ("from dsd_bench.experts.libero import LiberoLongScriptedPolicy as P; p = P()",
                                ("libero-long", 9, "", 0), "DSD/LIBERO-Long-v1", {"init_state": 0}),
    "bridge-0": ("from dsd_bench.experts.bridge import BridgeScriptedPolicy as P; p = P()",
                 ("bridge", 0, "", 0), "DSD/Bridge-v0", {"init_state": 0}),
    "lighttrack-styled": ("from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy as P; "
                          "from dsd_bench.experts.tracker import OperatorStyle; p = P(style=OperatorStyle())",
                          ("lighttrack", 0, "trace", 3), "DSD/LightTrack-v0", None),
}

_REPLAY = textwrap.dedent("""
    import sys, numpy as np
    from threadpoolctl import threadpool_info
    from dsd_bench.experts.protocol import TaskInfo
    data = np.load(sys.argv[1], allow_pickle=False)
    arch = [i.get("architecture") for i in threadpool_info() if i["user_api"] == "blas"]
    out = {"architecture": np.array(arch)}
    for case in data["cases"]:
        ns = {}
        exec(str(data[f"{case}/factory"]), ns)
        p = ns["p"]
        suite, task_id, task, seed = data[f"{case}/task"]
        p.reset(TaskInfo(str(suite), int(task_id), str(task), seed=int(seed)))
        keys = [k.rsplit("/", 1)[1] for k in data.files if k.startswith(f"{case}/obs/")]
        n = len(data[f"{case}/obs/state"])
        out[case] = np.stack([np.asarray(p.act({k: data[f"{case}/obs/{k}"][t] for k in keys}), float)
                              for t in range(n)])
    np.savez(sys.argv[2], **out)
""")


def _episode(case):
    """Run the expert of ``case`` here: ``(observations {key: (T, ...)}, actions (T, k, 7))``."""
    import gymnasium as gym

    import dsd_bench  # noqa: F401  (registers the ids)

    factory, task, env_id, options = CASES[case]
    ns = {}
    exec(factory, ns)
    policy = ns["p"]
    policy.reset(TaskInfo(*task[:3], seed=task[3]))
    env = gym.make(env_id, **({} if env_id == "DSD/LightTrack-v0" else {"obs_mode": "state"}))
    obs, _ = env.reset(seed=task[3], options=options)
    keys = [k for k in obs if k != "instruction"]
    frames, actions = {k: [] for k in keys}, []
    for _ in range(600):
        for k in keys:
            frames[k].append(np.asarray(obs[k]))
        actions.append(np.asarray(policy.act(obs), float))
        obs, _, terminated, truncated, _ = env.step(actions[-1][0])
        if terminated or truncated:
            break
    env.close()
    return {k: np.asarray(v) for k, v in frames.items()}, np.asarray(actions)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("experts") / "episodes.npz"
    arrays, actions = {"cases": np.array(list(CASES))}, {}
    for case, (factory, task, _, _) in CASES.items():
        obs, actions[case] = _episode(case)
        arrays[f"{case}/factory"] = np.array(factory)
        arrays[f"{case}/task"] = np.array([str(x) for x in task])
        arrays.update({f"{case}/obs/{k}": v for k, v in obs.items()})
    np.savez(path, **arrays)
    return path, actions


def _openblas_dynamic():
    return any(i["internal_api"] == "openblas" and i.get("architecture") for i in threadpool_info())


@pytest.mark.skipif(not _openblas_dynamic(), reason="numpy's BLAS is not a run-time dispatching OpenBLAS")
@pytest.mark.parametrize("kernel", KERNELS)
def test_every_expert_acts_the_same_bits_under_another_blas_kernel(recorded, kernel, tmp_path):
    path, actions = recorded
    env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
    subprocess.run([sys.executable, "-c", _REPLAY, str(path), str(tmp_path / "out.npz")], env=env, check=True,
                   capture_output=True)
    replay = np.load(tmp_path / "out.npz")
    assert list(replay["architecture"]) == [kernel], "OPENBLAS_CORETYPE was not honoured; the test compares nothing"
    for case, expected in actions.items():
        assert len(expected) > 20, case
        differ = np.flatnonzero((replay[case] != expected).any(axis=(1, 2)))
        assert not len(differ), (f"{case}: under the {kernel} BLAS kernel the expert's action differs from this "
                                 f"machine's first at step {differ[0]} of {len(expected)} (max |diff| "
                                 f"{np.abs(replay[case] - expected).max():.3g}): something in its action path goes "
                                 "through BLAS (np.linalg.norm of a vector, np.dot, @); use dsd_bench._exact")
