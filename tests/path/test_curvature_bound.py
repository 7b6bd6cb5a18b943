"""The hard curvature bound at the paper's settings, Dubins connections, topology-preserving RDP."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.path import bezier_curvature, optimize_path, simplify, smooth
from tspbot.path._dubins import MAX_PIECES, build_word, word_lengths
from tspbot.path._geom import crossing_pairs, polyline_segments

from ._tourgen import _hilbert_index, stipple_points, stipple_tour
from .test_smooth import check_chain, curve_to_polyline

KAPPA = 2.0  # paper: kappa_eps = 2 /mm, d_eps = 0.5 mm


def dense_curvature(bz: np.ndarray, n: int = 2001) -> float:
    """Numpy closed form at n parameters per segment (independent of the compiled kernels)."""
    return float(bezier_curvature(bz, np.linspace(0.0, 1.0, n)).max()) if len(bz) else 0.0


def dense_tour(n: int, seed: int) -> np.ndarray:
    """A stipple tour with the real tours' density (about 0.7 mm mean step, as at 100k points)."""
    s = np.sqrt(n / 100_000)
    return stipple_tour(n, 315.0 * s, 250.0 * s, seed=seed)


@pytest.mark.parametrize("closed", [False, True])
def test_dense_stipple_tour_meets_the_bound_everywhere(closed):
    tour = dense_tour(1500, seed=5)
    steps = np.hypot(*np.diff(tour, axis=0).T)
    assert 0.5 < steps.mean() < 1.0  # as dense as the real tours
    r = optimize_path(tour, d_eps=0.5, kappa_eps=KAPPA, closed=closed)
    assert dense_curvature(r.beziers) <= KAPPA * 1.01
    assert r.stats["max_curvature_per_mm"] <= KAPPA
    assert r.stats["corners_over_curvature"] == 0
    check_chain(r.beziers, r.points, closed)
    if not closed:
        np.testing.assert_allclose(r.beziers[0, 0], tour[0])
        np.testing.assert_allclose(r.beziers[-1, 3], tour[-1])
    # the deviation is measured and reported, the share beyond the bound too
    share = r.stats["deviation_beyond_share"]
    assert 0.0 <= share < 0.2
    assert (share > 0) == (r.stats["max_deviation_mm"] > 0.5 + 0.05) or share < 1e-3


ZIGZAG = np.column_stack([np.tile([0.0, 3.0], 12), 0.3 * np.arange(24)])  # 0.3 mm spacing
HAIRPIN = np.array([[0.0, 0.0], [6.0, 0.0], [0.0, 0.2], [6.0, 0.4], [0.0, 0.4]])
MESSY = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 0.0], [2.0, 0.1], [2.05, 0.1],
                  [0.0, 0.1], [0.0, 0.1], [0.3, 0.35], [3.0, 0.35], [3.0, 0.35]])


@pytest.mark.parametrize("pts", [ZIGZAG, HAIRPIN, MESSY], ids=["zigzag", "hairpin", "messy"])
@pytest.mark.parametrize("closed", [False, True])
def test_sharp_cases_meet_the_bound(pts, closed):
    r = smooth(pts, KAPPA, closed=closed)
    assert dense_curvature(r.beziers) <= KAPPA * 1.01
    check_chain(r.beziers, pts, closed)
    # the reported deviation is the measured one (0.2 mm samples: within 0.1 mm)
    assert curve_to_polyline(r.beziers, pts, closed) <= r.stats["max_deviation_mm"] + 0.1
    o = optimize_path(pts, d_eps=0.5, kappa_eps=KAPPA, closed=closed)
    assert dense_curvature(o.beziers) <= KAPPA * 1.01


def _pose(v):
    return np.array(v[:2], dtype=float), float(v[2])


poses = st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-np.pi, np.pi))


