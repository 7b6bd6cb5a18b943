"""Optional external backends behind :func:`tspbot.tour.solve_tour`."""

from __future__ import annotations

import time

import numpy as np

from tspbot.errors import ParameterError
from tspbot.tour import _crossings
from tspbot.tour._solver import TourResult, path_length

__all__ = ["elkai_available", "solve_elkai"]


def elkai_available() -> bool:
    """Whether the optional ``elkai`` package (LKH, academic/non-commercial licence) is importable."""
    try:
        import elkai  # noqa: F401
    except ImportError:
        return False
    return True


def solve_elkai(
    points: np.ndarray, *, time_limit: float | None, seed: int | np.random.Generator, closed: bool
) -> TourResult:
    """Solve with LKH through ``elkai``, then untangle and cut as the native engine does.

    ``elkai`` has no time limit of its own; its number of runs is 1 and ``time_limit`` is only reported.
    """
    try:
        import elkai
    except ImportError as exc:
        raise ParameterError(
            "backend 'elkai' needs the optional package: pip install 'elkai>=2'"
        ) from exc
    t0 = time.perf_counter()
    n = points.shape[0]
    if n <= 3:
        order = np.arange(n, dtype=np.int64)
    else:
        cities = elkai.Coordinates2D(
            {i: (float(px), float(py)) for i, (px, py) in enumerate(points)}
        )
        route = list(cities.solve_tsp(runs=1))
        if len(route) == n + 1 and route[0] == route[-1]:
            route = route[:-1]
        order = np.asarray(route, dtype=np.int64)
    x = np.ascontiguousarray(points[:, 0])
    y = np.ascontiguousarray(points[:, 1])
    fixes, remaining = _crossings.untangle(x, y, order, True, 200) if n >= 4 else (0, 0)
    if not closed and n >= 2:
        nxt = np.roll(order, -1)
        cut = int(np.argmax(np.hypot(x[order] - x[nxt], y[order] - y[nxt])))
        order = np.roll(order, -(cut + 1))
        if n >= 4:
            f2, remaining = _crossings.untangle(x, y, order, False, 200)
            fixes += f2
    stats = {
        "backend": "elkai",
        "n": n,
        "crossings_fixed": int(fixes),
        "time_limit": time_limit,
        "seed_ignored": True,
    }
    _ = seed
    return TourResult(
        order=order,
        length=path_length(points, order, closed),
        closed=closed,
        crossings=int(remaining),
        seconds=time.perf_counter() - t0,
        stats=stats,
    )
