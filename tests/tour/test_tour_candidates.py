"""Cluster-aware candidates (issue 27): alpha-nearness lists, the clustered-set test, the ascent,
and the kick phase's guarantee that the best tour never lengthens."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import distance_matrix
from tour_fixtures import clustered_points, duplicate_points, grid_points, random_points

from tspbot.tour import _construct, _solver, count_crossings, solve_tour


def _optimal_tour(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Brute force (n <= 9): the optimal tour and the margin to the second best length."""
    n = pts.shape[0]
    d = distance_matrix(pts, pts)
    perms = np.array([(0, *q) for q in itertools.permutations(range(1, n)) if q[0] < q[-1]])
    lengths = d[perms, np.roll(perms, -1, axis=1)].sum(axis=1)
    best = np.argsort(lengths)[:2]
    return perms[best[0]], float(lengths[best[1]] - lengths[best[0]])


def _missing(neigh: np.ndarray, order: np.ndarray) -> int:
    """Tour edges found in neither end's candidate list."""
    have = {(i, int(c)) for i in range(neigh.shape[0]) for c in neigh[i] if c >= 0}
    return sum(
        (int(a), int(b)) not in have and (int(b), int(a)) not in have
        for a, b in zip(order, np.roll(order, -1), strict=True)
    )


def _small_instances(count: int = 60):
    """Uniform, three-blob and two-blob 9-point sets with a unique optimal tour."""
    rng = np.random.default_rng(0)
    out = []
    for t in range(count):
        kind = t % 3
        if kind == 0:
            p = rng.random((9, 2)) * 100.0
        elif kind == 1:
            c = rng.random((3, 2)) * 100.0
            p = np.repeat(c, 3, axis=0) + rng.normal(scale=2.0, size=(9, 2))
        else:
            c = rng.random((2, 2)) * 100.0
            p = c[rng.integers(0, 2, 9)] + rng.normal(scale=3.0, size=(9, 2))
        order, margin = _optimal_tour(p)
        if margin > 1e-6:
            out.append((p, order))
    return out


def test_alpha_candidates_contain_the_optimal_tour():
    # 6 of the 8 other points per list: every optimal edge is there on every instance; with 5, the
    # alpha lists miss fewer optimal edges than the Delaunay + nearest lists do
    insts = _small_instances()
    assert len(insts) >= 50
    for pts, order in insts:
        assert _missing(_construct.alpha_candidate_lists(pts, 6, ascent=30), order) == 0
    miss_alpha = sum(
        _missing(_construct.alpha_candidate_lists(pts, 5, ascent=30), o) > 0 for pts, o in insts
    )
    miss_near = sum(_missing(_construct.candidate_lists(pts, 5), o) > 0 for pts, o in insts)
    assert miss_alpha < miss_near


@pytest.mark.parametrize(
    "pts", [random_points(300, 1), clustered_points(300, 2), duplicate_points(300, 3)]
)
@pytest.mark.parametrize("ascent", [0, 30])
def test_alpha_lists_are_valid(pts, ascent):
    neigh = _construct.alpha_candidate_lists(pts, 8, ascent=ascent)
    d = distance_matrix(pts, pts)
    np.fill_diagonal(d, np.inf)
    for i in range(pts.shape[0]):
        row = neigh[i][neigh[i] >= 0]
        assert len(row) >= 3
        assert i not in row
        assert len(set(row)) == len(row)
        dr = d[i, row]
        assert np.all(np.diff(dr) >= -1e-12)  # sorted by distance, like candidate_lists
        # the three nearest are always kept
        assert dr[2] <= np.sort(d[i])[2] + 1e-9


def test_ascent_raises_the_lower_bound():
    # the penalties make the spanning tree a better (larger) Held-Karp bound, below the tour length
    pts = clustered_points(400, 5)
    n = pts.shape[0]
    x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    tri = _construct.delaunay_neighbours(pts, _construct.delaunay_edges(pts))
    ea, eb = _construct._sparse_edges(n, _construct.nearest_neighbours(pts, 3), *tri)

    def bound(pi):
        w = np.hypot(x[ea] - x[eb], y[ea] - y[eb]) + pi[ea] + pi[eb]
        tree = _construct._tree_degrees(
            n,
            ea,
            eb,
            w,
            np.argsort(w),
            np.empty(n, np.int64),
            np.zeros(n, np.int64),
            np.zeros(0),
        )
        return tree - 2.0 * pi.sum()

    b0 = bound(np.zeros(n))
    b30 = bound(_construct._ascent(x, y, ea, eb, 30))
    tour = solve_tour(pts, time_limit=None, max_kicks=2000, seed=0).length
    assert b0 < b30 < tour


def test_clustered_sets_get_alpha_candidates():
    rng = np.random.default_rng(1)
    centres = rng.random((30, 2)) * 1e6
    blobs = centres[rng.integers(0, 30, 3000)] + rng.normal(scale=2e3, size=(3000, 2))
    _, info = _construct.auto_candidate_lists(blobs, 8)
    assert info["kind"] == "alpha"
    assert info["long_edge_share"] > 0.05
    for pts in (random_points(3000, 2), grid_points(40, 40), duplicate_points(500, 1)):
        neigh, info = _construct.auto_candidate_lists(pts, 8)
        assert info["kind"] == "delaunay"
        # the lists of the engine before issue 27, unchanged
        assert np.array_equal(neigh, _construct.candidate_lists(pts, 8))