@settings(max_examples=60, deadline=None)
@given(poses, poses, st.floats(0.2, 2.0))
def test_dubins_connection_joins_the_poses_within_the_bound(a, b, radius):
    (p0, th0), (p1, th1) = _pose(a), _pose(b)
    lengths = word_lengths(p0[None], np.array([th0]), p1[None], np.array([th1]), radius)[0]
    assert np.isfinite(lengths[:2]).all()  # LSL and RSR always exist
    assert lengths.min() >= np.hypot(*(p1 - p0)) - 1e-9
    out = np.empty((MAX_PIECES, 4, 2))
    for w in np.flatnonzero(np.isfinite(lengths)):
        n = build_word(p0, th0, p1, th1, radius, int(w), out)
        if n == 0:  # only for coinciding poses: nothing to draw
            assert lengths[w] < 1e-5
            continue
        bz = out[:n].copy()
        np.testing.assert_allclose(bz[0, 0], p0, atol=1e-12)
        np.testing.assert_allclose(bz[-1, 3], p1, atol=1e-12)
        np.testing.assert_allclose(bz[1:, 0], bz[:-1, 3], atol=1e-9)
        for d, th in ((bz[0, 1] - bz[0, 0], th0), (bz[-1, 3] - bz[-1, 2], th1)):
            if np.hypot(*d) > 1e-9:
                assert d @ np.array([np.cos(th), np.sin(th)]) / np.hypot(*d) > 1 - 1e-9
        assert dense_curvature(bz, 201) <= 1.002 / radius
        # arc length of the cubics matches the word's length
        t = np.linspace(0, 1, 200)[:, None]
        pts = ((1 - t) ** 3 * bz[:, None, 0] + 3 * (1 - t) ** 2 * t * bz[:, None, 1]
               + 3 * (1 - t) * t * t * bz[:, None, 2] + t**3 * bz[:, None, 3])
        ln = np.hypot(*np.diff(pts, axis=1).transpose(2, 0, 1)).sum()
        assert ln == pytest.approx(lengths[w], rel=1e-3, abs=1e-6)


def test_dubins_straight_ahead_is_the_straight_line():
    p0, p1 = np.array([1.0, 1.0]), np.array([4.0, 5.0])
    th = float(np.arctan2(4.0, 3.0))
    lengths = word_lengths(p0[None], np.array([th]), p1[None], np.array([th]), 0.5)[0]
    assert lengths.min() == pytest.approx(5.0)


def _new_crossings(p: np.ndarray, kept: np.ndarray, closed: bool) -> int:
    """Crossings of the simplified polyline that no crossing of the tour's edges in those spans explains."""
    if closed:
        p = np.vstack([p, p[:1]])
        kept = np.concatenate([kept, [len(p) - 1]])
    tp = crossing_pairs(polyline_segments(p), 1.0, True)
    sp = crossing_pairs(polyline_segments(p[kept]), 1.0, True)
    span = np.sort(np.searchsorted(kept, tp, side="right") - 1, axis=1)
    own = set(map(tuple, span.tolist()))
    return sum(tuple(x) not in own for x in sp.tolist())


def _max_removed(p, kept, closed):
    idx = list(kept) + ([len(p)] if closed else [])
    q = np.vstack([p, p[:1]]) if closed else p
    worst = 0.0
    for a, b in itertools.pairwise(idx):
        if b - a > 1:
            d, pts = q[b] - q[a], q[a + 1 : b]
            t = np.clip((pts - q[a]) @ d / max(float(d @ d), 1e-300), 0, 1)
            worst = max(worst, float(np.hypot(*(pts - q[a] - t[:, None] * d).T).max()))
    return worst


@pytest.mark.parametrize("closed", [False, True])
def test_topology_preserving_rdp(closed):
    pts = stipple_points(3000, 40.0, 32.0, seed=2)
    tour = pts[np.argsort(_hilbert_index(pts), kind="stable")]  # raw Hilbert order: RDP creates crossings
    plain = simplify(tour, 0.5, closed=closed)
    kept = simplify(tour, 0.5, closed=closed, preserve_topology=True)
    assert _new_crossings(tour, plain, closed) > 0  # the case is not vacuous
    assert _new_crossings(tour, kept, closed) == 0
    assert set(plain.tolist()) <= set(kept.tolist())
    assert _max_removed(tour, kept, closed) <= 0.5 + 1e-12
    np.testing.assert_array_equal(kept, simplify(tour, 0.5, closed=closed, preserve_topology=True,
                                                 _reference=True))
