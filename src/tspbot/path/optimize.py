"""Both path steps for one tour: bounded simplification, then the curvature-bounded spline."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import ParameterError
from tspbot.path import _geom
from tspbot.path.smooth import (
    DEFAULT_MAX_DEVIATION_MM,
    EDGE_MIN_SIZE_R,
    Bounds,
    dedupe,
    deviation_figures,
    resolve_bounds,
    smooth,
)
from tspbot.path.simplify import check_points, simplify

__all__ = ["PathResult", "count_crossings", "optimize_path", "warm_up"]


@dataclass
class PathResult:
    """Output of :func:`optimize_path`.

    Attributes
    ----------
    kept_indices : ndarray, shape (K,), int64
        Indices into the input points of the simplified polyline (repeated points removed, then RDP); the
        spline follows it, interpolating its vertices except at rounded corners.
    points : ndarray, shape (K, 2)
        Those vertices in mm.
    beziers : ndarray, shape (M, 4, 2)
        The cubic Bézier chain the pen follows, in mm.
    stats : dict
        ``points_before``, ``points_after``, ``max_curvature_per_mm`` (at most ``kappa_eps``),
        ``max_deviation_mm`` (two-sided, between the input tour polyline and the curve sampled every
        0.1 mm), ``deviation_beyond_share`` (share of the curve's length farther than ``d_eps +
        max_deviation`` from the tour) and ``points_beyond_share`` (share of tour vertices farther than
        that from the curve). These two used the limit ``max_deviation`` alone before, which mixed the
        RDP tolerance into the figure; the curve's bound relative to the tour is ``d_eps +
        max_deviation``. The full figures, against the tour with that combined limit (``tour_*``) and
        against the simplified polyline with ``max_deviation`` (``simplified_*``): ``*_curve_max_mm``,
        ``*_curve_p99_mm``, ``*_curve_beyond_share`` (curve to polyline; share of the curve's length),
        ``*_vertex_max_mm``, ``*_vertex_p99_mm``, ``*_vertices_beyond``, ``*_vertices_beyond_share``
        (polyline vertices to the curve), ``*_max_mm``, ``*_limit_mm``; ``max_deviation_simplified_mm``
        (= ``simplified_max_mm``), ``corners_beyond_deviation`` (simplified vertices farther than
        ``max_deviation`` from the curve: the corners that could not meet both bounds),
        ``joints_adjusted_share``, ``corners_rounded``, ``corners_looped``, ``corners_tight``,
        ``corners_over_curvature`` (segments still over the bound: 0), ``dubins_connections`` (pieces
        replaced by curvature-bounded Dubins connections) and ``dubins_segments_replaced``,
        ``vertices_moved``, ``max_vertex_move_mm``, ``bounds_mm`` (the rectangle the control points
        keep to), ``segments_outside_bounds`` (0) and ``outside_bounds_mm``, ``crossings_before`` (input tour),
        ``crossings_simplified``, ``crossings_after`` (the curve), ``seconds`` and per-step times. With
        ``measure=False`` the ``tour_*`` figures and ``crossings_before`` are left out (the latter None)
        and the three tour-level keys above take the simplified polyline's figures.
    """

    kept_indices: np.ndarray
    points: np.ndarray
    beziers: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)


def count_crossings(segments: np.ndarray, *, chain: bool = False) -> int:
    """Number of properly crossing pairs among segments (S, 4) ``(x0, y0, x1, y1)`` in mm (grid, compiled).

    With ``chain``, the segments are consecutive pieces of one path and neighbours are never counted.
    """
    s = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4)
    if len(s) < 2:
        return 0
    ln = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
    return len(_geom.crossing_pairs(s, 2.0 * float(np.median(ln)) + 1e-9, chain))


def optimize_path(points: np.ndarray, *, d_eps: float = 0.5, kappa_eps: float = 2.0,
                  closed: bool = False, max_deviation: float | None = None,
                  measure: bool = True, preserve_topology: bool = True,
                  bounds: Bounds | str | None = "extent") -> PathResult:
    """Simplify a tour with RDP within ``d_eps`` and fit the curvature-bounded Bézier spline.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        Tour vertices in drawing order, mm on the canvas.
    d_eps : float
        RDP tolerance in mm (paper: 0.5).
    kappa_eps : float
        Curvature bound in 1/mm (paper: 2.0), i.e. a turning radius of at least ``1 / kappa_eps`` mm.
    closed : bool
        The tour returns to its first point.
    max_deviation : float, optional
        Bound in mm on the distance of the curve from the simplified polyline (default 0.5 mm); see
        :func:`tspbot.path.smooth`.
    measure : bool
        Compute the tour-to-curve figures (deviation, crossings before/after); about a third of the time.
    preserve_topology : bool
        Simplify without creating crossings the tour does not have (see :func:`simplify`).
    bounds : "extent", (xmin, ymin, xmax, ymax) or None
        Rectangle in mm that every control point of the curve keeps to (see :func:`tspbot.path.smooth`):
        by default the tour's own bounding box (each side at least 1.25 mm at ``kappa_eps`` = 2), so
        that the curve stays on any canvas that holds the tour; a canvas rectangle (it must hold the
        tour) gives the curve the room up to its edges; None: unbounded.

    Returns
    -------
    PathResult

    Raises
    ------
    ParameterError, InputError
        On impossible parameters or a malformed point array.
    """
    t_start = time.perf_counter()
    if not np.isfinite(d_eps) or d_eps < 0:
        raise ParameterError(f"d_eps must be a finite distance >= 0 in mm, got {d_eps!r}")
    p = check_points(points)
    if not np.isfinite(kappa_eps) or kappa_eps <= 0:
        raise ParameterError(f"kappa_eps must be a positive curvature in 1/mm, got {kappa_eps!r}")
    # of the whole tour: RDP may drop its extreme points
    box = resolve_bounds(bounds, p, min_size=EDGE_MIN_SIZE_R / float(kappa_eps))
    base = dedupe(p, closed=closed)
    q = p[base]
    t0 = time.perf_counter()
    kept = base[simplify(q, d_eps, closed=closed, preserve_topology=preserve_topology)] if len(q) else base
    t1 = time.perf_counter()
    sm = smooth(p[kept], kappa_eps, closed=closed and len(kept) > 2, max_deviation=max_deviation,
                bounds=None if box is None else tuple(box))
    t2 = time.perf_counter()
    st = sm.stats
    lim = DEFAULT_MAX_DEVIATION_MM if max_deviation is None else float(max_deviation)
    stats: dict[str, Any] = {
        "points_before": len(p),
        "points_after": len(kept),
        "d_eps_mm": float(d_eps),
        "kappa_eps_per_mm": float(kappa_eps),
        "max_curvature_per_mm": st["max_curvature_per_mm"],
        "max_deviation_simplified_mm": st["max_deviation_mm"],
        "corners_beyond_deviation": st["corners_beyond_deviation"],
        "joints_adjusted_share": st["joints_adjusted_share"],
        "corners_rounded": st["corners_rounded"],
        "corners_looped": st.get("corners_looped", 0),
        "corners_over_curvature": st.get("corners_over_curvature", 0),
        "corners_tight": st.get("corners_tight", 0),
        "dubins_connections": st.get("dubins_connections", 0),
        "dubins_segments_replaced": st.get("dubins_segments_replaced", 0),
        "vertices_moved": st.get("vertices_moved", 0),
        "max_vertex_move_mm": st.get("max_vertex_move_mm", 0.0),
        "segments": len(sm.beziers),
        "bounds_mm": None if box is None else [float(v) for v in box],
        "segments_outside_bounds": st.get("segments_outside_bounds", 0),
        "outside_bounds_mm": st.get("outside_bounds_mm", 0.0),
        "crossings_simplified": st["crossings_polyline"],
        "crossings_after": st["crossings_curve"],
        "seconds_simplify": t1 - t0,
        "seconds_smooth": t2 - t1,
    }
    stats.update({"simplified_" + k[len("deviation_"):]: v for k, v in st.items()
                  if k.startswith("deviation_") and k != "deviation_beyond_share"})
    if measure:
        fig = deviation_figures(sm.beziers, q, closed, float(d_eps) + lim, step=0.1)
        stats.update({f"tour_{k}": v for k, v in fig.items()})
        stats["max_deviation_mm"] = fig["max_mm"]
        stats["deviation_beyond_share"] = fig["curve_beyond_share"]
        stats["points_beyond_share"] = fig["vertices_beyond_share"]
        stats["crossings_before"] = count_crossings(_geom.polyline_segments(q, closed), chain=True)
    else:
        stats["max_deviation_mm"] = st["max_deviation_mm"]
        stats["deviation_beyond_share"] = st.get("deviation_beyond_share", 0.0)
        stats["points_beyond_share"] = st.get("points_beyond_share", 0.0)
        stats["crossings_before"] = None
    stats["seconds"] = time.perf_counter() - t_start
    return PathResult(kept.astype(np.int64), p[kept], sm.beziers, stats)


def warm_up() -> None:
    """Load (or compile, on the very first run) the path stage's kernels.

    A smooth loop, then stipple-like points in a random order (sharp corners, crossings, hairpins),
    so that every branch runs: corner rounding, Dubins connections, crossing checks.
    """
    t = np.linspace(0.0, 2.0 * np.pi, 120, endpoint=False)
    r = 20.0 + 3.0 * np.sin(7.0 * t)
    optimize_path(np.column_stack([50.0 + r * np.cos(t), 50.0 + r * np.sin(t)]), closed=True)
    rng = np.random.default_rng(0)
    optimize_path(rng.random((150, 2)) * 12.0, closed=False)
