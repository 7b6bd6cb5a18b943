"""Compiled kernels against plain numpy references: candidates, greedy, move bookkeeping, kicks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import distance_matrix
from tour_fixtures import clustered_points, duplicate_points, random_points

from tspbot.tour import _construct
from tspbot.tour import _local_search as ls
from tspbot.tour._solver import tour_length_float


def _state(n):
    return (
        np.empty(n, np.int64),
        np.zeros(n, np.uint8),
        np.empty((1 << 12, 2), np.int64),
        np.zeros(ls.STATE_SIZE, np.int64),
    )


def _greedy_start(pts):
    """Coordinates, candidate lists (8) and the greedy tour with its positions, for the kernels."""
    x, y = pts[:, 0].copy(), pts[:, 1].copy()
    neigh = _construct.candidate_lists(pts, 8)
    tour = _construct.greedy_tour(pts, neigh).astype(np.int64)
    pos = np.empty(pts.shape[0], np.int64)
    pos[tour] = np.arange(pts.shape[0])
    return x, y, neigh, tour, pos


@pytest.mark.parametrize(
    "pts", [random_points(300, 1), clustered_points(300, 2), duplicate_points(300, 3)]
)
def test_candidates_contain_nearest(pts):
    neigh = _construct.candidate_lists(pts, 8, n_nearest=5)
    d = distance_matrix(pts, pts)
    np.fill_diagonal(d, np.inf)
    for i in range(pts.shape[0]):
        row = neigh[i][neigh[i] >= 0]
        assert i not in row
        assert len(set(row)) == len(row)
        # sorted by distance and at least as close as the 5th nearest neighbour for the first five
        dr = d[i, row]
        assert np.all(np.diff(dr) >= -1e-12)
        assert dr[min(4, len(dr) - 1)] <= np.sort(d[i])[4] + 1e-9


@pytest.mark.parametrize("pts", [random_points(400, 7), clustered_points(300, 8)])
def test_delaunay_neighbours_match_qhull(pts):
    # GEOS gives the triangulation as coordinates; read back as point ids it must be Qhull's
    # (points in general position have one Delaunay triangulation)
    from scipy.spatial import Delaunay

    indptr, indices = _construct.delaunay_neighbours(pts, _construct.delaunay_edges(pts))
    ip, ix = Delaunay(pts).vertex_neighbor_vertices
    for i in range(pts.shape[0]):
        assert set(indices[indptr[i] : indptr[i + 1]]) == set(ix[ip[i] : ip[i + 1]])


def test_degenerate_sets_still_get_candidates():
    # collinear points (no triangle), a subnormal extent (GEOS gives nothing), coincident points
    line = np.c_[np.arange(12.0), 2.0 * np.arange(12.0)]
    indptr, indices = _construct.delaunay_neighbours(line, _construct.delaunay_edges(line))
    for i in range(12):  # the path along the line
        assert set(indices[indptr[i] : indptr[i + 1]]) == {i - 1, i + 1} & set(range(12))
    rng = np.random.default_rng(3)
    for pts in (line, rng.random((50, 2)) * 1e-300, np.ones((20, 2)), duplicate_points(60, 4)):
        neigh = _construct.candidate_lists(pts, 8)
        assert np.all(neigh[:, 0] >= 0)
        assert np.all(neigh != np.arange(pts.shape[0])[:, None])


def test_candidate_graph_connects_clusters():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pts = clustered_points(500, 4)
    neigh = _construct.candidate_lists(pts, 8)
    r, c = np.nonzero(neigh >= 0)
    g = coo_matrix((np.ones(r.size), (r, neigh[r, c])), shape=(500, 500))
    assert connected_components(g, directed=False)[0] == 1


@pytest.mark.parametrize(
    "pts", [random_points(500, 1), clustered_points(400, 2), duplicate_points(300, 3)]
)
def test_greedy_is_a_permutation_and_beats_random(pts):
    neigh = _construct.candidate_lists(pts, 8)
    order = _construct.greedy_tour(pts, neigh)
    n = pts.shape[0]
    assert np.array_equal(np.sort(order), np.arange(n))
    rnd = np.random.default_rng(0).permutation(n)
    assert tour_length_float(pts[:, 0], pts[:, 1], order) < 0.5 * tour_length_float(
        pts[:, 0], pts[:, 1], rnd
    )


def test_local_search_gain_is_exact():
    # the reported gain equals the numpy length decrease, pos stays the inverse of tour
    pts = random_points(700, 6)
    x, y = pts[:, 0].copy(), pts[:, 1].copy()
    neigh = _construct.candidate_lists(pts, 8)
    tour = np.random.default_rng(1).permutation(700).astype(np.int64)
    pos = np.empty(700, np.int64)
    pos[tour] = np.arange(700)
    q, inq, journal, state = _state(700)
    for v in tour:
        ls._push(q, inq, state, v)
    before = tour_length_float(x, y, tour)
    gain = ls.local_search(x, y, neigh, 5, 700, tour, pos, q, inq, journal, state)
    after = tour_length_float(x, y, tour)
    assert gain == pytest.approx(before - after, rel=1e-9)
    assert np.array_equal(pos[tour], np.arange(700))
    assert np.array_equal(np.sort(tour), np.arange(700))
    # don't-look bits may stop a little early; repeated passes converge to a true local optimum
    for _ in range(20):
        for v in tour:
            ls._push(q, inq, state, v)
        if ls.local_search(x, y, neigh, 5, 700, tour, pos, q, inq, journal, state) == 0.0:
            break
    else:
        raise AssertionError("local search did not converge")
    # no improving 2-opt move with a positive first gain on a candidate edge is left (brute force)
    succ = tour[(pos + 1) % 700]
    for a in range(700):
        b = succ[a]
        for c in neigh[a][neigh[a] >= 0]:
            d = succ[c]
            if len({a, b, c, d}) < 4 or np.hypot(*(pts[a] - pts[b])) <= np.hypot(
                *(pts[a] - pts[c])
            ):
                continue
            old = np.hypot(*(pts[a] - pts[b])) + np.hypot(*(pts[c] - pts[d]))
            new = np.hypot(*(pts[a] - pts[c])) + np.hypot(*(pts[b] - pts[d]))
            assert new >= old - 1e-7


def _converge(x, y, neigh, maxrev, tour, pos, q, inq, journal, state):
    total = 0.0
    for _ in range(50):
        for v in tour:
            ls._push(q, inq, state, v)
        gain = ls.local_search(x, y, neigh, 5, maxrev, tour, pos, q, inq, journal, state)
        total += gain
        if gain == 0.0:
            return total
    raise AssertionError("local search did not converge")


@pytest.mark.parametrize("breadths", [(3, 2, 1), (5, 3, 2)])
@pytest.mark.parametrize("pts", [random_points(1500, 11), clustered_points(1200, 12)])
def test_deeper_sequential_moves_are_exact_and_improve_a_3opt_optimum(pts, breadths):
    # the moves of depth 4-6 are searched in a virtual tour (reflections of offsets), then applied
    # as 2-opt moves: a wrong virtual neighbour would break the gain bookkeeping or the permutation
    n = pts.shape[0]
    x, y, neigh, tour, pos = _greedy_start(pts)
    q, inq, _, state = _state(n)
    journal = np.empty((1 << 16, 2), np.int64)
    state[ls._DEPTH] = 3
    _converge(x, y, neigh, n, tour, pos, q, inq, journal, state)
    before = tour_length_float(x, y, tour)
    state[ls._DEPTH] = 6
    state[ls._K3], state[ls._K4], state[ls._K5] = breadths
    state[ls._J_ON] = 1  # record every reversal: none may be longer than maxrev
    maxrev = 200
    gain = _converge(x, y, neigh, maxrev, tour, pos, q, inq, journal, state)
    after = tour_length_float(x, y, tour)
    assert state[ls._J_OVERFLOW] == 0
    assert state[ls._J_COUNT] > 0
    assert np.all(journal[: state[ls._J_COUNT], 1] <= maxrev)
    assert gain > 1e-5 * before  # depth 6 finds what depth 3 could not
    assert gain == pytest.approx(before - after, rel=1e-9)
    assert np.array_equal(np.sort(tour), np.arange(n))
    assert np.array_equal(pos[tour], np.arange(n))


def test_kick_and_undo_restore_the_tour():
    pts = random_points(400, 8)
    x, y = pts[:, 0].copy(), pts[:, 1].copy()
    neigh = _construct.candidate_lists(pts, 8)
    tour = _construct.greedy_tour(pts, neigh).astype(np.int64)
    pos = np.empty(400, np.int64)
    pos[tour] = np.arange(400)
    q, inq, journal, state = _state(400)
    rng = np.array([99], np.uint64)
    for _ in range(50):
        ref = tour.copy()
        state[ls._J_ON] = 1
        state[ls._J_COUNT] = 0
        before = tour_length_float(x, y, tour)
        up, removed = ls.segment_kick(
            x, y, neigh, tour, pos, rng, 300, 0, 1, 60, 1, q, inq, journal, state
        )
        assert up == pytest.approx(tour_length_float(x, y, tour) - before, abs=1e-9)
        # ``removed``: the 4 edges of the old tour that the double bridge cut
        gone = _edges(ref) - _edges(tour)
        assert len(gone) == 4
        assert removed == pytest.approx(sum(np.hypot(*(pts[a] - pts[b])) for a, b in gone))
        assert np.array_equal(np.sort(tour), np.arange(400))
        down = ls.local_search(x, y, neigh, 5, 400, tour, pos, q, inq, journal, state)
        assert down == pytest.approx(before + up - tour_length_float(x, y, tour), abs=1e-9)
        ls.undo_journal(tour, pos, journal, state)
        assert np.array_equal(tour, ref)
        assert np.array_equal(pos[tour], np.arange(400))


def _edges(tour):
    return {frozenset((int(a), int(b))) for a, b in zip(tour, np.roll(tour, -1), strict=True)}


@pytest.mark.parametrize("depth, accept", [(3, 0.0), (6, 0.0), (3, 1e18)])
def test_ils_bookkeeping_at_depth_3_and_6(depth, accept):
    # kicks + repairs: the returned total equals the numpy length change; tour stays a permutation;
    # with no threshold the tour never gets longer; with an unbounded one (relative to the kick's
    # removed edges) every kick is kept
    pts = clustered_points(600, 9)
    x, y = pts[:, 0].copy(), pts[:, 1].copy()
    neigh = _construct.candidate_lists(pts, 8)
    tour = _construct.greedy_tour(pts, neigh).astype(np.int64)
    pos = np.empty(600, np.int64)
    pos[tour] = np.arange(600)
    q, inq, journal, state = _state(600)
    state[ls._DEPTH] = depth
    state[ls._K3], state[ls._K4], state[ls._K5] = 3, 2, 1
    for v in tour:
        ls._push(q, inq, state, v)
    ls.local_search(x, y, neigh, 5, 600, tour, pos, q, inq, journal, state)
    before = tour_length_float(x, y, tour)
    rng = np.array([7], np.uint64)
    counters = np.zeros(4, np.int64)
    total = ls.ils(
        x,
        y,
        neigh,
        5,
        600,
        tour,
        pos,
        rng,
        500,
        0,
        1,
        50,
        1,
        3000,
        accept,
        q,
        inq,
        journal,
        state,
        counters,
    )
    after = tour_length_float(x, y, tour)
    assert total == pytest.approx(before - after, rel=1e-9, abs=1e-9)
    if accept == 0.0:
        assert after <= before + 1e-9
        assert counters[3] > 0
    else:
        assert counters[3] == 0
    assert counters[0] == 3000
    assert counters[1] + counters[3] == 3000
    assert np.array_equal(np.sort(tour), np.arange(600))
    assert np.array_equal(
        pos[tour], np.arange(600)
    )


@pytest.mark.parametrize("bits", [1, 2, 3, 5])
def test_hilbert_order_visits_grid_cells_adjacently(bits):
    # on a full 2^b x 2^b grid the Hilbert order is a Hamiltonian path of unit steps
    from tspbot.tour._solver import hilbert_order

    side = 1 << bits
    g = np.array([[i, j] for i in range(side) for j in range(side)], float)
    rng = np.random.default_rng(bits)
    g = g[rng.permutation(g.shape[0])]
    o = hilbert_order(g * 3.5 + 7.0, bits=bits)
    assert np.array_equal(np.sort(o), np.arange(g.shape[0]))
    steps = np.abs(np.diff(g[o], axis=0)).sum(axis=1)
    assert np.all(steps == 1.0)


def test_hilbert_order_degenerate_inputs():
    from tspbot.tour._solver import hilbert_order

    assert hilbert_order(np.zeros((0, 2))).shape == (0,)
    # coincident points keep their input order (stable), collinear points are sorted along the line
    assert np.array_equal(hilbert_order(np.zeros((5, 2))), np.arange(5))
    line = np.c_[np.linspace(0, 1, 50), np.zeros(50)][::-1].copy()
    o = hilbert_order(line)
    assert np.all(np.diff(line[o, 0]) > 0) or np.all(np.diff(line[o, 0]) < 0)


def test_kick_windows_stay_inside_their_window_and_fill_it():
    # the double bridge's four cut edges lie within ``local`` positions of the tour (the kick
    # window, issue 27: wider on clustered and plateau sets), and wide windows are really used
    n, local = 2000, 600
    pts = random_points(n, 13)
    x, y, neigh, tour, pos = _greedy_start(pts)
    q, inq, journal, state = _state(n)
    rng = np.array([5], np.uint64)
    spans = []
    for _ in range(300):
        ref = tour.copy()
        ref_pos = pos.copy()
        state[ls._J_ON] = 1
        state[ls._J_COUNT] = 0
        ls.segment_kick(x, y, neigh, tour, pos, rng, n, 0, 1, local, 1, q, inq, journal, state)
        gone = _edges(ref) - _edges(tour)
        assert len(gone) == 4
        # the cut edges' first positions, read circularly from the first cut
        first = sorted(
            min(ref_pos[a], ref_pos[b]) if abs(ref_pos[a] - ref_pos[b]) == 1 else n - 1
            for a, b in (tuple(e) for e in gone)
        )
        span = min(
            (first[(i + 3) % 4] - first[i]) % n for i in range(4)
        )  # the shortest circular arc holding all four
        assert span <= local
        spans.append(span)
        ls.undo_journal(tour, pos, journal, state)
        assert np.array_equal(tour, ref)
        while state[ls._Q_COUNT] > 0:
            ls._pop(q, inq, state)
    spans = np.array(spans)
    assert (spans > local // 2).mean() > 0.3


def test_ils_bookkeeping_on_a_plateau_with_a_wide_window():
    # a grid (ties everywhere) kicked with a wide window, as plateau sets are: the kernels' gain
    # bookkeeping stays exact and pure descent never lengthens the tour
    pts = np.stack(np.meshgrid(np.arange(30.0), np.arange(20.0)), -1).reshape(-1, 2)
    n = pts.shape[0]
    x, y, neigh, tour, pos = _greedy_start(pts)
    q, inq, journal, state = _state(n)
    state[ls._DEPTH] = 5
    state[ls._K3], state[ls._K4], state[ls._K5] = 3, 2, 1
    for v in tour:
        ls._push(q, inq, state, v)
    ls.local_search(x, y, neigh, 5, n, tour, pos, q, inq, journal, state)
    before = tour_length_float(x, y, tour)
    counters = np.zeros(4, np.int64)
    rng = np.array([3], np.uint64)
    total = ls.ils(
        x, y, neigh, 5, n, tour, pos, rng, n, 0, 1, 400, 1, 2000, 0.0, q, inq, journal, state,
        counters,
    )  # fmt: skip
    after = tour_length_float(x, y, tour)
    assert total == pytest.approx(before - after, rel=1e-9, abs=1e-9)
    assert after <= before + 1e-9
    assert counters[0] == 2000
    assert np.array_equal(np.sort(tour), np.arange(n))
    assert np.array_equal(pos[tour], np.arange(n))
