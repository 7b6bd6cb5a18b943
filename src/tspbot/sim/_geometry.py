"""Polyline sampling and nearest-distance checks used by replay."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _densify_kernel(p: np.ndarray, step: float) -> np.ndarray:  # pragma: no cover - compiled
    n = p.shape[0]
    counts = np.empty(max(n - 1, 0), np.int64)
    total = 1
    for i in range(n - 1):
        d = np.sqrt((p[i + 1, 0] - p[i, 0]) ** 2 + (p[i + 1, 1] - p[i, 1]) ** 2)
        c = max(1, int(np.ceil(d / step)))
        counts[i] = c
        total += c
    out = np.empty((total, 2))
    out[0] = p[0]
    k = 1
    for i in range(n - 1):
        c = counts[i]
        for j in range(1, c + 1):
            f = j / c
            out[k, 0] = p[i, 0] + f * (p[i + 1, 0] - p[i, 0])
            out[k, 1] = p[i, 1] + f * (p[i + 1, 1] - p[i, 1])
            k += 1
    return out


def densify(polyline: np.ndarray, step_mm: float) -> np.ndarray:
    """Insert points so that consecutive points are at most ``step_mm`` apart; shape (K, 2)."""
    p = np.ascontiguousarray(polyline, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    return _densify_kernel(p, float(step_mm))


def densify_reference(polyline: np.ndarray, step_mm: float) -> np.ndarray:
    """Plain numpy version of :func:`densify` (used by the tests)."""
    p = np.asarray(polyline, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return p.copy()
    parts = [p[:1]]
    for a, b in itertools.pairwise(p):
        c = max(1, int(np.ceil(np.hypot(*(b - a)) / step_mm)))
        f = np.arange(1, c + 1)[:, None] / c
        parts.append(a + f * (b - a))
    return np.vstack(parts)


def stack_dense(polylines: Sequence[np.ndarray], step_mm: float) -> np.ndarray:
    """All polylines densified at ``step_mm`` and stacked, shape (K, 2) (empty (0, 2) if none)."""
    parts = [densify(p, step_mm) for p in polylines if len(p)]
    return np.vstack(parts) if parts else np.empty((0, 2))


def nearest_distance(query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Distance from each query point (N, 2) to the nearest reference point (M, 2); inf if M = 0."""
    from scipy.spatial import cKDTree

    if len(query) == 0:
        return np.empty(0)
    if len(reference) == 0:
        return np.full(len(query), np.inf)
    d, _ = cKDTree(reference).query(query, k=1, workers=1)
    return np.asarray(d, dtype=np.float64)
