"""Synthetic stipple tours for the path tests and benchmark (no dependency on tspbot.tour).

Points: a jittered grid thinned by a smooth "image" density, like a stippling of a photograph; order: a
Hilbert curve, improved by 2-opt moves within a window of the current order (which removes most local
crossings, the way a real tour looks at the scale of a few points).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def stipple_points(n_target: int, width: float = 315.0, height: float = 250.0, *, seed: int = 0,
                   spacing: float | None = None) -> np.ndarray:
    """About ``n_target`` points (N, 2) in mm with a smoothly varying density (min/max about 1/3)."""
    rng = np.random.default_rng(seed)
    # Oversample the grid so that, after thinning by density (mean ~0.66), about n_target remain.
    s = spacing if spacing is not None else np.sqrt(width * height * 0.66 / n_target)
    xs = np.arange(s / 2, width, s)
    ys = np.arange(s / 2, height, s)
    gx, gy = np.meshgrid(xs, ys)
    p = np.column_stack([gx.ravel(), gy.ravel()])
    p += rng.uniform(-0.35 * s, 0.35 * s, size=p.shape)
    u, v = p[:, 0] / width, p[:, 1] / height
    dens = 0.66 + 0.33 * np.sin(5.0 * u + 1.0) * np.cos(4.0 * v - 0.5)
    keep = rng.random(len(p)) < dens
    return np.clip(p[keep], 0.0, [width, height])


def _hilbert_index(p: np.ndarray, order: int = 16) -> np.ndarray:
    lo, hi = p.min(axis=0), p.max(axis=0)
    n = 1 << order
    q = ((p - lo) / np.maximum(hi - lo, 1e-12) * (n - 1)).astype(np.int64)
    x, y = q[:, 0].copy(), q[:, 1].copy()
    d = np.zeros(len(p), dtype=np.int64)
    s = n >> 1
    while s > 0:
        rx = (x & s) > 0
        ry = (y & s) > 0
        d += s * s * ((3 * rx) ^ ry)
        # rotate the quadrant
        flip = ~ry
        x = np.where(flip & rx, n - 1 - x, x)
        y = np.where(flip & rx, n - 1 - y, y)
        x, y = np.where(flip, y, x), np.where(flip, x, y)
        s >>= 1
    return d


@njit  # not cached: this module is imported under two names (tests, benchmark)
def _window_2opt(p, order, window, passes):
    n = len(order)
    for _ in range(passes):
        improved = False
        for i in range(n - 3):
            a, b = order[i], order[i + 1]
            dab = np.hypot(p[a, 0] - p[b, 0], p[a, 1] - p[b, 1])
            for j in range(i + 2, min(n - 1, i + window)):
                c, d = order[j], order[j + 1]
                delta = (np.hypot(p[a, 0] - p[c, 0], p[a, 1] - p[c, 1])
                         + np.hypot(p[b, 0] - p[d, 0], p[b, 1] - p[d, 1])
                         - dab - np.hypot(p[c, 0] - p[d, 0], p[c, 1] - p[d, 1]))
                if delta < -1e-10:
                    order[i + 1 : j + 1] = order[i + 1 : j + 1][::-1].copy()
                    improved = True
                    b = order[i + 1]
                    dab = np.hypot(p[a, 0] - p[b, 0], p[a, 1] - p[b, 1])
        if not improved:
            break
    return order


def stipple_tour(n_target: int, width: float = 315.0, height: float = 250.0, *, seed: int = 0,
                 window: int = 40, passes: int = 4) -> np.ndarray:
    """Tour vertices (N, 2) in drawing order (an open path) through about ``n_target`` stipples."""
    p = stipple_points(n_target, width, height, seed=seed)
    order = np.argsort(_hilbert_index(p), kind="stable")
    order = _window_2opt(np.ascontiguousarray(p), order.astype(np.int64), window, passes)
    return np.ascontiguousarray(p[order])
