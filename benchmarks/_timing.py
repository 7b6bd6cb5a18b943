"""Timing shared by the stage benchmarks: medians of wall and CPU time over repeats."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any


def timed(fn: Callable[[], Any], repeats: int = 1) -> tuple[Any, float, float]:
    """Call ``fn`` ``repeats`` times; return its last result, the median wall s and median CPU s.

    CPU time is ``time.process_time`` (all threads of this process), so that it can be quoted beside
    wall time on a shared machine.
    """
    walls, cpus, out = [], [], None
    for _ in range(max(1, repeats)):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return out, statistics.median(walls), statistics.median(cpus)
