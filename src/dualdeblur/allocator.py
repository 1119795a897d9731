"""Memory-allocator tuning for long runs (glibc).

DL-BMD allocates and frees many arrays of tens of megabytes per iteration
(warp-map stacks, Gram matrices, RGB CG vectors). glibc's ``malloc`` serves
blocks above its mmap threshold (128 KiB, raised dynamically to at most
32 MiB) with fresh ``mmap`` pages and returns freed heap tops to the system
above its trim threshold, so those arrays keep landing on *fresh* memory,
which the kernel must zero and map on first touch; on virtual machines that
costs up to ten times a rewrite of memory already mapped (docs/benchmarks.md,
"Speed"). :func:`tune_allocator` makes the process keep and reuse such memory.

It changes a process-wide setting, so the library never calls it on import:
the ``dualdeblur`` command does, at start; call it yourself at the start of a
script that deblurs large images.
"""

from __future__ import annotations

import ctypes
import sys

__all__ = ["tune_allocator"]

# mallopt(3) parameter numbers (glibc <malloc.h>)
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

_INT_MAX = 2**31 - 1


def tune_allocator(
    *, mmap_threshold_mib: int = 256, trim_threshold_mib: int = 1024, top_pad_mib: int = 256
) -> bool:
    """Keep freed memory for reuse instead of mapping fresh pages (glibc only).

    Parameters
    ----------
    mmap_threshold_mib : int, MiB
        Blocks up to this size come from the heap, not from ``mmap``
        (``M_MMAP_THRESHOLD``; fixing it also stops glibc's dynamic one).
    trim_threshold_mib : int, MiB
        Free memory at the top of the heap is returned to the system only
        above this (``M_TRIM_THRESHOLD``).
    top_pad_mib : int, MiB
        Extra memory requested each time the heap grows (``M_TOP_PAD``).

    Returns
    -------
    bool
        True if all three settings were applied; False where the C library
        is not glibc (macOS, Windows, musl) or refused one — nothing else
        happens then.

    Raises
    ------
    ValueError
        A value that is negative or does not fit a C ``int`` in bytes.

    Notes
    -----
    Measured on the 1280x720 speed benchmark (docs/benchmarks.md, "Speed"):
    about 0.9x the time, the MDF stage about 0.7x, peak memory unchanged
    (the peak is reached anyway; what changes is that freed blocks are
    reused instead of unmapped and mapped again).
    """
    settings = (
        ("mmap_threshold_mib", _M_MMAP_THRESHOLD, mmap_threshold_mib),
        ("trim_threshold_mib", _M_TRIM_THRESHOLD, trim_threshold_mib),
        ("top_pad_mib", _M_TOP_PAD, top_pad_mib),
    )
    for name, _, v in settings:
        if isinstance(v, bool) or not isinstance(v, int) or v < 0 or (v << 20) > _INT_MAX:
            raise ValueError(f"{name} must be an integer in [0, {_INT_MAX >> 20}] MiB, got {v!r}")
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (e.g. musl has no mallopt)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return all(mallopt(param, v << 20) == 1 for _, param, v in settings)
