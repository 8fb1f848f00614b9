"""Keep numpy's large temporaries on the heap (glibc only).

glibc serves every allocation above ``M_MMAP_THRESHOLD`` (128 KiB at start) with a fresh
``mmap``, and returns it on ``free``; a batch of 10 000 runs makes several such temporaries per
step, and on a VM each new page costs a page fault.  Raising the threshold (and the trim
threshold, so freed memory is kept) makes the closed loop about 2x faster at large batches (see
docs/guide/performance.md).  Elsewhere (macOS, musl) this is a no-op.

A process-wide setting: the command line makes it when a command starts
(:func:`slipbench._entry.run`); the library never does (a program that imports it, a notebook
or a Dask worker, keeps its allocator as it was), and may call :func:`keep_temporaries_on_heap`
itself.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

__all__ = ["keep_temporaries_on_heap"]

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_DONE = False


def keep_temporaries_on_heap(threshold: int = 32 << 20, trim: int = 1 << 30) -> bool:
    """Raise glibc's mmap threshold (max 32 MiB) and trim threshold once per process.

    Freed memory up to ``trim`` bytes stays with the process, so the trace arrays of one
    simulation are reused by the next without new page faults.  True if it took effect.
    """
    global _DONE
    if _DONE:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    ok = mallopt(_M_MMAP_THRESHOLD, threshold) == 1
    ok = mallopt(_M_TRIM_THRESHOLD, trim) == 1 and ok
    _DONE = ok
    return ok
