"""One BLAS thread for work whose numbers are recorded (internal).

The BLAS thread count changes the float summation order of small solves and
products, so a scripted demo or an episode would depend on ``OPENBLAS_NUM_THREADS``
(or on the number of cores): measured here, a LIBERO-style demo's actions differ by
1e-18 between one and two threads, and contact-rich rollouts amplify that until a
demo fails. Demo generation, training and every episode therefore run with one BLAS
thread, whatever the environment says; idle BLAS threads would also spin and steal
the other workers' cores.

>>> import numpy as np
>>> with single_thread_blas():
...     float(np.ones((3, 3)) @ np.ones(3) @ np.ones(3))
9.0
"""

from __future__ import annotations

__all__ = ["single_thread_blas", "one_blas_thread"]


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
