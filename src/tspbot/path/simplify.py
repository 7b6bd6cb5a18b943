"""Bounded polyline simplification (Ramer-Douglas-Peucker) on canvas millimetres."""

from __future__ import annotations

import numpy as np

from tspbot.errors import InputError, ParameterError
from tspbot.path._rdp import rdp_mask, rdp_mask_reference

__all__ = ["check_points", "simplify"]


def check_points(points: np.ndarray, what: str = "points") -> np.ndarray:
    """Return ``points`` as a contiguous float64 (N, 2) array or raise :class:`InputError`."""
    try:
        p = np.ascontiguousarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a numeric (N, 2) array of mm coordinates") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"{what} must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{what} contain NaN or infinite coordinates; remove them first")
    return p


def _farthest_from_first(p: np.ndarray) -> int:
    d = np.einsum("ij,ij->i", p - p[0], p - p[0])
    return int(np.argmax(d))


def simplify(points: np.ndarray, d_eps: float, *, closed: bool = False,
             _reference: bool = False) -> np.ndarray:
    """Simplify a polyline with Ramer-Douglas-Peucker within a Hausdorff bound.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        Polyline vertices in mm.
    d_eps : float
        Tolerance in mm (>= 0): every removed vertex lies within ``d_eps`` of the simplified segment that
        replaced it (distance to the segment, not to its supporting line).
    closed : bool
        Treat the points as a closed loop (the edge back to the first vertex belongs to the path). The loop
        is split at vertex 0 and the vertex farthest from it; both halves are simplified and both split
        vertices are kept.

    Returns
    -------
    ndarray, shape (K,), int64
        Increasing indices of the kept vertices. For an open path the first and last vertex are always
        kept (``K >= min(N, 2)``); for a closed path vertex 0 is kept and the closing edge is implied.

    Raises
    ------
    ParameterError
        If ``d_eps`` is negative or not finite.
    InputError
        If ``points`` is not a finite (N, 2) array.
    """
    if not np.isfinite(d_eps) or d_eps < 0:
        raise ParameterError(f"d_eps must be a finite distance >= 0 in mm, got {d_eps!r}")
    p = check_points(points)
    n = len(p)
    if n <= 2:
        return np.arange(n, dtype=np.int64)
    kernel = rdp_mask_reference if _reference else rdp_mask
    keep = np.zeros(n, dtype=np.bool_)
    if closed:
        far = _farthest_from_first(p)
        if far == 0:  # every vertex coincides with the first one
            return np.zeros(1, dtype=np.int64)
        kernel(p, 0, far, float(d_eps), keep)
        # The second half runs far -> ... -> n-1 -> 0; append vertex 0 to close it.
        q = np.vstack([p[far:], p[:1]])
        keep2 = np.zeros(len(q), dtype=np.bool_)
        kernel(q, 0, len(q) - 1, float(d_eps), keep2)
        keep[far:] |= keep2[:-1]
    else:
        kernel(p, 0, n - 1, float(d_eps), keep)
    return np.flatnonzero(keep).astype(np.int64)