def test_alpha_engine_is_deterministic_and_crossing_free():
    rng = np.random.default_rng(4)
    centres = rng.random((12, 2)) * 1e5
    pts = centres[rng.integers(0, 12, 1500)] + rng.normal(scale=300.0, size=(1500, 2))
    a = solve_tour(pts, time_limit=None, max_kicks=3000, seed=7)
    b = solve_tour(pts, time_limit=None, max_kicks=3000, seed=7)
    assert a.stats["candidate_kind"] == "alpha"
    assert np.array_equal(a.order, b.order)
    assert count_crossings(pts, a.order) == 0


@pytest.mark.parametrize("kind", ["grid", "blobs"])
def test_kicks_never_lengthen_the_best_tour(monkeypatch, kind):
    # a plateau set (a jittered grid: many near-equal distances) and a clustered set, with a large
    # acceptance threshold: kicks may lengthen the working tour, but the kick phase hands back the
    # shortest tour it saw, never longer than the local optimum it started from
    if kind == "grid":
        pts = grid_points(30, 30) + np.random.default_rng(0).normal(scale=1e-3, size=(900, 2))
    else:
        rng = np.random.default_rng(2)
        c = rng.random((10, 2)) * 1e4
        pts = c[rng.integers(0, 10, 900)] + rng.normal(scale=50.0, size=(900, 2))
    monkeypatch.setattr(_solver, "_ACCEPT", 8.0)
    for kicks in (500, 3000):
        res = solve_tour(pts, time_limit=None, max_kicks=kicks, seed=3)
        assert res.stats["accept_max"] > 0.0
        assert res.stats["ils_length"] <= res.stats["local_search_length"] + 1e-6
        assert res.length <= res.stats["local_search_length"] + 1e-6


def test_alpha_lists_on_degenerate_sets():
    # collinear points (no triangulation: the tree is a forest of nearest-neighbour edges), a
    # subnormal extent, coincident points, and a clustered set with duplicates
    rng = np.random.default_rng(3)
    line = np.c_[np.arange(12.0), 2.0 * np.arange(12.0)]
    dup_blobs = np.repeat(clustered_points(200, 6), 2, axis=0)
    for pts in (line, rng.random((50, 2)) * 1e-300, np.ones((20, 2)), dup_blobs):
        neigh = _construct.alpha_candidate_lists(pts, 8, ascent=10)
        assert np.all(neigh[:, 0] >= 0)
        assert np.all(neigh != np.arange(pts.shape[0])[:, None])
        res = solve_tour(pts, time_limit=None, max_kicks=200, seed=0)
        assert np.array_equal(np.sort(res.order), np.arange(pts.shape[0]))


def test_clustered_sets_get_their_own_schedule(monkeypatch):
    # from _LARGE_MIN points, a set that the candidates' test finds clustered gets the clustered
    # threshold schedule; stipple-like and grid-like sets keep theirs, and small sets stay "small"
    pts = clustered_points(1500, 9)
    x, y = pts[:, 0].copy(), pts[:, 1].copy()
    neigh = _construct.candidate_lists(pts, 8)
    big = _solver._LARGE_MIN
    assert _solver._instance_kind(x, y, neigh, big, 0.1) == "clustered"
    assert _solver._instance_kind(x, y, neigh, big, 0.0005) == "large"
    assert _solver._instance_kind(x, y, neigh, big, None) == "large"
    assert _solver._instance_kind(x, y, neigh, big - 1, 0.1) == "small"
    grid = grid_points(30, 30)
    gn = _construct.candidate_lists(grid, 8)
    assert _solver._instance_kind(grid[:, 0].copy(), grid[:, 1].copy(), gn, big, 0.1) == "plateau"
    monkeypatch.setattr(_solver, "_LARGE_MIN", 1000)
    res = solve_tour(pts, time_limit=None, max_kicks=3000, seed=1)
    assert res.stats["long_edge_share"] >= _solver._CLUSTERED_SCHEDULE
    assert res.stats["accept_schedule"] == "clustered"
    assert res.stats["accept_top"] == _solver._SCHEDULES["clustered"][1]
    assert res.stats["lk_depth"] == _solver._LK_DEPTH["clustered"]
    assert count_crossings(pts, res.order) == 0
    # the delaunay lists (an A/B override) measure the share too, so the schedule is the same
    monkeypatch.setattr(_solver, "_CANDIDATES", "delaunay")
    res = solve_tour(pts, time_limit=None, max_kicks=3000, seed=1)
    assert res.stats["candidate_kind"] == "delaunay"
    assert res.stats["accept_schedule"] == "clustered"
    uni = solve_tour(random_points(1500, 3), time_limit=None, max_kicks=100, seed=1)
    assert uni.stats["accept_schedule"] == "large"
