"""Two settings of the process that make Ipopt's linear algebra cheaper; airspring's commands apply them.

Both were measured on the article's case (``docs/performance.md``, "Third pass"),
alternated in separate processes, and both concern how MUMPS, Ipopt's linear
solver, gets its memory and its threads; neither changes a number it computes.

* **Freed memory stays with the process.** MUMPS allocates its factor storage
  afresh for every factorisation, tens of megabytes at a time. glibc serves a
  block that large by ``mmap`` and gives it back by ``munmap`` when freed, so
  every factorisation page-faults its storage in again (245,000 minor faults in
  one identification, 2 s of system time). :func:`keep_freed_memory` raises
  glibc's mmap and trim thresholds (``mallopt``) to 1 GiB, so such blocks come
  from the heap and are reused: the solve took 0.88 times as long. The price
  is memory held after it is freed: the default run's peak resident memory is
  393 MB against 342 MB. On a system without glibc nothing is changed.
* **One BLAS thread.** The KKT matrix is block-banded; its dense fronts are too
  small for a second OpenBLAS thread to pay, and on two cores that thread takes
  the core the helper process (the passive car's simulations, the figures) or a
  second multistart worker needs. :func:`single_blas_thread` sets
  ``OPENBLAS_NUM_THREADS=1`` unless the user set it: the solve takes as long,
  with a third less CPU time. It acts only if set before CasADi loads its
  linear solver, which the commands do first thing.

A program that uses airspring as a library can call :func:`prepare_process`
itself; importing airspring changes nothing in the process.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

__all__ = ["prepare_process", "keep_freed_memory", "single_blas_thread"]

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_THRESHOLD = 1 << 30


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds to 1 GiB (module notes); True if it was done."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, _THRESHOLD))


def single_blas_thread() -> bool:
    """``OPENBLAS_NUM_THREADS=1`` unless already set (module notes); True if it was set here."""
    if "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return True


def prepare_process() -> None:
    """Both settings; airspring's commands call it before anything is solved."""
    single_blas_thread()
    keep_freed_memory()
