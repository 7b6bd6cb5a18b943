"""Independent pieces of work on a few threads, for the robot half's stages.

The kernels that dominate the plan (TOPP, splines, FK, IK, distances) are numba functions compiled
with ``nogil=True``, so threads run them on several cores at once. Only threads are used: the
workqueue threading layer numba has here aborts on parallel kernels launched from two threads, and
none of these kernels is a parallel one. Results come back in the order of the items, so what a
caller builds from them does not depend on the number of threads. ``TSPBOT_THREADS`` sets that
number (1: everything in the calling thread); the default is the machine's cores, at most 4.

On glibc, each thread that allocates gets its own malloc arena, and the pages freed in those arenas
stay resident: a 150k-point mural's plan peaked 70 MB higher with two threads than with one
(1,494,344 against 1,423,412 kB) and back at 1,417,540 kB with one arena. So before the first
threads start, the arenas are limited to one (``mallopt(M_ARENA_MAX, 1)``), unless
``MALLOC_ARENA_MAX`` is set already. The threads' large arrays are numpy's, allocated rarely; the
shared arena's lock costs them nothing measurable.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

__all__ = ["for_row_blocks", "map_threads", "thread_count"]

T = TypeVar("T")
R = TypeVar("R")

_MAX_DEFAULT = 4
_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_inside = threading.local()


def thread_count() -> int:
    """Threads :func:`map_threads` uses: ``TSPBOT_THREADS`` if set (at least 1), else the cores, at most 4."""
    env = os.environ.get("TSPBOT_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    return max(1, min(_MAX_DEFAULT, os.cpu_count() or 1))


_M_ARENA_MAX = -8  # glibc's mallopt parameter


def _one_malloc_arena() -> None:
    """Keep every thread's allocations in glibc's one main arena (see the module docstring)."""
    if not sys.platform.startswith("linux") or "MALLOC_ARENA_MAX" in os.environ:
        return
    import ctypes
    import ctypes.util

    # musl and other C libraries have no mallopt or ignore the parameter: nothing to limit
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt(_M_ARENA_MAX, 1)


def _worker(fn: Callable[[T], R], item: T) -> R:
    _inside.active = True
    try:
        return fn(item)
    finally:
        _inside.active = False


def map_threads(fn: Callable[[T], R], items: Iterable[T]) -> list[R]:
    """``[fn(x) for x in items]``, computed on up to :func:`thread_count` threads.

    ``fn`` must touch no shared mutable state. The first exception raised by a call is raised here.
    A call made from inside one of the pool's threads runs in line (no nested waiting on the pool).
    """
    items = list(items)
    n = thread_count()
    if n == 1 or len(items) < 2 or getattr(_inside, "active", False):
        return [fn(x) for x in items]
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size != n:
            if _pool is not None:
                _pool.shutdown(wait=False)
            else:
                _one_malloc_arena()
            _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="tspbot")
            _pool_size = n
        pool = _pool
    return list(pool.map(_worker, [fn] * len(items), items))


def for_row_blocks(fn: Callable[[int, int], object], n: int, *, min_rows: int = 16_384) -> None:
    """Call ``fn(lo, hi)`` on contiguous row blocks that cover ``0..n``, one block per thread.

    For elementwise kernels that write their block of a preallocated output: the result is the same
    as one call ``fn(0, n)``, and no block is smaller than ``min_rows`` (below that a thread costs more
    than it saves).
    """
    k = min(thread_count(), n // max(1, min_rows))
    if k <= 1 or getattr(_inside, "active", False):
        fn(0, n)
        return
    edges = [n * i // k for i in range(k + 1)]
    map_threads(lambda i: fn(edges[i], edges[i + 1]), range(k))
