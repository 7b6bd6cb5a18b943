"""The O(M) distance used to check timed strokes is never below the true distance to the curve."""

from __future__ import annotations

import itertools

import numpy as np

from tspbot.geometry import ordered_distance, polyline_distance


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


def test_polyline_distance_exact_next_to_a_dense_cluster():
    # A long segment passing a tight cluster of vertices: the point's k nearest vertices all belong to
    # the cluster, yet the nearest part of the curve is the long segment (the validator's false alarm).
    cluster = np.c_[np.linspace(0.4, 0.6, 30), np.full(30, 0.05)]
    curve = np.vstack([[[0.0, 0.0], [1.0, 0.0]], cluster[::-1]])
    pts = np.array([[0.5, 0.001], [0.5, 0.03]])
    brute = np.array([np.min([np.linalg.norm(p - (a + np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
                                                   * (b - a))) for a, b in itertools.pairwise(curve)])
                      for p in pts])
    big = np.repeat(pts, 10_000, axis=0)  # past the small-input shortcut, through the tree path
    assert np.allclose(polyline_distance(big, curve, k=4), np.repeat(brute, 10_000))


def test_polyline_distance_exact_with_long_jumps_and_blocks(monkeypatch):
    """Dense wiggles joined by long jumps (a tour crossing empty paper): the long segments are cut
    for the tree search and the points queried in blocks, and every distance is still the exact one."""
    import importlib

    poly = importlib.import_module("tspbot.geometry.polyline")
    rng = np.random.default_rng(3)
    parts = [np.cumsum(rng.normal(0, 0.01, (200, 3)), axis=0) + rng.uniform(-5, 5, 3) for _ in range(6)]
    curve = np.vstack(parts)  # five jumps of metres between clusters of centimetre steps
    pts = np.vstack([curve[rng.integers(0, len(curve), 300)] + rng.normal(0, 0.02, (300, 3)),
                     rng.uniform(-5, 5, (100, 3))])  # near the wiggles, and anywhere (near a jump)
    A, AB = curve[:-1], np.diff(curve, axis=0)
    f = np.clip(np.einsum("mij,ij->mi", pts[:, None] - A, AB) / (AB**2).sum(1), 0, 1)
    brute = np.linalg.norm(pts[:, None] - (A + f[..., None] * AB), axis=2).min(axis=1)
    assert len(poly._split_long(curve)) > len(curve)  # the jumps were cut
    monkeypatch.setattr(poly, "_QUERY_BLOCK", 37)
    np.testing.assert_allclose(poly.polyline_distance(pts, curve), brute, atol=1e-12)
