"""The deviation contract: figures against the simplified polyline and the tour, checked independently."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tspbot.path import bezier_curvature, optimize_path, sample_chain, smooth
from tspbot.path._geom import polyline_segments

from ._tourgen import stipple_tour

KAPPA = 2.0


def _dist(pts: np.ndarray, poly: np.ndarray, closed: bool) -> np.ndarray:
    """Brute-force distance from each point to the polyline."""
    seg = polyline_segments(poly, closed)
    a, d = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]
    t = np.clip(((pts[:, None] - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
    return np.hypot(*(pts[:, None] - a - t[..., None] * d).transpose(2, 0, 1)).min(axis=1)


def _both_ways(bz: np.ndarray, poly: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    curve = sample_chain(bz, 0.02)
    return _dist(curve, poly, closed), _dist(poly, curve, False)


@pytest.mark.parametrize("closed", [False, True])
def test_reported_figures_match_independent_measurement(closed):
    tour = stipple_tour(300, 17, 14, seed=11)  # the dense case: about 1 mm spacing
    r = optimize_path(tour, closed=closed)
    st_ = r.stats
    assert st_["simplified_limit_mm"] == 0.5
    assert st_["tour_limit_mm"] == 0.5 + 0.5
    simp = tour[r.kept_indices]
    # the stage samples the curve every 0.2 mm (simplified) / 0.1 mm (tour): a curve maximum may fall
    # between samples (up to half a step); so may this check's, 0.02 mm apart (the distance is
    # 1-Lipschitz along the curve); vertex distances go to the chords (sag < 0.02 mm)
    for name, poly, lim, step in (("simplified", simp, 0.5, 0.2), ("tour", tour, 1.0, 0.1)):
        dc, dv = _both_ways(r.beziers, poly, closed)
        tol = 0.02
        assert dc.max() - step / 2 - 1e-9 <= st_[f"{name}_curve_max_mm"] <= dc.max() + 0.01 + 1e-9
        assert st_[f"{name}_vertex_max_mm"] == pytest.approx(dv.max(), abs=tol)
        assert st_[f"{name}_vertex_p99_mm"] == pytest.approx(np.percentile(dv, 99), abs=tol)
        # counts beyond the limit agree except for vertices within the tolerance of it
        sure_beyond = int((dv > lim + tol).sum())
        maybe = int((dv > lim - tol).sum())
        assert sure_beyond <= st_[f"{name}_vertices_beyond"] <= maybe
        assert st_[f"{name}_max_mm"] == max(st_[f"{name}_curve_max_mm"], st_[f"{name}_vertex_max_mm"])
    assert st_["corners_beyond_deviation"] == st_["simplified_vertices_beyond"]
    assert st_["points_beyond_share"] == st_["tour_vertices_beyond_share"]
    assert st_["deviation_beyond_share"] == st_["tour_curve_beyond_share"]
    assert st_["max_deviation_simplified_mm"] == st_["simplified_max_mm"]


@pytest.mark.parametrize("closed", [False, True])
def test_vertices_move_at_most_max_deviation(closed):
    tour = stipple_tour(300, 17, 14, seed=5)
    for dmax in (0.3, 0.5):
        r = optimize_path(tour, closed=closed, max_deviation=dmax)
        assert r.stats["vertices_moved"] > 0  # the dense case does move vertices
        assert r.stats["max_vertex_move_mm"] <= dmax + 1e-9


def test_feasible_scale_meets_the_contract_both_ways():
    # 4 mm spacing: every corner has room for a turn of radius 1 / kappa within the bound
    tour = stipple_tour(120, 10, 8, seed=3) * 4.0
    r = optimize_path(tour, d_eps=0.5, kappa_eps=KAPPA, max_deviation=0.5)
    st_ = r.stats
    dc, dv = _both_ways(r.beziers, tour[r.kept_indices], False)
    assert st_["corners_beyond_deviation"] == int((dv > 0.5 + 0.02).sum()) == 0
    assert dc.max() <= 0.5 + 0.02
    assert st_["tour_vertices_beyond"] == 0
    assert st_["tour_curve_beyond_share"] == 0.0
    assert st_["max_curvature_per_mm"] <= KAPPA


@pytest.mark.parametrize("turn_deg", [20.0, 60.0, 90.0, 110.0, 118.0, 120.0, 125.0, 135.0, 150.0, 160.0,
                                      170.0, 176.0])
def test_single_corner_with_long_legs_stays_within_max_deviation(turn_deg):
    th = np.radians(turn_deg)
    p = np.array([[-5.0, 0.0], [0.0, 0.0], [5.0 * np.cos(th), 5.0 * np.sin(th)]])
    r = smooth(p, KAPPA, max_deviation=0.5)
    dc, dv = _both_ways(r.beziers, p, False)
    assert max(dc.max(), dv.max()) <= 0.5 + 0.01
    assert r.stats["corners_beyond_deviation"] == 0
    assert r.stats["max_curvature_per_mm"] <= KAPPA


@pytest.mark.parametrize("turn_deg", [179.0, 179.9])
def test_hairpin_costs_about_the_turning_radius(turn_deg):
    # A curvature-bounded U-turn spans 2 / kappa across, so some point is >= ~1 / kappa off the legs:
    # the contract allows it; the stage must stay close to that minimum and count the corner.
    th = np.radians(turn_deg)
    p = np.array([[-5.0, 0.0], [0.0, 0.0], [5.0 * np.cos(th), 5.0 * np.sin(th)]])
    r = smooth(p, KAPPA, max_deviation=0.5)
    dc, dv = _both_ways(r.beziers, p, False)
    assert max(dc.max(), dv.max()) <= 1.1 / KAPPA
    assert r.stats["max_curvature_per_mm"] <= KAPPA
    assert dv.max() >= 0.45  # no curvature-bounded turn does much better here
    assert abs(r.stats["deviation_vertex_max_mm"] - dv.max()) <= 0.02  # and the figure says so
    assert r.stats["corners_beyond_deviation"] == r.stats["deviation_vertices_beyond"]


# Integer grids give repeated points, collinear runs, hairpins and overlapping back-tracks.
grid = arrays(np.float64, st.tuples(st.integers(2, 40), st.just(2)), elements=st.integers(-5, 5).map(float))


@settings(max_examples=40, deadline=None)
@given(p=grid, scale=st.sampled_from([0.4, 1.0, 3.0]), closed=st.booleans())
def test_both_steps_on_degenerate_polylines(p, scale, closed):
    p = p * scale
    r = optimize_path(p, closed=closed)
    st_ = r.stats
    if len(r.points) >= 2:
        # RDP's bound: every input vertex lies within d_eps of the simplified polyline
        assert _dist(p, r.points, closed and len(r.points) > 2).max() <= 0.5 + 1e-9
    if len(r.beziers):
        curve = sample_chain(r.beziers, 0.05)
        assert np.all(np.isfinite(curve))
        assert st_["max_curvature_per_mm"] <= KAPPA
        k = bezier_curvature(r.beziers, np.linspace(0.0, 1.0, 501))
        assert k.max() <= KAPPA * 1.01  # between the stage's samples too
    assert st_["max_vertex_move_mm"] <= 0.5 + 1e-9
    assert st_["crossings_after"] <= max(st_["crossings_before"], st_["crossings_simplified"])
