"""BLAS threads for small matrices.

flexarm's matrices are small (at most about 100 × 100). Handed to a pool of BLAS threads they cost more than
they save, and on a loaded machine a thread that is not scheduled at once stalls the call: measured on this
project's 2-core machine with OpenBLAS's default of 2 threads, ``scipy.linalg.expm`` of the 17-state arm model
took 29 ms instead of 0.03 ms with one thread. Batch computations (robustness checks, the locus, the
regulator's identification) hold BLAS to one thread while they run, through ``threadpoolctl``.

The same holds for reproducibility: OpenBLAS may split a product between its threads and sum the parts in
another order, so the same computation can differ in its last bits between one thread and two. Every design
(``design_model``, ``design_lqg``) and every campaign trial (``flexarm.sweep.run_trial``) runs on one BLAS
thread, wherever it runs (in-process, a local worker process, a Dask worker) and whatever BLAS threading the
calling process has: on one machine the same trial gives the same row bit for bit.
"""

from __future__ import annotations

import contextlib
import functools

from threadpoolctl import ThreadpoolController

__all__ = ["blas_controller", "one_blas_thread", "single_blas_thread"]


@functools.lru_cache(maxsize=1)
def blas_controller() -> ThreadpoolController:
    """The BLAS libraries of this process (numpy's and scipy's), found once."""
    return ThreadpoolController()


def one_blas_thread(n: int | None = 1) -> contextlib.AbstractContextManager:
    """A context in which BLAS uses at most ``n`` threads (None: leave the process's setting)."""
    return contextlib.nullcontext() if n is None else blas_controller().limit(limits=n, user_api="blas")


def single_blas_thread(func):
    """Decorator: run ``func`` with BLAS on one thread (``one_blas_thread``)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with one_blas_thread():
            return func(*args, **kwargs)

    return wrapper
