"""One thread per worker process (DESIGN: N workers scale to N cores).

llvmpipe, BLAS and OpenMP read their thread counts from the environment when they load, so
:data:`SINGLE_THREAD_ENV` must be set before mujoco, numpy's BLAS or torch is imported in a worker.
"""

from __future__ import annotations

import os

SINGLE_THREAD_ENV = {"LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def make_single_threaded(torch_too: bool = True) -> None:
    """Limit this process to one thread of rasterising and BLAS work (and of torch, if it is installed)."""
    os.environ.update(SINGLE_THREAD_ENV)
    if not torch_too:
        return
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)
