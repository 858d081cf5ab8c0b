"""One BLAS thread for work whose numbers are recorded (internal).

The BLAS thread count changes the float summation order of small solves and
products, so a scripted demo or an episode would depend on ``OPENBLAS_NUM_THREADS``
(or on the number of cores): measured here, a LIBERO-style demo's actions differ by
1e-18 between one and two threads, and contact-rich rollouts amplify that until a
demo fails. Demo generation, training and every episode therefore run with one BLAS
thread, whatever the environment says; idle BLAS threads would also spin and steal
the other workers' cores.

The pin fixes the thread count, not the BLAS *kernel*, which OpenBLAS picks per CPU
(``threadpoolctl``'s ``architecture``: Cooperlake, SkylakeX, Haswell, Zen, ...): the
kernels fuse multiply-adds or not and sum in other orders, so the same product differs
in its last bit from one CPU family to another. The scripted experts therefore keep
BLAS out of their action path (:mod:`dsd_bench._exact`), the demo generators
snap the commanded actions to a 1e-9 grid and record each dataset's content hash
(:mod:`dsd_bench.demos.content`). The env's delta-EEF controller still solves its IK
through BLAS (``dsd_bench/envs/core/controller.py``), so demos can still differ
between CPU families; ``tests/demos/test_content_hash.py`` fails loudly where they do.

>>> import numpy as np
>>> with single_thread_blas():
...     float(np.ones((3, 3)) @ np.ones(3) @ np.ones(3))
9.0
"""

from __future__ import annotations

__all__ = ["single_thread_blas", "one_blas_thread", "one_torch_thread"]


def single_thread_blas():
    """Limit BLAS to one thread in this process; returns the limiter, a context manager whose exit (or
    ``restore()``) undoes it."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def one_blas_thread(fn):
    """Decorator: ``fn`` runs under :func:`single_thread_blas` (and the caller's limit is back afterwards)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with single_thread_blas():
            return fn(*args, **kwargs)

    return wrapper


class one_torch_thread:
    """Context manager: torch's intra-op pool at one thread while an episode plays, the caller's count after.

    A policy's forward pass splits its sums over torch's threads, so its last bits (and, rarely, a token) would
    depend on the core count; and a small model is slower on several threads than on one (measured here, the
    reference VLA's forward: 150 ms on the 2 threads of a loaded 2-core machine, 7 ms on one). Nothing happens when
    torch is not imported.

    >>> with one_torch_thread():
    ...     pass
    """

    def __enter__(self):
        import sys

        self._torch = sys.modules.get("torch")
        self._before = None
        if self._torch is not None:
            self._before = self._torch.get_num_threads()
            if self._before != 1:
                self._torch.set_num_threads(1)
        return self

    def __exit__(self, *exc):
        if self._torch is not None and self._before not in (None, 1):
            self._torch.set_num_threads(self._before)
        return False
