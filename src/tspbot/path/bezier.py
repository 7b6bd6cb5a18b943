"""Curvature-bounded cubic Bézier splines through simplified tours (canvas mm, curvature in 1/mm)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import ParameterError
from tspbot.path import _bezier, _geom
from tspbot.path._smooth import smooth_polyline
from tspbot.path.simplify import check_points

__all__ = ["SmoothResult", "bezier_curvature", "dedupe", "max_curvature", "smooth"]

DEFAULT_MAX_DEVIATION_MM = 0.5


@dataclass
class SmoothResult:
    """Output of :func:`smooth`.

    Attributes
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Cubic Bézier chain in mm; segment ``i`` ends where segment ``i + 1`` starts (and, for a closed
        path, the last ends where the first starts).
    stats : dict
        ``max_curvature_per_mm`` (257 samples per segment), ``max_deviation_mm`` (curve sampled every
        0.2 mm to the input polyline, both directions), ``deviation_beyond_share`` / ``points_beyond_share``
        (shares of curve samples / polyline vertices farther than ``max_deviation``),
        ``joints_adjusted_share``, ``corners_rounded`` (with ``corners_filleted``, ``corners_looped``,
        ``corners_tight``), ``corners_over_curvature`` (segments over the bound after the Dubins pass: 0),
        ``dubins_connections``, ``dubins_segments_replaced``, ``crossings_polyline``, ``crossings_curve``,
        ``duplicates_removed``, ``seconds``.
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
    return _bezier.chain_max_curvature(b, int(samples))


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


def _chain_stats(beziers: np.ndarray, polyline: np.ndarray, closed: bool, step: float = 0.1,
                 km: np.ndarray | None = None, limit: float = DEFAULT_MAX_DEVIATION_MM):
    """Max curvature (257 samples/segment) and two-sided deviation between chain and polyline.

    ``km`` (M,): the per-segment curvature when already known (it is not sampled again). Returns
    ``kmax, deviation, samples, beyond`` with ``beyond`` the shares of the curve samples (so of its length)
    and of the polyline's vertices farther than ``limit`` mm from the other.
    The deviation is measured on arc-length samples ``step`` mm apart (exact distances to the polyline),
    so the continuous figure is at most ``step / 2`` larger.
    """
    from tspbot.path.sample import sample_chain

    if km is None:
        km = max_curvature(beziers) if len(beziers) else np.zeros(0)
    kmax = float(km.max(initial=0.0))
    samples = sample_chain(beziers, step)
    poly = _geom.polyline_segments(polyline, closed)
    curve = _geom.polyline_segments(samples, False)
    cell = max(step * 4, 1e-3)
    d1 = _geom.points_to_segments(samples, poly, cell) if len(poly) else np.zeros(1)
    d2 = _geom.points_to_segments(np.ascontiguousarray(polyline), curve, cell)
    beyond = {"deviation_beyond_share": float(np.mean(d1 > limit)),
              "points_beyond_share": float(np.mean(d2 > limit))}
    return kmax, float(max(d1.max(), d2.max())), samples, beyond


def smooth(points: np.ndarray, kappa_eps: float, *, closed: bool = False,
           max_deviation: float | None = None) -> SmoothResult:
    """Fit a G1 cubic Bézier spline with curvature <= ``kappa_eps`` everywhere along the curve.

    The spline interpolates the vertices with centripetal Catmull-Rom tangents; handle lengths are
    adjusted per side of each joint (longer handles lower the joint curvature κ = 2c / (3d²), d the handle
    length, c the distance of the next control point from the tangent line) while every segment is checked
    along its whole length, not only at the joints. Where a corner cannot be passed within both bounds it
    is rounded (a circular fillet of radius ``1.02 / kappa_eps``, or an outward loop for sharp turns);
    vertices of clusters too tight for either are pulled towards their neighbours (up to 4
    ``max_deviation``). Whatever still exceeds the bound is then replaced by a Dubins connection between
    the fixed end poses (position and tangent) of the offending pieces: circular arcs of radius
    ``1.01 / kappa_eps`` (60-degree cubics, within 0.2 % of the circle's curvature) and straights, the word
    with the smallest deviation from the polyline (then the shortest) that creates no crossing, so the
    bound holds on every segment (``corners_over_curvature`` = 0), at the price of a deviation that is
    measured and reported (``max_deviation_mm``, ``deviation_beyond_share``, ``points_beyond_share``).
    Smoothing avoids crossings that the polyline does not have; where no connection avoids one it is
    counted in ``crossings_curve``.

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
    keep = dedupe(p, closed=closed)
    q = np.ascontiguousarray(p[keep])
    stats: dict[str, Any] = {"points": len(p), "duplicates_removed": len(p) - len(q)}
    if len(q) < 2:
        stats.update(max_curvature_per_mm=0.0, max_deviation_mm=0.0, joints_adjusted_share=0.0,
                     corners_rounded=0, corners_over_curvature=0, crossings_polyline=0,
                     crossings_curve=0, deviation_beyond_share=0.0, points_beyond_share=0.0,
                     seconds=time.perf_counter() - t0)
        return SmoothResult(np.zeros((0, 4, 2)), stats)
    bz, fit_stats = smooth_polyline(q, float(kappa_eps), float(max_deviation), bool(closed))
    km = fit_stats.pop("_segment_curvature")  # 257 samples per segment, from the curvature pass
    stats.update(fit_stats)
    kmax, dev, _, beyond = _chain_stats(bz, q, closed, step=0.2, km=km, limit=max_deviation)
    stats.update(beyond)
    stats.update(max_curvature_per_mm=kmax, max_deviation_mm=dev, segments=len(bz),
                 seconds=time.perf_counter() - t0)
    return SmoothResult(bz, stats)
