"""Cubic Bézier flattening: chains of segments to polylines within a chord tolerance.

The number of pieces per segment comes from the second-derivative bound of a cubic: splitting the
parameter range into ``n`` equal pieces keeps every chord within ``3 M / (4 n²)`` of the curve, with
``M = max(|b0 - 2 b1 + b2|, |b1 - 2 b2 + b3|)``.
"""

from __future__ import annotations

import numba
import numpy as np

from tspbot.errors import ParameterError

__all__ = ["flatten_chain", "flatten_chain_reference", "pieces_per_segment", "stroke_polyline"]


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
    for seg, ni in zip(b, n):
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
