"""``dsd_bench._threads``: recorded work runs on one BLAS thread, whatever the environment asks for."""

import os
import subprocess
import sys
import textwrap

import numpy as np
from threadpoolctl import threadpool_info

from dsd_bench._threads import one_blas_thread, one_torch_thread, single_thread_blas


def _blas_threads():
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


def test_the_decorator_limits_blas_inside_and_gives_the_callers_limit_back():
    outside = _blas_threads()
    inner = one_blas_thread(_blas_threads)
    assert inner() == [1] and inner.__name__ == "_blas_threads"
    assert _blas_threads() == outside
    with single_thread_blas():
        assert _blas_threads() == [1]
    assert _blas_threads() == outside


def test_an_episode_runs_torch_on_one_thread_and_gives_the_callers_count_back():
    import pytest

    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with one_torch_thread():
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


_GENERATE = textwrap.dedent("""
    import sys, h5py, numpy as np
    from dsd_bench.demos.libero_style import generate_libero_dataset
    path, kept, _ = generate_libero_dataset(sys.argv[1], "spatial", tasks=[0], successes_per_task=2, split="train",
                                            progress=False)
    with h5py.File(f"{path}/data/main_data.hdf5", "r") as f:
        np.save(sys.argv[2], np.concatenate([f[f"episode_{i}/actions"][()] for i in range(kept)]))
""")


def test_scripted_demos_are_bit_identical_under_any_blas_thread_count(tmp_path):
    # before the pin, two OpenBLAS threads moved these actions by ~1e-18 (and, over 500 demos, made one fail)
    arrays = []
    for threads in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "MINARI_DATASETS_PATH": str(tmp_path / f"m{threads}")}
        subprocess.run([sys.executable, "-c", _GENERATE, str(tmp_path / f"d{threads}"), str(tmp_path / f"{threads}.npy")],
                       env=env, check=True, capture_output=True)
        arrays.append(np.load(tmp_path / f"{threads}.npy"))
    assert arrays[0].shape[0] > 50 and np.array_equal(arrays[0], arrays[1])
