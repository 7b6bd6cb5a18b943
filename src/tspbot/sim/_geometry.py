"""Densified polylines stacked, and nearest-distance checks, used by replay."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from tspbot.geometry import densify


def stack_dense(polylines: Sequence[np.ndarray], step_mm: float) -> np.ndarray:
    """All polylines densified at ``step_mm`` and stacked, shape (K, 2) (empty (0, 2) if none)."""
    parts = [densify(p, step_mm) for p in polylines if len(p)]
    return np.vstack(parts) if parts else np.empty((0, 2))


#: First search radius of :func:`nearest_distance` (mm). Replayed ink lies within hundredths of a
#: millimetre of the plan, so almost every query ends inside it; the rest are searched again without
#: a bound, so the distances are exact whatever this is (it only sets the speed).
_FIRST_RADIUS_MM = 1.0


def nearest_distance(query: np.ndarray, reference: np.ndarray, *,
                     workers: int | None = None) -> np.ndarray:
    """Distance from each query point (N, 2) to the nearest reference point (M, 2); inf if M = 0.

    Exact: a bounded search (``_FIRST_RADIUS_MM``) first, which prunes most of the tree for points
    that lie on the reference curves (a third of the unbounded query's time on a replay), then an
    unbounded one for the points it left without a neighbour. ``workers``: threads of the query
    (default: up to 2 of the machine's cores; scipy releases the GIL while it searches).
    """
    from scipy.spatial import cKDTree

    if len(query) == 0:
        return np.empty(0)
    if len(reference) == 0:
        return np.full(len(query), np.inf)
    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    # an unbalanced, uncompacted tree builds in half the time and answers as fast for these queries
    tree = cKDTree(reference, balanced_tree=False, compact_nodes=False)
    d, _ = tree.query(query, k=1, distance_upper_bound=_FIRST_RADIUS_MM, workers=workers)
    d = np.asarray(d, dtype=np.float64)
    far = ~np.isfinite(d)
    if far.any():
        d[far] = tree.query(query[far], k=1, workers=workers)[0]
    return d
