"""What every local process pool of the package shares (``experiments.iter_cases``, the sweep's local backend,
``tune``'s runner): numpy's own threads off while the pool runs, and a stop that does not wait for running work.
"""
from __future__ import annotations

import os

BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads() -> dict:
    """One BLAS/OpenMP thread in the processes started from now on (threads inside numpy would only fight the
    pool's processes for the cores), unless the user set them; returns what to give :func:`restore_blas_threads`."""
    saved = {k: os.environ.get(k) for k in BLAS_THREAD_VARS}
    for k in BLAS_THREAD_VARS:
        os.environ.setdefault(k, "1")
    return saved


def restore_blas_threads(saved: dict) -> None:
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)


def stop_pool(pool) -> None:
    """Shut ``pool`` down without waiting: batches not started are cancelled, running workers terminated."""
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()
