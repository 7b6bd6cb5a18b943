"""The O(M) distance used to check timed strokes is never below the true distance to the curve."""

from __future__ import annotations

import numpy as np

from tspbot.motion._job import ordered_distance
from tspbot.motion.validate import polyline_distance


def test_ordered_distance_bounds_the_true_distance():
    rng = np.random.default_rng(5)
    s = np.linspace(0, 6 * np.pi, 400)
    curve = np.c_[np.cos(s) * (1 + 0.1 * s), np.sin(s) * (1 + 0.1 * s), 0.01 * s]
    # points in order along the curve, densified and jittered off it
    t = np.linspace(0, len(curve) - 1, 1600)
    i = np.minimum(t.astype(int), len(curve) - 2)
    pts = curve[i] + (t - i)[:, None] * (curve[i + 1] - curve[i]) + rng.normal(0, 0.003, (len(t), 3))
    got = ordered_distance(pts, curve, 4)
    true = polyline_distance(pts, curve)
    assert np.all(got >= true - 1e-12)
    assert np.allclose(got, true, atol=1e-9)  # points taken in order: the window finds the nearest


def test_ordered_distance_single_vertex():
    d = ordered_distance(np.array([[3.0, 4.0]]), np.array([[0.0, 0.0]]), 4)
    assert d[0] == 5.0
