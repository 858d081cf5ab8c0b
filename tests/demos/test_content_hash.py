"""Demo content hashes: what a dataset holds, as one SHA-256, and the committed hashes of three small demo sets.

A failure of :func:`test_small_demo_sets_have_the_committed_content_hashes` means this
machine generates other demos than the one the hashes were committed from (see
:data:`INVESTIGATE`); the other tests check the hash itself.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dsd_bench.demos.content import (ACTION_GRID, content_hash, dataset_content_hash, quantize_action,
                                     recorded_content)
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError

#: SHA-256 of the small demo sets of :func:`_generate`, committed from one machine (``MADE_WITH``).
COMMITTED = {
    "lighttrack": "cdfbb368191511a4be09761c993b0bc18423bfb262ca0d8fd82b789294b173ec",
    "libero-spatial": "c84c8716f400e31b50b3fcf80bc816e3bcbbf6813cacc01abc874d6c70da58bc",
    "bridge": "e1fe80837da3f7607a4126728f7514f9733da2e20d5209d0169a4bbb71a5e684",
}
#: Where the committed hashes came from (the ``made_with`` of their datasets' ``content`` record).
MADE_WITH = ('{"numpy": "1.26.4", "mujoco": "3.3.0", "blas": [{"library": "openblas", "version": "0.3.30", '
             '"architecture": "SkylakeX", ...}, {"library": "openblas", "version": "0.3.23.dev", "architecture": '
             '"Cooperlake", ...}]} (AMD EPYC, AVX-512; numba 0.68.1; the env step BLAS-free, issue 28)')

INVESTIGATE = """\
The content hash is a SHA-256 over the demos' actions, (non-image) observations, rewards,
termination flags and generation settings; a different hash means this machine's scripted
demos are not the committed machine's, bit for bit (a successful demo there can fail here).
To investigate: compare `made_with` (numpy, MuJoCo, BLAS and its kernel `architecture`)
in the two datasets' dataset_statistics.json "content" block with MADE_WITH above; run
tests/experts/test_blas_independence.py (are the experts BLAS-free?) and
test_demos_are_the_same_on_another_machine here (is the env step: its delta-EEF controller,
dsd_bench/envs/core/_ik_kernels.py, its checks and rewards, dsd_bench/_exact.py?). Anything
that goes through BLAS (`@`, np.dot, np.linalg.norm of a vector, np.linalg.solve) moves the
physics by ~1e-18 under another BLAS kernel and the demos with it; so can another libm
(glibc picks FMA variants of sin/cos/exp per CPU) or another MuJoCo/numpy/numba build.
Locate the first differing step with np.flatnonzero on the two datasets' actions. If the
change is intended (the experts, the envs or the pins changed), commit the new hashes
printed below."""


def _generate(out):
    """The three small demo sets: ``{name: dataset directory}``."""
    from dsd_bench.demos.libero_style import generate_libero_dataset
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset
    from dsd_bench.demos.mixture import generate_mixture

    paths = {"lighttrack": generate_lighttrack_dataset(out / "lt", n_speeds=2, reps=1, progress=False)}
    paths["libero-spatial"] = generate_libero_dataset(out / "ls", "spatial", tasks=[0], successes_per_task=2,
                                                      split="train", progress=False)[0]
    paths["bridge"] = generate_mixture(out / "mx", datasets=["bridge"], episodes=3)["bridge"][0]
    return paths


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    return _generate(tmp_path_factory.mktemp("content"))


def test_small_demo_sets_have_the_committed_content_hashes(generated):
    got = {name: recorded_content(path)["sha256"] for name, path in generated.items()}
    made_with = json.dumps(recorded_content(generated["lighttrack"])["made_with"])
    differ = sorted(k for k in COMMITTED if got[k] != COMMITTED[k])
    assert not differ, (f"demo content hashes differ for {differ}:\n{INVESTIGATE}\n"
                        f"committed from: {MADE_WITH}\nthis machine:   {made_with}\nhashes here: "
                        + json.dumps(got, indent=1))


_OTHER_KERNEL = """
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from test_content_hash import _generate
from dsd_bench.demos.content import recorded_content
print(json.dumps({k: recorded_content(p)["sha256"] for k, p in _generate(Path(sys.argv[2])).items()}))
"""


#: Other machines, as far as one machine can play them: another OpenBLAS kernel (Prescott: no FMA, SSE3;
#: Haswell: AVX2 + FMA), numba's kernels compiled for another CPU, numpy's SIMD loops without AVX-512.
OTHER_MACHINES = {
    "prescott-blas-generic-numba": {"OPENBLAS_CORETYPE": "Prescott", "NUMBA_CPU_NAME": "generic"},
    "haswell-blas": {"OPENBLAS_CORETYPE": "Haswell"},
    "avx2-machine": {"OPENBLAS_CORETYPE": "Haswell", "NUMBA_CPU_NAME": "haswell",
                     "NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL"},
}


@pytest.mark.parametrize("machine", list(OTHER_MACHINES))
def test_demos_are_the_same_on_another_machine(generated, tmp_path, machine):
    """The env step (its delta-EEF controller: numba kernels) and the experts are BLAS-free (issue 28 item 5)."""
    env = {**os.environ, **OTHER_MACHINES[machine], "MINARI_DATASETS_PATH": str(tmp_path / "minari")}
    if "NUMBA_CPU_NAME" in env:  # numba caches per CPU name; a fresh cache compiles for the named one
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    done = subprocess.run([sys.executable, "-c", _OTHER_KERNEL, str(Path(__file__).parent), str(tmp_path)], env=env,
                          check=True, capture_output=True, text=True)
    other = json.loads(done.stdout.strip().splitlines()[-1])
    assert other == {name: recorded_content(path)["sha256"] for name, path in generated.items()}


def test_the_recorded_hash_is_the_hash_of_the_dataset_read_back(generated):
    for name, path in generated.items():
        content = recorded_content(path)
        assert content["sha256"] == dataset_content_hash(path), name
        assert content["action_grid"] == ACTION_GRID == json.loads((path / "generation.json").read_text())["action_grid"]
        assert content["made_with"]["numpy"] == np.__version__


def test_stored_actions_lie_on_the_action_grid(generated):
    import h5py

    with h5py.File(generated["libero-spatial"] / "data" / "main_data.hdf5", "r") as f:
        actions = np.concatenate([f[k]["actions"][()] for k in f])
    assert np.array_equal(actions, quantize_action(actions))
    assert not np.array_equal(actions, np.round(actions, 8))   # finer than 1e-8: the grid is 1e-9


def _episode(**change):
    ep = {"actions": np.linspace(0, 1, 14).reshape(2, 7), "rewards": np.array([0.0, 1.0]),
          "observations": {"state": np.ones((3, 7), np.float32), "instruction": np.array(["pick", "pick", "pick"]),
                           "image": np.zeros((3, 4, 4, 3), np.uint8)}}
    ep.update(change)
    return ep


def test_the_hash_sees_one_bit_of_an_action_and_of_an_observation_and_the_settings():
    base = content_hash([_episode()], {"seed": 0, "suite": "x"})
    nudged = _episode()
    nudged["actions"][1, 3] = np.nextafter(nudged["actions"][1, 3], 2.0)
    assert content_hash([nudged], {"seed": 0, "suite": "x"}) != base
    state = _episode()
    state["observations"]["state"][2, 6] = np.nextafter(np.float32(1), np.float32(2))
    assert content_hash([state], {"seed": 0, "suite": "x"}) != base
    assert content_hash([_episode()], {"seed": 1, "suite": "x"}) != base
    assert content_hash([_episode(), _episode()], {"seed": 0, "suite": "x"}) != base


def test_the_hash_ignores_key_order_byte_order_and_images():
    base = content_hash([_episode()], {"seed": 0, "suite": "x"})
    assert content_hash([_episode()], {"suite": "x", "seed": 0}) == base
    swapped = _episode(actions=_episode()["actions"].astype(">f8"))
    assert content_hash([swapped], {"seed": 0, "suite": "x"}) == base
    other_image = _episode()
    other_image["observations"]["image"] = np.full((3, 4, 4, 3), 7, np.uint8)
    assert content_hash([other_image], {"seed": 0, "suite": "x"}) == base


def test_quantize_action_snaps_noise_away_and_keeps_the_gripper():
    a = np.array([0.0123456789, -1.0, 1.0, -1e-19, 0.05])
    q = quantize_action(a)
    assert q[1:3].tolist() == [-1.0, 1.0] and q[4] == 0.05 and np.signbit(q[3]) == False  # noqa: E712
    assert np.array_equal(quantize_action(a + 1e-18), q)
    assert np.array_equal(quantize_action(a, None), a)
    assert quantize_action([0.123456], 1e-3).tolist() == [0.123]


@pytest.mark.parametrize("grid, error, match", [
    (0.0, OutOfRangeError, r"action_grid: expected 1 / n for a whole n >= 1 \(e.g. 1e-9\), received 0.0"),
    (3e-9, OutOfRangeError, r"received 3e-09"),
    (2.0, OutOfRangeError, r"received 2.0"),
    ("1e-9", ArgumentTypeError, r"action_grid: expected a float such as 1e-9 or None, received str"),
])
def test_quantize_action_refuses_a_grid_that_is_not_one_over_a_whole_number(grid, error, match):
    with pytest.raises(error, match=match):
        quantize_action([0.1], grid)


def test_content_hash_and_dataset_content_hash_refuse_what_is_not_a_demo_set(tmp_path):
    with pytest.raises(ShapeError, match=r"episode 0: expected a mapping with 'actions' and an 'observations' dict, "
                                         r"received keys \['actions'\]"):
        content_hash([{"actions": np.zeros((1, 7))}], {})
    with pytest.raises(ArgumentTypeError, match=r"path: expected a Minari dataset directory \(with data/\), received"):
        dataset_content_hash(tmp_path)
