"""Bounded polyline simplification (Ramer-Douglas-Peucker) on canvas millimetres."""

from __future__ import annotations

import numpy as np

from tspbot.errors import InputError, ParameterError
from tspbot.path import _geom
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


def _crossing_cell(segs: np.ndarray) -> float:
    ln = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    return max(2.0 * float(np.median(ln)), 1e-9)


def _keep_topology(p: np.ndarray, keep: np.ndarray, eps: float, closed: bool, kernel,
                   max_rounds: int = 64) -> None:
    """Refine ``keep`` until the simplified polyline has no crossing the polyline ``p`` lacks.

    A crossing of two simplified segments is the tour's own when some tour edge of the one span crosses
    some tour edge of the other; any other crossing is new: both spans are split at their farthest
    removed vertex and simplified again with RDP on each half (so the ``eps`` bound still holds), until
    none is left (a fully refined span is the tour itself). For a closed path ``p`` and ``keep`` carry
    the first vertex again at the end.
    """
    tour = _geom.polyline_segments(p, False)
    if len(tour) < 2:
        return
    tour_pairs = _geom.crossing_pairs(tour, _crossing_cell(tour), True)
    for _ in range(max_rounds):
        kept = np.flatnonzero(keep)
        segs = _geom.polyline_segments(p[kept], False)
        pairs = _geom.crossing_pairs(segs, _crossing_cell(segs), True)
        if not len(pairs):
            break
        if len(tour_pairs):
            span = np.searchsorted(kept, tour_pairs, side="right") - 1
            own = set(map(tuple, np.sort(span, axis=1).tolist()))
            new = np.array([pr for pr in pairs.tolist() if tuple(pr) not in own], dtype=np.int64)
        else:
            new = pairs
        if not len(new):
            break
        grew = False
        for j in np.unique(new.ravel()):
            a, b = int(kept[j]), int(kept[j + 1])
            if b - a < 2:
                continue
            ax, ay, bx, by = p[a, 0], p[a, 1], p[b, 0], p[b, 1]
            mid = p[a + 1 : b]
            d = np.abs((bx - ax) * (mid[:, 1] - ay) - (by - ay) * (mid[:, 0] - ax))
            v = a + 1 + int(np.argmax(d + np.hypot(*(mid - p[a]).T) * 1e-12))
            keep[v] = True
            kernel(p, a, v, eps, keep)
            kernel(p, v, b, eps, keep)
            grew = True
        if not grew:
            break


def simplify(points: np.ndarray, d_eps: float, *, closed: bool = False,
             preserve_topology: bool = False, _reference: bool = False) -> np.ndarray:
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
    preserve_topology : bool
        Put removed vertices back where the simplified polyline would cross itself where the input does
        not: the spans of every new crossing are split at their farthest removed vertex and simplified
        again, until no new crossing is left (the ``d_eps`` bound still holds).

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
    if preserve_topology:
        if closed:
            pa = np.vstack([p, p[:1]])
            ka = np.concatenate([keep, [True]])
            _keep_topology(pa, ka, float(d_eps), True, kernel)
            keep = ka[:n]
        else:
            _keep_topology(p, keep, float(d_eps), False, kernel)
    return np.flatnonzero(keep).astype(np.int64)
