"""Polylines: distances of points to them, and subdividing them into short steps.

Lengths in any unit (the callers use canvas mm). Polylines are (N, D) vertex arrays in order.
"""

from __future__ import annotations

import itertools

import numba
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["densify", "densify_reference", "ordered_distance", "polyline_distance"]


@numba.njit(cache=True, nogil=True)
def _densify_kernel(p: np.ndarray, step: float) -> np.ndarray:  # pragma: no cover - compiled
    n, dim = p.shape
    counts = np.empty(max(n - 1, 0), np.int64)
    total = 1
    for i in range(n - 1):
        acc = 0.0
        for k in range(dim):
            acc += (p[i + 1, k] - p[i, k]) ** 2
        c = max(1, int(np.ceil(np.sqrt(acc) / step)))
        counts[i] = c
        total += c
    out = np.empty((total, dim))
    out[0] = p[0]
    j_out = 1
    for i in range(n - 1):
        c = counts[i]
        for j in range(1, c):
            f = j / c
            for k in range(dim):
                out[j_out, k] = p[i, k] + f * (p[i + 1, k] - p[i, k])
            j_out += 1
        out[j_out] = p[i + 1]  # the vertex itself, not p[i] + 1.0 * (p[i + 1] - p[i]) (off by rounding)
        j_out += 1
    return out


def densify(polyline: np.ndarray, step: float) -> np.ndarray:
    """The same polyline (N, D), D = 2 by default for flat input, with points inserted on its segments
    so that consecutive points are at most ``step`` apart, shape (K, D).

    Each segment of length ``d`` becomes ``max(1, ceil(d / step))`` equal pieces; every original vertex is
    kept exactly. A polyline of fewer than two points is returned as a copy.
    """
    p = np.ascontiguousarray(polyline, dtype=np.float64)
    p = p.reshape(-1, p.shape[-1] if p.ndim == 2 else 2)
    if len(p) < 2:
        return p.copy()
    return _densify_kernel(p, float(step))


def densify_reference(polyline: np.ndarray, step: float) -> np.ndarray:
    """Plain numpy version of :func:`densify` (used by the tests to check the kernel)."""
    p = np.asarray(polyline, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    parts = [p[:1]]
    for a, b in itertools.pairwise(p):
        c = max(1, int(np.ceil(np.hypot(*(b - a)) / step)))
        f = np.arange(1, c)[:, None] / c
        parts += [a + f * (b - a), b[None]]
    return np.vstack(parts)


def polyline_distance(points: np.ndarray, curve: np.ndarray, *, k: int = 4) -> np.ndarray:
    """Distance of each point to the nearest part of a polyline (same units), shape (M,).

    Parameters
    ----------
    points : ndarray, shape (M, D)
    curve : ndarray, shape (N, D)
        Polyline vertices in order.
    k : int
        Nearest vertices whose two adjacent segments are tested first. The result is exact: where the
        nearest segment could have both ends outside those ``k`` vertices (a long segment passing a
        dense cluster), every vertex within reach of it is tested too.
    """
    points = np.asarray(points, float)
    curve = np.asarray(curve, float)
    if len(curve) == 1:
        return np.linalg.norm(points - curve[0], axis=1)
    if len(curve) * len(points) <= 20_000:  # small: every segment, no tree
        A, AB = curve[:-1], np.diff(curve, axis=0)
        L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-300)
        f = np.clip(np.einsum("mij,ij->mi", points[:, None, :] - A[None], AB) / L2, 0.0, 1.0)
        return np.linalg.norm(points[:, None, :] - (A[None] + f[..., None] * AB[None]), axis=2).min(axis=1)
    curve = _split_long(curve)
    kk = min(k, len(curve))
    tree = cKDTree(curve)
    # A segment at distance d with length L has an end within d + L/2 of the point: if the k-th
    # nearest vertex is nearer than best + L_max/2, a segment with both ends farther may be nearer.
    seg2 = np.einsum("ij,ij->i", np.diff(curve, axis=0), np.diff(curve, axis=0))
    half = 0.5 * float(np.sqrt(seg2.max()))
    best = np.empty(len(points))
    for b0 in range(0, len(points), _QUERY_BLOCK):  # blocks: k-neighbour arrays of a mural stay small
        pts = points[b0 : b0 + _QUERY_BLOCK]
        kk = min(k, len(curve))
        rk, idx = tree.query(pts, k=kk)
        idx = np.asarray(idx).reshape(len(pts), kk)
        rk = np.asarray(rk).reshape(len(pts), kk)[:, -1]
        bb = np.full(len(pts), np.inf)
        for j in range(kk):
            bb = np.minimum(bb, _segment_distance(pts, curve, idx[:, j]))
        unsure = np.flatnonzero((rk < bb + half) & (kk < len(curve)))
        while len(unsure) and kk < len(curve):  # more neighbours for those points only, vectorised
            kk = min(4 * kk, len(curve))
            rk, idx = tree.query(pts[unsure], k=kk)
            for j in range(kk):
                bb[unsure] = np.minimum(bb[unsure], _segment_distance(pts[unsure], curve, idx[:, j]))
            unsure = unsure[rk[:, -1] < bb[unsure] + half]
        best[b0 : b0 + len(pts)] = bb
    return best


