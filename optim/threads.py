"""One BLAS thread for the nonconvex design steps, so their result does not depend on the machine's
thread count.

The fixed-order LMI sequence and the full-model refinement (:mod:`optim.refine`) are local methods
on nonconvex problems: a difference of one unit in the last place of an eigendecomposition can
send them to another local optimum.  OpenBLAS splits its work differently with one thread and with
two, so the same design gave 16.07 / 16.20 / 15.85 % with one thread and 17.16 / 16.95 / 13.22 %
with two on ieee50-thesis (docs/validation.md section 2).  :func:`one_blas_thread` pins the BLAS
pools (numpy's and scipy's OpenBLAS, MKL, BLIS: whatever ``threadpoolctl`` finds) to one thread for
the call and restores them after it.  On the design's small dense matrices (up to a few hundred
states) one thread is not slower.
"""
from __future__ import annotations

import functools

from threadpoolctl import threadpool_limits


def one_blas_thread(func):
    """Decorate ``func`` to run with every BLAS pool limited to one thread.

    Parameters
    ----------
    func : callable
        The function; its signature and docstring are kept (``functools.wraps``).

    Returns
    -------
    callable
        ``func`` run inside ``threadpoolctl.threadpool_limits(limits=1, user_api="blas")``; the
        caller's thread counts are restored on return and on an exception.
    """
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return func(*args, **kwargs)
    return wrapper
