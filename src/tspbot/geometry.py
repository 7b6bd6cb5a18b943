"""Geometry shared by the stages: rigid transforms and distances to polylines.

Poses are homogeneous (4, 4) transforms (any length unit), batched over leading axes where noted.
One home for each: every module that inverts a pose, turns about z or measures a point's distance to
a polyline calls these.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["inv_pose", "ordered_distance", "polyline_distance", "rot_z"]


def inv_pose(t: np.ndarray) -> np.ndarray:
    """Inverse of homogeneous transform(s), shape (..., 4, 4)."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rot_z(angle: float) -> np.ndarray:
    """Homogeneous rotation (4, 4) about z by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out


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
    kk = min(k, len(curve))
    tree = cKDTree(curve)
    rk, idx = tree.query(points, k=kk)
    idx = np.asarray(idx).reshape(len(points), kk)
    rk = np.asarray(rk).reshape(len(points), kk)[:, -1]
    best = np.full(len(points), np.inf)
    for j in range(kk):
        best = np.minimum(best, _segment_distance(points, curve, idx[:, j]))
    # A segment at distance d with length L has an end within d + L/2 of the point: if the k-th
    # nearest vertex is nearer than best + L_max/2, a segment with both ends farther may be nearer.
    half = 0.5 * float(np.sqrt(np.max(np.einsum("ij,ij->i", np.diff(curve, axis=0), np.diff(curve, axis=0)))))
    unsure = np.flatnonzero((rk < best + half) & (kk < len(curve)))
    while len(unsure) and kk < len(curve):  # more neighbours for those points only, vectorised
        kk = min(4 * kk, len(curve))
        rk, idx = tree.query(points[unsure], k=kk)
        for j in range(kk):
            best[unsure] = np.minimum(best[unsure], _segment_distance(points[unsure], curve, idx[:, j]))
        unsure = unsure[rk[:, -1] < best[unsure] + half]
    return best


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