#: Points per k-d tree query block of :func:`polyline_distance`.
_QUERY_BLOCK = 1 << 16


def _split_long(curve: np.ndarray) -> np.ndarray:
    """``curve`` with its segments longer than twice the median cut into equal pieces (the same
    point set, so the same distances): one long segment (a jump across an empty region) would
    otherwise make :func:`polyline_distance` test many neighbours for every point near a dense part."""
    ab = np.diff(curve, axis=0)
    length = np.sqrt(np.einsum("ij,ij->i", ab, ab))
    moving = length[length > 0]
    if not len(moving):
        return curve
    step = 2.0 * float(np.median(moving))
    return curve if length.max() <= step else densify(curve, step)


def _segment_distance(points: np.ndarray, curve: np.ndarray, vertex: np.ndarray) -> np.ndarray:
    """Distance of ``points[i]`` to the two curve segments at ``vertex[i]`` (the nearer of them)."""
    out = np.full(len(points), np.inf)
    for off in (-1, 0):
        a = np.clip(vertex + off, 0, len(curve) - 2)
        A, B = curve[a], curve[a + 1]
        AB = B - A
        L2 = np.einsum("ij,ij->i", AB, AB)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(L2 > 0, np.einsum("ij,ij->i", points - A, AB) / np.where(L2 > 0, L2, 1.0), 0.0)
        f = np.clip(f, 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(points - (A + f[:, None] * AB), axis=1))
    return out


@numba.njit(cache=True, nogil=True)
def ordered_distance(points: np.ndarray, curve: np.ndarray, window: int = 16) -> np.ndarray:
    """Distance of each of ``points`` (M, D), taken in order along ``curve`` (N, D), to the curve.

    Both run along the same path, so each point is searched among the ``window`` segments on either
    side of the previous point's nearest one: O(M) instead of a tree query. A point that strays from its
    expected place finds a farther segment, never a nearer one than exists, so the figure is an upper
    bound of the true distance (safe for a tolerance check).
    """
    m, dim = points.shape
    nseg = curve.shape[0] - 1
    out = np.empty(m)
    if nseg < 1:
        for i in range(m):
            acc = 0.0
            for c in range(dim):
                acc += (points[i, c] - curve[0, c]) ** 2
            out[i] = np.sqrt(acc)
        return out
    j = 0
    for i in range(m):
        best = np.inf
        bj = j
        for s in range(max(0, j - window), min(nseg, j + window + 1)):
            l2 = 0.0
            dot = 0.0
            for c in range(dim):
                ab = curve[s + 1, c] - curve[s, c]
                l2 += ab * ab
                dot += (points[i, c] - curve[s, c]) * ab
            f = 0.0 if l2 <= 0.0 else min(1.0, max(0.0, dot / l2))
            d2 = 0.0
            for c in range(dim):
                dc = points[i, c] - (curve[s, c] + f * (curve[s + 1, c] - curve[s, c]))
                d2 += dc * dc
            if d2 < best:
                best = d2
                bj = s
        out[i] = np.sqrt(best)
        j = bj
    return out
