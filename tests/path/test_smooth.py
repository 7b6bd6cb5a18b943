"""Curvature-bounded Bézier splines: bounds checked with an independent dense sampler."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.errors import InputError, ParameterError
from tspbot.path import bezier_curvature, max_curvature, sample_chain, smooth
from tspbot.path._geom import count_crossings_ref, polyline_segments
from tspbot.path._curvature_repair import sub_segments

from ._tourgen import stipple_tour

KAPPA = 2.0


def dense_curvature(bz: np.ndarray, n: int = 2001) -> float:
    """Independent check: numpy closed form at n parameters per segment (not the compiled kernel)."""
    return float(bezier_curvature(bz, np.linspace(0.0, 1.0, n)).max()) if len(bz) else 0.0


def curve_to_polyline(bz: np.ndarray, poly: np.ndarray, closed: bool) -> float:
    """Brute-force max distance from dense curve samples to the polyline."""
    s = sample_chain(bz, 0.05)
    seg = polyline_segments(poly, closed)
    a, d = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]
    t = np.clip(((s[:, None] - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
    return float(np.hypot(*(s[:, None] - a - t[..., None] * d).transpose(2, 0, 1)).min(axis=1).max())


def check_chain(bz: np.ndarray, points: np.ndarray, closed: bool) -> None:
    assert np.all(np.isfinite(bz))
    np.testing.assert_allclose(bz[1:, 0], bz[:-1, 3], atol=1e-12)  # joined
    if closed:
        np.testing.assert_allclose(bz[0, 0], bz[-1, 3], atol=1e-12)
    # G1: the handles on both sides of every joint point the same way
    out = bz[1:, 1] - bz[1:, 0]
    inc = bz[:-1, 3] - bz[:-1, 2]
    n_o, n_i = np.hypot(*out.T), np.hypot(*inc.T)
    ok = (n_o > 1e-12) & (n_i > 1e-12)
    cos = (out[ok] * inc[ok]).sum(1) / (n_o[ok] * n_i[ok])
    assert cos.min(initial=1.0) > 1 - 1e-9


def test_straight_line_stays_straight():
    p = np.column_stack([np.linspace(0, 20, 15), np.linspace(0, 5, 15)])
    r = smooth(p, KAPPA)
    d = np.array([20.0, 5.0]) / np.hypot(20, 5)
    rel = r.beziers.reshape(-1, 2) - p[0]
    assert np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]).max() < 1e-9  # every control point on the line
    assert dense_curvature(r.beziers) < 1e-9
    assert r.stats["corners_rounded"] == 0
    np.testing.assert_allclose(r.beziers[:, 0], p[:-1])  # interpolates the vertices


def test_two_point_path_is_one_straight_segment():
    r = smooth(np.array([[1.0, 2.0], [4.0, 6.0]]), KAPPA)
    assert r.beziers.shape == (1, 4, 2)
    np.testing.assert_allclose(r.beziers[0, 0], [1, 2])
    np.testing.assert_allclose(r.beziers[0, 3], [4, 6])
    assert dense_curvature(r.beziers) < 1e-9


def test_duplicates_are_removed_first():
    p = np.array([[0, 0], [2, 0], [2, 0], [3, 1.5], [3, 1.5], [3, 1.5], [5, 2]], float)
    a = smooth(p, KAPPA)
    b = smooth(np.unique(p, axis=0)[[0, 1, 2, 3]], KAPPA)
    np.testing.assert_allclose(a.beziers, b.beziers)
    assert a.stats["duplicates_removed"] == 3
    assert smooth(np.ones((4, 2)), KAPPA).beziers.shape == (0, 4, 2)


@pytest.mark.parametrize("closed", [False, True])
def test_gentle_curve_is_interpolated_within_bounds(closed):
    ang = np.linspace(0, 2 * np.pi if closed else np.pi, 24, endpoint=not closed)
    p = np.column_stack([5 * np.cos(ang), 5 * np.sin(ang)])
    r = smooth(p, KAPPA, closed=closed)
    check_chain(r.beziers, p, closed)
    assert r.stats["corners_rounded"] == 0
    np.testing.assert_allclose(r.beziers[:, 0], p[: len(r.beziers)])
    assert dense_curvature(r.beziers) <= KAPPA
    assert curve_to_polyline(r.beziers, p, closed) <= 0.5
    # a circle of radius 5 has curvature 0.2: the spline should be close to that
    assert 0.15 < dense_curvature(r.beziers) < 0.3


@pytest.mark.parametrize("pts", [
    [[0, 0], [5, 0], [0, 0.3]],                      # hairpin
    [[0, 0], [2, 0], [4, 0], [2, 0]],                # exact reversal (collinear, backtracking)
    [[0, 0], [3, 0], [3, 1.2], [6, 1.2]],            # a 1.2 mm step: two right angles
])
def test_sharp_corners_are_rounded_within_both_bounds(pts):
    p = np.array(pts, float)
    r = smooth(p, KAPPA)
    check_chain(r.beziers, p, False)
    assert r.stats["corners_rounded"] >= 1
    assert r.stats["corners_over_curvature"] == 0
    assert dense_curvature(r.beziers) <= KAPPA
    assert curve_to_polyline(r.beziers, p, False) <= 0.55  # a hairpin loop: radius 1.02 / kappa
    np.testing.assert_allclose(r.beziers[0, 0], p[0])
    np.testing.assert_allclose(r.beziers[-1, 3], p[-1])
    assert r.stats["crossings_curve"] == 0


@pytest.mark.parametrize("closed", [False, True])
def test_tour_reported_figures_match_independent_checks(closed):
    tour = stipple_tour(150, 12, 10, seed=4) * 3.0  # 3 mm spacing: the bounds can be met
    r = smooth(tour, KAPPA, closed=closed)
    check_chain(r.beziers, tour, closed)
    k = dense_curvature(r.beziers)
    assert k == pytest.approx(r.stats["max_curvature_per_mm"], rel=0.02)
    if r.stats["corners_over_curvature"] == 0 and r.stats["segments_failing"] == 0:
        assert k <= KAPPA
    assert curve_to_polyline(r.beziers, tour, closed) <= r.stats["max_deviation_mm"] + 0.01
    # no new crossings (the same piecewise-linear approximation, counted by brute force)
    assert count_crossings_ref(sub_segments(r.beziers, 6)) == r.stats["crossings_curve"]
    assert r.stats["crossings_curve"] <= count_crossings_ref(polyline_segments(tour, closed))


def test_dense_tour_keeps_no_new_crossings_and_meets_the_bound():
    tour = stipple_tour(300, 18, 15, seed=2)  # ~1 mm spacing: many corners too tight for 2/mm
    r = smooth(tour, KAPPA)
    check_chain(r.beziers, tour, False)
    assert r.stats["crossings_curve"] <= r.stats["crossings_polyline"]
    assert r.stats["dubins_connections"] > 0  # the hard cases are there
    assert not (max_curvature(r.beziers) > KAPPA).any()
    assert r.stats["corners_over_curvature"] == 0
    assert dense_curvature(r.beziers) <= KAPPA * 1.01


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 24), spread=st.floats(0.05, 6.0),
       closed=st.booleans())
def test_random_polylines_give_valid_chains(seed, n, spread, closed):
    p = np.cumsum(np.random.default_rng(seed).normal(scale=spread, size=(n, 2)), axis=0)
    r = smooth(p, KAPPA, closed=closed and n > 2)
    check_chain(r.beziers, p, closed and n > 2)
    if not closed or n <= 2:
        np.testing.assert_allclose(r.beziers[0, 0], p[0])
        np.testing.assert_allclose(r.beziers[-1, 3], p[-1])
    # the hard bound, whatever the geometry (0.05 mm random steps included)
    assert r.stats["corners_over_curvature"] == 0
    assert dense_curvature(r.beziers, 501) <= KAPPA * 1.01


def test_bad_parameters():
    p = np.array([[0, 0], [1, 1.0]])
    with pytest.raises(ParameterError):
        smooth(p, 0.0)
    with pytest.raises(ParameterError):
        smooth(p, 2.0, max_deviation=-1)
    with pytest.raises(InputError):
        smooth(np.zeros((3,)), 2.0)
    with pytest.raises(ParameterError):
        max_curvature(np.zeros((1, 4, 2)), samples=0)
