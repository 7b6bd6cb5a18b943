"""Cubic Bézier chains as polylines: flattened within a chord tolerance, or sampled by arc length.

A chain is an (M, 4, 2) array of control points in mm; segment ``i`` ends where ``i + 1`` starts.

* :func:`flatten_chain` splits each segment's parameter range into ``n`` equal pieces, with ``n`` from
  the second-derivative bound of a cubic: ``n`` pieces keep every chord within ``3 M / (4 n²)`` of the
  curve, ``M = max(|b0 - 2 b1 + b2|, |b1 - 2 b2 + b3|)`` (what G-code and the simulation draw).
* :func:`sample_chain` places points at equal arc-length steps (what the robot's poses follow).
* :func:`stroke_polyline` is what a :class:`~tspbot.drawing.Stroke` draws, flattened.
"""

from __future__ import annotations

import numba
import numpy as np

from tspbot.errors import InputError, ParameterError

__all__ = ["flatten_chain", "flatten_chain_reference", "pieces_per_segment", "sample_chain",
           "stroke_polyline"]


def pieces_per_segment(beziers: np.ndarray, tolerance_mm: float) -> np.ndarray:
    """Pieces each segment needs so that chords stay within ``tolerance_mm``, shape (M,) int64."""
    if not (np.isfinite(tolerance_mm) and tolerance_mm > 0):
        raise ParameterError(
            f"flattening tolerance must be a positive number of mm, got {tolerance_mm!r}"
        )
    b = np.asarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    d1 = np.hypot(*(b[:, 0] - 2 * b[:, 1] + b[:, 2]).T)
    d2 = np.hypot(*(b[:, 1] - 2 * b[:, 2] + b[:, 3]).T)
    m = np.maximum(d1, d2)
    return np.maximum(1, np.ceil(np.sqrt(0.75 * m / tolerance_mm))).astype(np.int64)


