"""Curvature-bounded cubic Bézier splines through simplified tours (canvas mm, curvature in 1/mm)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import ParameterError
from tspbot.path import _bezier_kernels, _geom
from tspbot.path._spline_fit import smooth_polyline
from tspbot.path.simplify import check_points

__all__ = ["EDGE_MIN_SIZE_R", "SmoothResult", "bezier_curvature", "dedupe", "max_curvature",
           "resolve_bounds", "smooth"]

DEFAULT_MAX_DEVIATION_MM = 0.5
#: Least side of an ``"extent"`` box, in turning radii 1 / kappa_eps: a loop's control points need
#: 2 x 1.15 x 1.02 r across.
EDGE_MIN_SIZE_R = 2.5
#: How far (mm) input points may lie outside given bounds (float rounding of canvas mapping).
_BOUNDS_INPUT_TOL = 1e-6

Bounds = tuple[float, float, float, float]


def resolve_bounds(bounds: Bounds | str | None, points: np.ndarray, *,
                   min_size: float = 0.0) -> np.ndarray | None:
    """The rectangle ``(xmin, ymin, xmax, ymax)`` in mm that a curve through ``points`` must keep to.

    ``"extent"``: the points' own bounding box (inside any canvas that holds them), each side grown
    about its centre to at least ``min_size`` mm (a turn of radius r needs 2 r across; only a drawing
    thinner than that gets a box beyond its points); ``None``: no bound; a 4-sequence: that rectangle,
    which must hold every point.

    Raises
    ------
    ParameterError
        For anything else, an empty or non-finite rectangle, or points outside it.
    """
    if bounds is None:
        return None
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if isinstance(bounds, str):
        if bounds != "extent":
            raise ParameterError(f"bounds must be 'extent', None or (xmin, ymin, xmax, ymax) in mm, "
                                 f"got {bounds!r}")
        if not len(p):
            return None
        lo, hi = p.min(axis=0), p.max(axis=0)
        grow = np.maximum(float(min_size) - (hi - lo), 0.0) / 2.0
        return np.concatenate([lo - grow, hi + grow])
    try:
        b = np.asarray(bounds, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"bounds must be (xmin, ymin, xmax, ymax) in mm, got {bounds!r}") from None
    if b.shape != (4,) or not np.isfinite(b).all() or b[0] > b[2] or b[1] > b[3]:
        raise ParameterError(f"bounds must be a finite (xmin, ymin, xmax, ymax) in mm with xmin <= xmax "
                             f"and ymin <= ymax, got {bounds!r}")
    if len(p):
        out = ((p[:, 0] < b[0] - _BOUNDS_INPUT_TOL) | (p[:, 0] > b[2] + _BOUNDS_INPUT_TOL)
               | (p[:, 1] < b[1] - _BOUNDS_INPUT_TOL) | (p[:, 1] > b[3] + _BOUNDS_INPUT_TOL))
        if out.any():
            k = int(np.flatnonzero(out)[0])
            raise ParameterError(f"point ({p[k, 0]:.3f}, {p[k, 1]:.3f}) mm lies outside the bounds "
                                 f"x {b[0]:g}..{b[2]:g}, y {b[1]:g}..{b[3]:g} mm")
    # points on an edge within the tolerance count as on it
    return np.concatenate([np.minimum(b[:2], p.min(axis=0)) if len(p) else b[:2],
                           np.maximum(b[2:], p.max(axis=0)) if len(p) else b[2:]])


@dataclass
class SmoothResult:
    """Output of :func:`smooth`.

    Attributes
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Cubic Bézier chain in mm; segment ``i`` ends where segment ``i + 1`` starts (and, for a closed
        path, the last ends where the first starts).
    stats : dict
        ``max_curvature_per_mm`` (at most ``kappa_eps``; 65 samples per segment, 257 for the segments
        within 1 % of the bound, 0.5 % for the Dubins arcs, whose curvature is 0.992 ``kappa_eps``),
        ``max_deviation_mm`` (two-sided, curve sampled every 0.2 mm, to the input polyline), ``deviation_beyond_share`` (share of the curve's length farther than
        ``max_deviation`` from the polyline), ``points_beyond_share`` (share of the polyline's vertices
        farther than that from the curve) and ``corners_beyond_deviation`` (their number: the corners
        that could not meet both bounds); the full figures as ``deviation_*`` (see the contract in
        :func:`smooth`): ``deviation_curve_max_mm``, ``deviation_curve_p99_mm``,
        ``deviation_curve_beyond_share``, ``deviation_vertex_max_mm``, ``deviation_vertex_p99_mm``,
        ``deviation_vertices_beyond``, ``deviation_vertices_beyond_share``, ``deviation_max_mm``,
        ``deviation_limit_mm``; ``joints_adjusted_share``, ``corners_rounded`` (with
        ``corners_filleted``, ``corners_looped``, ``corners_tight``), ``corners_over_curvature``
        (segments over the bound after the Dubins pass: 0), ``dubins_connections``,
        ``dubins_segments_replaced``, ``vertices_moved``, ``max_vertex_move_mm`` (at most
        ``max_deviation``), ``crossings_polyline``, ``crossings_curve``, ``duplicates_removed``,
        ``seconds``.
    """

    beziers: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)


def bezier_curvature(beziers: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Unsigned curvature |B' × B''| / |B'|³ of cubic Béziers, plain numpy.

    Parameters
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Control points in mm.
    t : float or ndarray, shape (T,)
        Parameters in [0, 1].

    Returns
    -------
    ndarray, shape (M, T)
        Curvature in 1/mm (``inf`` where the curve stops and bends, 0 where it stops without bending).
    """
    b = np.asarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))[None, :, None]
    s = 1.0 - t
    d1 = 3.0 * (s * s * (b[:, None, 1] - b[:, None, 0]) + 2 * s * t * (b[:, None, 2] - b[:, None, 1])
                + t * t * (b[:, None, 3] - b[:, None, 2]))
    d2 = 6.0 * (s * (b[:, None, 2] - 2 * b[:, None, 1] + b[:, None, 0])
                + t * (b[:, None, 3] - 2 * b[:, None, 2] + b[:, None, 1]))
    cr = np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0])
    sp = np.hypot(d1[..., 0], d1[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        k = cr / sp**3
    k[sp**2 <= 1e-300] = np.where(cr[sp**2 <= 1e-300] == 0, 0.0, np.inf)
    return k


def max_curvature(beziers: np.ndarray, *, samples: int = 256) -> np.ndarray:
    """Maximum curvature of each segment over ``samples + 1`` uniform parameter values (compiled).

    Parameters
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Control points in mm.
    samples : int
        Parameter intervals per segment.

    Returns
    -------
    ndarray, shape (M,)
        Curvature in 1/mm.
    """
    if samples < 1:
        raise ParameterError("samples must be >= 1")
    b = np.ascontiguousarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    return _bezier_kernels.chain_max_curvature(b, int(samples))


def dedupe(points: np.ndarray, *, closed: bool = False, tol: float = 1e-9) -> np.ndarray:
    """Indices (K,) of the vertices left after dropping repeats of the previous vertex (within ``tol`` mm).

    For a closed path a last vertex equal to the first is dropped too.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    step = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
    keep = np.concatenate([[True], step > tol])
    idx = np.flatnonzero(keep)
    if closed and len(idx) > 1 and np.hypot(*(p[idx[-1]] - p[idx[0]])) <= tol:
        idx = idx[:-1]
    return idx.astype(np.int64)


def deviation_figures(beziers: np.ndarray, polyline: np.ndarray, closed: bool, limit: float, *,
                      step: float = 0.1) -> dict[str, float]:
    """Distances between a Bézier chain and a polyline, both ways, against a limit (compiled, exact).

    Parameters
    ----------
    beziers : ndarray, shape (M, 4, 2)
        The chain in mm.
    polyline : ndarray, shape (K, 2)
        Vertices in mm (with the closing edge when ``closed``).
    closed : bool
        The polyline is a loop.
    limit : float
        Distance in mm the shares and counts are taken against.
    step : float
        Arc-length spacing of the curve samples in mm; distances from the polyline to the curve are
        measured to the chords between the samples, so both figures are within ``step / 2`` (less, on
        gentle curves) of the continuous ones.

    Returns
    -------
    dict
        ``curve_max_mm``, ``curve_p99_mm`` and ``curve_beyond_share`` (distance of the curve samples from
        the polyline; the share is of the curve's length), ``vertex_max_mm``, ``vertex_p99_mm``,
        ``vertices_beyond`` and ``vertices_beyond_share`` (distance of the polyline's vertices from the
        curve), ``max_mm`` (the larger maximum: a two-sided Hausdorff figure) and ``limit_mm``.
    """
    from tspbot.geometry import sample_chain

    poly_pts = np.ascontiguousarray(polyline, dtype=np.float64)
    out = {"limit_mm": float(limit)}
    if not len(beziers) or len(poly_pts) < 1:
        return {**out, "curve_max_mm": 0.0, "curve_p99_mm": 0.0, "curve_beyond_share": 0.0,
                "vertex_max_mm": 0.0, "vertex_p99_mm": 0.0, "vertices_beyond": 0,
                "vertices_beyond_share": 0.0, "max_mm": 0.0}
    samples = sample_chain(beziers, step)
    poly = _geom.polyline_segments(poly_pts, closed)
    cell = max(step * 4, 1e-3)
    if len(poly):
        d1 = _geom.points_to_segments(samples, poly, cell)
    else:  # a single point
        d1 = np.hypot(*(samples - poly_pts[0]).T)
    d2 = _geom.points_to_segments(poly_pts, _geom.polyline_segments(samples, False), cell)
    out.update(curve_max_mm=float(d1.max()), curve_p99_mm=float(np.percentile(d1, 99)),
               curve_beyond_share=float(np.mean(d1 > limit)), vertex_max_mm=float(d2.max()),
               vertex_p99_mm=float(np.percentile(d2, 99)),
               vertices_beyond=int(np.count_nonzero(d2 > limit)),
               vertices_beyond_share=float(np.mean(d2 > limit)))
    out["max_mm"] = max(out["curve_max_mm"], out["vertex_max_mm"])
    return out


def smooth(points: np.ndarray, kappa_eps: float, *, closed: bool = False,
           max_deviation: float | None = None,
           bounds: Bounds | str | None = None) -> SmoothResult:
    """Fit a G1 cubic Bézier spline with curvature <= ``kappa_eps`` everywhere along the curve.

    The spline interpolates the vertices with centripetal Catmull-Rom tangents; handle lengths are
    adjusted per side of each joint (longer handles lower the joint curvature κ = 2c / (3d²), d the handle
    length, c the distance of the next control point from the tangent line) while every segment is checked
    along its whole length, not only at the joints. Where a corner cannot be passed within both bounds it
    is rounded (a circular fillet of radius ``1.02 / kappa_eps``, or an outward loop for sharp turns);
    vertices of clusters too tight for either are pulled towards their neighbours in small steps, never
    further than ``max_deviation``. Whatever still exceeds the bound is then replaced by a Dubins
    connection between the fixed end poses (position and tangent) of the offending pieces: circular arcs
    of radius ``1.01 / kappa_eps`` (60-degree cubics, within 0.2 % of the circle's curvature) and
    straights, the word with the smallest deviation from the polyline, both ways (then the shortest),
    that creates no crossing, so the bound holds on every segment (``corners_over_curvature`` = 0).
    Smoothing avoids crossings that the polyline does not have; where no connection avoids one it is
    counted in ``crossings_curve``.

    Edges. Every control point stays inside ``bounds`` (so does the curve, which lies in the convex
    hull of its control points): handles are capped where they would leave, tangents at vertices on an
    edge run along it, loops that would bulge outside become fillets (which stay inside the corner's
    triangle), and any cubic still outside is replaced by a Dubins connection that stays inside.

    Contract. The curvature bound is hard. The deviation bound is ``max_deviation`` between the curve and
    the input polyline, both ways (curve samples to the polyline, polyline vertices to the curve), except
    at corners that cannot meet both bounds: sharp turns whose legs are too short for a turn of radius
    ``1 / kappa_eps`` within the bound (a hairpin needs about ``1 / kappa_eps`` on either side). Those are
    rounded locally, and what exceeds the bound is measured and counted, not hidden: the maxima, 99th
    percentiles and shares beyond the bound are in ``stats`` (``deviation_*``,
    ``corners_beyond_deviation``).

    Parameters
    ----------
    points : ndarray, shape (K, 2)
        Polyline vertices in mm (typically the output of :func:`simplify`). Repeated consecutive vertices
        are dropped first.
    kappa_eps : float
        Curvature bound in 1/mm (> 0); the pen's turning radius is at least ``1 / kappa_eps`` mm.
    closed : bool
        The path returns to its first vertex.
    max_deviation : float, optional
        How far (mm) the curve may stray from the polyline; default 0.5 mm. Corners where the curvature
        bound forces it may exceed it (the measured figure is ``stats["max_deviation_mm"]``, the share of
        the curve's length beyond it ``stats["deviation_beyond_share"]``).
    bounds : (xmin, ymin, xmax, ymax), "extent" or None
        The rectangle in mm that every control point keeps to: a canvas (it must hold every point),
        ``"extent"`` (the points' bounding box, each side at least ``EDGE_MIN_SIZE_R / kappa_eps``) or
        None (the default here: no bound; :func:`tspbot.path.optimize_path` bounds by default).
        ``stats``: ``bounds_mm``, ``segments_outside_bounds`` (0 unless no connection inside was
        found: the curvature bound is kept first) and ``outside_bounds_mm`` (how far those reach).

    Returns
    -------
    SmoothResult
        With ``beziers`` (M, 4, 2) in mm; M = 0 for fewer than two distinct points.

    Raises
    ------
    ParameterError
        If ``kappa_eps`` or ``max_deviation`` is not a positive finite number.
    InputError
        If ``points`` is not a finite (K, 2) array.
    """
    t0 = time.perf_counter()
    if not np.isfinite(kappa_eps) or kappa_eps <= 0:
        raise ParameterError(f"kappa_eps must be a positive curvature in 1/mm, got {kappa_eps!r}")
    if max_deviation is None:
        max_deviation = DEFAULT_MAX_DEVIATION_MM
    if not np.isfinite(max_deviation) or max_deviation <= 0:
        raise ParameterError(f"max_deviation must be a positive distance in mm, got {max_deviation!r}")
    p = check_points(points)
    box = resolve_bounds(bounds, p, min_size=EDGE_MIN_SIZE_R / float(kappa_eps))
    keep = dedupe(p, closed=closed)
    q = np.ascontiguousarray(p[keep])
    stats: dict[str, Any] = {"points": len(p), "duplicates_removed": len(p) - len(q),
                             "bounds_mm": None if box is None else [float(v) for v in box]}
    if len(q) < 2:
        fig = deviation_figures(np.zeros((0, 4, 2)), q, closed, float(max_deviation))
        stats.update({f"deviation_{k}": v for k, v in fig.items()})
        stats.update(max_curvature_per_mm=0.0, max_deviation_mm=0.0, joints_adjusted_share=0.0,
                     corners_rounded=0, corners_over_curvature=0, crossings_polyline=0,
                     crossings_curve=0, deviation_beyond_share=0.0, points_beyond_share=0.0,
                     corners_beyond_deviation=0, segments_outside_bounds=0, outside_bounds_mm=0.0,
                     seconds=time.perf_counter() - t0)
        return SmoothResult(np.zeros((0, 4, 2)), stats)
    bz, fit_stats = smooth_polyline(q, float(kappa_eps), float(max_deviation), bool(closed),
                                    bounds=box)
    km = fit_stats.pop("_segment_curvature")  # 257 samples per segment, from the curvature pass
    stats.update(fit_stats)
    fig = deviation_figures(bz, q, closed, float(max_deviation), step=0.2)
    stats.update({f"deviation_{k}": v for k, v in fig.items()})
    stats.update(max_curvature_per_mm=float(km.max(initial=0.0)), max_deviation_mm=fig["max_mm"],
                 deviation_beyond_share=fig["curve_beyond_share"],
                 points_beyond_share=fig["vertices_beyond_share"],
                 corners_beyond_deviation=fig["vertices_beyond"], segments=len(bz),
                 seconds=time.perf_counter() - t0)
    return SmoothResult(bz, stats)
