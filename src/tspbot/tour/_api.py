"""Public entry points of the tour stage (re-exported by :mod:`tspbot.tour`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from tspbot.errors import ParameterError
from tspbot.tour import _crossings
from tspbot.tour._solver import TourResult, check_points, solve_native

__all__ = ["count_crossings", "solve_tour"]

_BACKENDS = ("auto", "native", "elkai")


def solve_tour(
    points: Any,
    *,
    time_limit: float | None = 5.0,
    seed: int | np.random.Generator = 0,
    closed: bool = True,
    backend: str = "auto",
    max_kicks: int | None = None,
    candidates: int = 8,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> TourResult:
    """Find a short tour (or open path) through ``points``, free of crossing edges.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Coordinates, any length unit (pixels, mm); lengths are Euclidean in that unit.
    time_limit : float or None
        Wall-clock budget in seconds, candidate lists and construction included (one-off numba
        compilation excluded; see ``stats["compile_s"]``). ``None`` stops after the first local
        optimum unless ``max_kicks`` is given.
    seed : int or numpy.random.Generator
        Seed of the kicks. Same seed and same ``max_kicks`` give the same tour on any machine.
    closed : bool
        ``True`` for a closed tour; ``False`` for an open path (the closed tour cut at its longest
        edge, then its ends re-chosen), so the path is never longer than the tour minus its longest
        edge. ``order[0]`` is the path start.
    backend : {"auto", "native", "elkai"}
        ``"native"`` is the built-in engine; ``"elkai"`` uses LKH through the optional ``elkai``
        package (academic/non-commercial licence; O(N²) setup, small N only). ``"auto"`` is native.
    max_kicks : int or None
        Exact number of kick + repair steps; when given, ``time_limit`` is not used, so the result is
        deterministic regardless of machine speed. From 5,000 points the kicks run on two disjoint
        tour ranges in two threads; the thread count is fixed, so this stays deterministic.
    candidates : int
        Candidate neighbours per point (5-16).
    progress : callable or None
        Called with ``{"kicks", "length", "elapsed_s"}`` every ~50 ms of search.

    Returns
    -------
    TourResult
        ``order`` (N,) int64 permutation, ``length``, ``closed``, ``crossings`` (0), ``seconds``,
        ``stats``.

    Raises
    ------
    ParameterError
        Malformed points or options, or an unavailable backend.
    """
    pts = check_points(points)
    if time_limit is not None and (
        not isinstance(time_limit, (int, float)) or not math.isfinite(time_limit) or time_limit < 0
    ):
        raise ParameterError(
            f"time_limit must be a finite number of seconds >= 0 or None, got {time_limit!r}"
        )
    if max_kicks is not None and (not isinstance(max_kicks, (int, np.integer)) or max_kicks < 0):
        raise ParameterError(f"max_kicks must be an integer >= 0 or None, got {max_kicks!r}")
    if not isinstance(candidates, (int, np.integer)) or not 4 <= candidates <= 32:
        raise ParameterError(f"candidates must be an integer in 4..32, got {candidates!r}")
    if backend not in _BACKENDS:
        raise ParameterError(
            f"unknown tour backend {backend!r}; choose one of {', '.join(_BACKENDS)}"
        )
    if not isinstance(seed, (int, np.integer, np.random.Generator)):
        raise ParameterError(
            f"seed must be an int or numpy.random.Generator, got {type(seed).__name__}"
        )
    if backend == "elkai":
        from tspbot.tour._backends import solve_elkai

        return solve_elkai(pts, time_limit=time_limit, seed=seed, closed=closed)
    return solve_native(
        pts,
        time_limit=time_limit,
        seed=seed,
        closed=bool(closed),
        max_kicks=max_kicks,
        progress=progress,
        candidates=int(candidates),
    )


def count_crossings(points: Any, order: Any, *, closed: bool = True) -> int:
    """Count pairs of tour edges that cross properly.

    Two non-adjacent edges cross when each one separates the endpoints of the other. Touching at one
    point (coincident points included) and collinear overlaps do not count; orientation tests use a
    relative tolerance, so nearly collinear triples count as collinear. A uniform grid keeps the cost
    near O(N) for a reasonable tour.

    Parameters
    ----------
    points : array_like, shape (N, 2)
    order : array_like, shape (N,)
        Visiting order (a permutation of ``range(N)``).
    closed : bool
        Whether the edge from the last point back to the first is part of the tour.

    Returns
    -------
    int
    """
    pts = check_points(points)
    o = np.asarray(order)
    if (
        o.ndim != 1
        or o.shape[0] != pts.shape[0]
        or (o.size and (o.min() < 0 or o.max() >= pts.shape[0]))
    ):
        raise ParameterError("order must be a permutation of range(N) with N the number of points")
    o = o.astype(np.int64)
    out = np.empty((0, 3), np.int64)
    return int(
        _crossings.find_conflicts(
            np.ascontiguousarray(pts[:, 0]),
            np.ascontiguousarray(pts[:, 1]),
            o,
            bool(closed),
            False,
            out,
        )
    )