@numba.njit(cache=True, nogil=True)
def _flatten_kernel(b: np.ndarray, n: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    total = 1
    for i in range(n.shape[0]):
        total += n[i]
    out = np.empty((total, 2))
    out[0, 0] = b[0, 0, 0]
    out[0, 1] = b[0, 0, 1]
    k = 1
    for i in range(n.shape[0]):
        ni = n[i]
        for j in range(1, ni + 1):
            t = j / ni
            u = 1.0 - t
            c0 = u * u * u
            c1 = 3.0 * u * u * t
            c2 = 3.0 * u * t * t
            c3 = t * t * t
            for d in range(2):
                out[k, d] = c0 * b[i, 0, d] + c1 * b[i, 1, d] + c2 * b[i, 2, d] + c3 * b[i, 3, d]
            k += 1
    return out


def flatten_chain(beziers: np.ndarray, tolerance_mm: float = 0.02) -> np.ndarray:
    """Flatten a Bézier chain to a polyline.

    Parameters
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Control points in mm; segment ``i`` ends where ``i + 1`` starts.
    tolerance_mm : float
        Largest distance between the polyline's chords and the curve, mm.

    Returns
    -------
    ndarray, shape (K, 2)
        Polyline in mm, both chain ends included (each segment's end point exactly).
    """
    b = np.ascontiguousarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    if len(b) == 0:
        return np.empty((0, 2))
    return _flatten_kernel(b, pieces_per_segment(b, tolerance_mm))


def flatten_chain_reference(beziers: np.ndarray, tolerance_mm: float = 0.02) -> np.ndarray:
    """Plain numpy version of :func:`flatten_chain` (used by the tests to check the kernel)."""
    b = np.asarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    if len(b) == 0:
        return np.empty((0, 2))
    n = pieces_per_segment(b, tolerance_mm)
    parts = [b[:1, 0]]
    for seg, ni in zip(b, n, strict=True):
        t = np.arange(1, ni + 1)[:, None] / ni
        u = 1 - t
        parts.append(
            u**3 * seg[0] + 3 * u * u * t * seg[1] + 3 * u * t * t * seg[2] + t**3 * seg[3]
        )
    return np.vstack(parts)


def stroke_polyline(stroke: object, tolerance_mm: float = 0.02) -> np.ndarray:
    """What a :class:`~tspbot.drawing.Stroke` draws as a polyline in mm, shape (K, 2).

    Bézier chains are flattened at ``tolerance_mm``; plain polylines are returned as they are, with the
    first vertex repeated at the end when the stroke is closed.
    """
    bz = getattr(stroke, "beziers", None)
    if bz is not None and len(bz):
        p = flatten_chain(bz, tolerance_mm)
        if getattr(stroke, "closed", False) and np.any(p[0] != p[-1]):
            p = np.vstack([p, p[:1]])
        return p
    pts = np.asarray(stroke.points, dtype=np.float64).reshape(-1, 2)  # type: ignore[attr-defined]
    if getattr(stroke, "closed", False) and len(pts) > 1:
        return np.vstack([pts, pts[:1]])
    return pts


@numba.njit(cache=True, nogil=True)
def _point(bz, i, t):
    s = 1.0 - t
    b0 = s * s * s
    b1 = 3.0 * s * s * t
    b2 = 3.0 * s * t * t
    b3 = t * t * t
    x = b0 * bz[i, 0, 0] + b1 * bz[i, 1, 0] + b2 * bz[i, 2, 0] + b3 * bz[i, 3, 0]
    y = b0 * bz[i, 0, 1] + b1 * bz[i, 1, 1] + b2 * bz[i, 2, 1] + b3 * bz[i, 3, 1]
    return x, y


@numba.njit(cache=True, nogil=True)
def _sample_chain_kernel(bz, step):  # pragma: no cover - compiled
    """Arc-length samples of a Bézier chain, spacing <= step along each segment, both ends included."""
    m = bz.shape[0]
    # Per segment: a fine chord-length table whose resolution follows the control-polygon length.
    counts = np.empty(m, dtype=np.int64)
    fines = np.empty(m, dtype=np.int64)
    lens = np.empty(m)
    for i in range(m):
        poly = 0.0
        for k in range(3):
            poly += np.hypot(bz[i, k + 1, 0] - bz[i, k, 0], bz[i, k + 1, 1] - bz[i, k, 1])
        f = int(np.ceil(8.0 * poly / step)) + 8
        f = min(f, 20000)
        fines[i] = f
        px, py = _point(bz, i, 0.0)
        ln = 0.0
        for j in range(1, f + 1):
            x, y = _point(bz, i, j / f)
            ln += np.hypot(x - px, y - py)
            px, py = x, y
        lens[i] = ln
        # 1 % margin: the table underestimates arc length slightly, chords never exceed arcs.
        counts[i] = max(1, int(np.ceil(ln * 1.01 / step)))
    total = 1
    for i in range(m):
        total += counts[i]
    out = np.empty((total, 2))
    pos = 0
    for i in range(m):
        f = fines[i]
        n = counts[i]
        cum = np.empty(f + 1)
        cum[0] = 0.0
        px, py = _point(bz, i, 0.0)
        for j in range(1, f + 1):
            x, y = _point(bz, i, j / f)
            cum[j] = cum[j - 1] + np.hypot(x - px, y - py)
            px, py = x, y
        ln = cum[f]
        j = 0
        for k in range(n):
            target = ln * k / n
            while j < f - 1 and cum[j + 1] < target:
                j += 1
            seg = cum[j + 1] - cum[j]
            frac = (target - cum[j]) / seg if seg > 0.0 else 0.0
            t = (j + frac) / f
            x, y = _point(bz, i, t)
            out[pos, 0] = x
            out[pos, 1] = y
            pos += 1
    out[pos, 0] = bz[m - 1, 3, 0]
    out[pos, 1] = bz[m - 1, 3, 1]
    return out


def sample_chain(beziers: np.ndarray, step_mm: float) -> np.ndarray:
    """Points along a cubic Bézier chain, about ``step_mm`` apart in arc length.

    Each segment is divided into ``ceil(length / step_mm)`` equal arc-length pieces (lengths from a fine
    chord table), so consecutive samples are never more than ``step_mm`` apart; both ends of the chain
    and every joint are included.

    Parameters
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Control points in mm; segment ``i`` ends where ``i + 1`` starts.
    step_mm : float
        Largest spacing between samples in mm (> 0).

    Returns
    -------
    ndarray, shape (K, 2)
        Samples in mm, K >= M + 1 (empty for M = 0).

    Raises
    ------
    ParameterError
        If ``step_mm`` is not a positive finite number.
    InputError
        If ``beziers`` is not a finite (M, 4, 2) array.
    """
    if not np.isfinite(step_mm) or step_mm <= 0:
        raise ParameterError(f"step_mm must be a positive distance in mm, got {step_mm!r}")
    try:
        b = np.ascontiguousarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    except (TypeError, ValueError):
        raise InputError("beziers must be an (M, 4, 2) array of control points in mm") from None
    if len(b) == 0:
        return np.zeros((0, 2))
    if not np.all(np.isfinite(b)):
        raise InputError("beziers contain NaN or infinite control points")
    return _sample_chain_kernel(b, float(step_mm))
