"""Point sets shared by the tour tests (small, so that the suite stays fast)."""

from __future__ import annotations

import numpy as np


def random_points(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 2)) * 100.0


def clustered_points(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.random((6, 2)) * 1000.0
    lab = rng.integers(0, 6, n)
    return centres[lab] + rng.normal(scale=3.0, size=(n, 2))


def grid_points(nx: int, ny: int) -> np.ndarray:
    gx, gy = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    return np.column_stack([gx.ravel(), gy.ravel()])


def duplicate_points(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = np.round(rng.random((n // 3, 2)) * 20.0)  # many coincident points on a coarse lattice
    return base[rng.integers(0, base.shape[0], n)]


POINT_SETS = {
    "random": lambda: random_points(600, 1),
    "clustered": lambda: clustered_points(600, 2),
    "collinear_grid": lambda: grid_points(25, 24),
    "duplicates": lambda: duplicate_points(600, 3),
    "one_line": lambda: np.column_stack(
        [np.random.default_rng(4).permutation(200).astype(float) % 37, np.zeros(200)]
    ),
}
