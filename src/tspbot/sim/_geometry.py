"""Densified polylines stacked, and nearest-distance checks, used by replay."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tspbot.geometry import densify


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
