"""Both steps on synthetic stipple tours: reported figures against independent measurements."""

from __future__ import annotations

import numpy as np
import pytest

from tspbot.drawing import Stroke
from tspbot.errors import ParameterError
from tspbot.path import count_crossings, optimize_path, sample_chain
from tspbot.path._geom import count_crossings_ref, polyline_segments

from ._tourgen import stipple_tour

KEYS = {"points_before", "points_after", "max_deviation_mm", "max_curvature_per_mm",
        "joints_adjusted_share", "corners_rounded", "crossings_before", "crossings_after", "seconds"}


def _two_sided(curve: np.ndarray, poly: np.ndarray, closed: bool) -> float:
    def d(pts, segs):
        a, dd = segs[None, :, :2], segs[None, :, 2:] - segs[None, :, :2]
        t = np.clip(((pts[:, None] - a) * dd).sum(-1) / np.maximum((dd * dd).sum(-1), 1e-300), 0, 1)
        return np.hypot(*(pts[:, None] - a - t[..., None] * dd).transpose(2, 0, 1)).min(axis=1)
    return float(max(d(curve, polyline_segments(poly, closed)).max(),
                     d(poly, polyline_segments(curve, False)).max()))


@pytest.mark.parametrize("closed", [False, True])
def test_stipple_tour_figures(closed):
    tour = stipple_tour(250, 16, 13, seed=7)
    r = optimize_path(tour, closed=closed)
    assert set(r.stats) >= KEYS
    assert r.stats["points_before"] == len(tour)
    assert r.stats["points_after"] == len(r.kept_indices) < len(tour)
    assert np.all(np.diff(r.kept_indices) > 0)
    np.testing.assert_array_equal(r.points, tour[r.kept_indices])
    # deviation between the tour and the drawn curve, measured independently (0.05 mm samples)
    dev = _two_sided(sample_chain(r.beziers, 0.05), tour, closed)
    assert dev == pytest.approx(r.stats["max_deviation_mm"], abs=0.06)
    assert r.stats["crossings_before"] == count_crossings_ref(polyline_segments(tour, closed))
    assert r.stats["crossings_after"] <= max(r.stats["crossings_before"], r.stats["crossings_simplified"])
    if closed:
        np.testing.assert_allclose(r.beziers[0, 0], r.beziers[-1, 3])
    else:
        np.testing.assert_allclose(r.beziers[0, 0], tour[0])
        np.testing.assert_allclose(r.beziers[-1, 3], tour[-1])


def test_feasible_scale_meets_both_bounds_along_the_whole_curve():
    tour = stipple_tour(120, 10, 8, seed=3) * 4.0  # 4 mm spacing
    r = optimize_path(tour, d_eps=0.5, kappa_eps=2.0, max_deviation=0.5)
    assert r.stats["corners_over_curvature"] == 0
    assert r.stats["max_curvature_per_mm"] <= 2.0
    assert r.stats["crossings_after"] <= r.stats["crossings_before"]


def test_two_point_and_degenerate_tours():
    r = optimize_path(np.array([[0.0, 0.0], [10.0, 0.0]]))
    assert r.beziers.shape == (1, 4, 2)
    assert r.stats["max_curvature_per_mm"] == 0.0
    r = optimize_path(np.array([[0.0, 0.0], [0.0, 0.0], [10.0, 0.0], [10.0, 0.0]]))
    assert r.kept_indices.tolist() == [0, 2]
    r = optimize_path(np.array([[1.0, 1.0]]))
    assert r.beziers.shape == (0, 4, 2)


def test_stroke_polyline_uses_sample_chain():
    tour = stipple_tour(80, 8, 8, seed=1)
    r = optimize_path(tour)
    s = Stroke(r.points, r.beziers)
    pl = s.polyline(0.2)
    assert np.hypot(*np.diff(pl, axis=0).T).max() <= 0.2 + 1e-12
    np.testing.assert_allclose(pl, sample_chain(r.beziers, 0.2))


def test_count_crossings():
    segs = np.array([[0, 0, 2, 2], [0, 2, 2, 0], [5, 5, 6, 6.0]])
    assert count_crossings(segs) == 1


def test_bad_parameters():
    with pytest.raises(ParameterError):
        optimize_path(np.zeros((3, 2)), d_eps=-0.1)
    with pytest.raises(ParameterError):
        optimize_path(np.array([[0, 0], [1, 1.0]]), kappa_eps=-2)
