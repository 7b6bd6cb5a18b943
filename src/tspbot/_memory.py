"""Handing freed memory back to the system between the large steps of a run."""

from __future__ import annotations

import contextlib
import gc
import sys

__all__ = ["release_memory"]


def release_memory() -> None:
    """Give the memory a finished step freed back to the system (a step's temporaries are freed,
    but the C allocator keeps the pages for the next request; the robot half of a mural would
    otherwise hold each step's high-water mark to the end)."""
    gc.collect()
    if sys.platform.startswith("linux"):
        import ctypes
        import ctypes.util

        # another C library (musl) has no malloc_trim: nothing to trim
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim(0)
