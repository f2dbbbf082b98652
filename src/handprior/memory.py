"""Memory settings for handprior's processes: keep what was touched, skip transparent huge pages.

Two measured costs on the reference machine (a 2-core VM; ``benchmarks/memory_faults.py``):

* **First touch of a transparent huge page can be very slow.** NumPy asks the kernel for huge pages (``madvise``)
  for every array of 4 MB or more. Filling a fresh 512 MB array that way took 7.3–7.4 s whenever the kernel had
  to find new huge pages (0.08 s when another process had just freed some), against 0.23 s every time with
  ordinary 4 KB pages; decoding a training dataset (one 0.5 GB array per camera) took 15 s (H) and 41 s (W)
  with huge pages, 8 s and 23 s without.
* **Freed memory goes back to the OS and is faulted in again.** A training step allocates and frees ~20 MB in
  blocks of 0.1–8 MB; by default glibc serves such blocks with ``mmap`` and unmaps them when freed (or trims the
  heap top), so each step faults the same memory in again: 1.09× slower steps on one thread, and 456 against 545
  samples/s for the two-worker W step (~4,600 page faults a step in the worker process, against ~500).

:func:`configure_process_memory` turns both off for this process and, through the environment, for every process
it starts (worker processes read ``NUMPY_MADVISE_HUGEPAGE`` when they import NumPy and glibc reads the
``MALLOC_*_`` variables at start-up). Off glibc the malloc part does nothing.
"""

from __future__ import annotations

import ctypes
import functools
import os

MMAP_THRESHOLD = 32 << 20
"""Blocks below this many bytes come from the heap, not from their own ``mmap`` (glibc's maximum)."""
TRIM_THRESHOLD = 1 << 30
"""Free memory at the heap top kept before glibc returns it to the OS, bytes."""
TOP_PAD = 64 << 20
"""Extra bytes glibc takes from the OS whenever the heap grows."""

MEMORY_ENV = {
    "NUMPY_MADVISE_HUGEPAGE": "0",
    "MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD),
    "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD),
    "MALLOC_TOP_PAD_": str(TOP_PAD),
}
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # glibc's mallopt parameters (malloc.h)


@functools.cache  # once per process: the CLI, the trainer and every episode of an in-process worker call it
def configure_process_memory() -> None:
    """Apply :data:`MEMORY_ENV`'s settings to this process now and export them to its future children."""
    os.environ.update(MEMORY_ENV)
    import numpy as np

    core = getattr(np, "_core", None) or np.core  # NumPy 2 / 1
    set_hugepage = getattr(core.multiarray, "_set_madvise_hugepage", None)
    if set_hugepage is not None:
        set_hugepage(False)
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library already loaded into this process
    except (OSError, AttributeError):  # not glibc
        return
    for option, value in ((_M_MMAP_THRESHOLD, MMAP_THRESHOLD), (_M_TRIM_THRESHOLD, TRIM_THRESHOLD),
                          (_M_TOP_PAD, TOP_PAD)):
        mallopt(option, value)
