"""Ramer-Douglas-Peucker kernels: a compiled iterative version and a plain recursive numpy reference."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["rdp_mask", "rdp_mask_reference"]


@njit(cache=True, nogil=True)
def _seg_dist(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    # Distance to the segment (not the infinite line), so the bound is a true Hausdorff bound.
    dx = bx - ax
    dy = by - ay
    ll = dx * dx + dy * dy
    if ll <= 0.0:
        return np.hypot(px - ax, py - ay)
    t = ((px - ax) * dx + (py - ay) * dy) / ll
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return np.hypot(px - ax - t * dx, py - ay - t * dy)


@njit(cache=True, nogil=True)
def rdp_mask(points: np.ndarray, lo: int, hi: int, eps: float, keep: np.ndarray) -> None:
    """Mark in ``keep`` the vertices RDP keeps between ``lo`` and ``hi`` (both kept), iteratively."""
    keep[lo] = True
    keep[hi] = True
    stack = np.empty((max(hi - lo + 1, 2), 2), dtype=np.int64)
    top = 0
    stack[0, 0] = lo
    stack[0, 1] = hi
    top = 1
    while top > 0:
        top -= 1
        a = stack[top, 0]
        b = stack[top, 1]
        if b - a < 2:
            continue
        ax, ay = points[a, 0], points[a, 1]
        bx, by = points[b, 0], points[b, 1]
        best = -1.0
        idx = -1
        for i in range(a + 1, b):
            d = _seg_dist(points[i, 0], points[i, 1], ax, ay, bx, by)
            if d > best:
                best = d
                idx = i
        if best > eps:
            keep[idx] = True
            stack[top, 0] = a
            stack[top, 1] = idx
            top += 1
            stack[top, 0] = idx
            stack[top, 1] = b
            top += 1


def _seg_dist_np(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    ll = float(d @ d)
    if ll <= 0.0:
        return np.hypot(*(p - a).T)
    t = np.clip((p - a) @ d / ll, 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * d).T)


def rdp_mask_reference(points: np.ndarray, lo: int, hi: int, eps: float, keep: np.ndarray) -> None:
    """Recursive numpy RDP with the same tie-breaking (first farthest vertex); used by the tests."""
    keep[lo] = True
    keep[hi] = True
    if hi - lo < 2:
        return
    d = _seg_dist_np(points[lo + 1 : hi], points[lo], points[hi])
    k = int(np.argmax(d))
    if d[k] > eps:
        mid = lo + 1 + k
        rdp_mask_reference(points, lo, mid, eps, keep)
        rdp_mask_reference(points, mid, hi, eps, keep)
