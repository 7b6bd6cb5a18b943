"""solve_tour: permutations, crossing-free on hard point sets, determinism, open paths, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from tour_fixtures import POINT_SETS, clustered_points, grid_points, random_points

from tspbot.errors import ParameterError
from tspbot.tour import count_crossings, solve_tour
from tspbot.tour._solver import path_length

_TINY = 4.84036688e-82


def _is_perm(order: np.ndarray, n: int) -> bool:
    return (
        order.dtype == np.int64
        and order.shape == (n,)
        and np.array_equal(np.sort(order), np.arange(n))
    )


@settings(max_examples=40, deadline=None)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(0, 60), st.just(2)),
        elements=st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False),
    ),
    st.booleans(),
)
# found by CI: a crossing 1e-82 across, whose 2-opt gain is below float resolution
@example(
    np.array(
        [[-1, 512], [_TINY, 3], [256, _TINY]]
        + [[_TINY, _TINY]] * 14
        + [[1.71915054e-91, _TINY], [2, _TINY], [_TINY, -0.5], [1, _TINY]]
        + [[_TINY, _TINY]] * 15
        + [[0, 0]]
        + [[_TINY, _TINY]] * 7,
        float,
    ),
    False,
)
def test_order_is_a_permutation(points, closed):
    res = solve_tour(points, max_kicks=50, seed=1, closed=closed)
    n = points.shape[0]
    assert _is_perm(res.order, n)
    assert res.crossings == 0
    assert res.length == pytest.approx(path_length(points, res.order, closed), rel=1e-12, abs=1e-9)
    assert count_crossings(points, res.order, closed=closed) == 0


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_tiny_instances(n):
    pts = random_points(n, 5)
    for closed in (True, False):
        res = solve_tour(pts, time_limit=0.1, closed=closed)
        assert _is_perm(res.order, n)
        assert res.crossings == 0
        assert res.length == pytest.approx(path_length(pts, res.order, closed))


def test_small_instances_are_optimal():
    # up to 8 points the engine enumerates; compare with a square's perimeter
    sq = np.array([[0, 0], [2, 2], [2, 0], [0, 2], [1, 0], [2, 1], [1, 2], [0, 1]], float)
    res = solve_tour(sq, max_kicks=0)
    assert res.length == pytest.approx(8.0)


@pytest.mark.parametrize("kind", sorted(POINT_SETS))
def test_crossing_free(kind):
    pts = POINT_SETS[kind]()
    res = solve_tour(pts, max_kicks=3000, seed=2)
    assert _is_perm(res.order, pts.shape[0])
    assert res.crossings == 0
    assert count_crossings(pts, res.order) == 0
    # the search never ends above its own first local optimum
    assert res.length <= res.stats["local_search_length"] + 1e-9


def test_grid_reaches_optimum():
    # an even 10 x 10 unit grid has an optimal tour of length 100 (boustrophedon)
    pts = grid_points(10, 10)
    res = solve_tour(pts, max_kicks=20000, seed=0)
    assert res.length == pytest.approx(100.0, abs=1e-9)


def test_quality_on_random_points():
    # random uniform points: kicks must improve on the first local optimum
    pts = random_points(1500, 7)
    res = solve_tour(pts, max_kicks=20000, seed=0)
    assert res.length < res.stats["local_search_length"] * 0.99
    assert res.stats["greedy_length"] > res.stats["local_search_length"]


def test_threshold_accepting_keeps_the_shortest_tour(monkeypatch):
    # an absurd threshold that never falls: kicks keep lengthening the tour, so the solver must put
    # back the shortest tour it saw, which is never longer than the first local optimum
    from tspbot.tour import _solver

    monkeypatch.setattr(_solver, "_ACCEPT", 50.0)
    monkeypatch.setattr(_solver, "_ACCEPT_END", 1e9)
    # the shortest tour is caught at batch boundaries: with a window of 300 the last of the five
    # batches happens to end shortest on this instance and nothing needs restoring, so it is pinned
    monkeypatch.setattr(_solver, "_LOCAL", dict.fromkeys(_solver._LOCAL, 100))
    pts = random_points(400, 6)
    res = solve_tour(pts, max_kicks=10000, seed=3)
    assert res.stats["accept_max"] > 0.0
    assert res.stats["kicks_restored"]
    assert _is_perm(res.order, 400)
    assert res.crossings == 0
    assert res.length <= res.stats["local_search_length"] + 1e-9
    assert res.length == pytest.approx(path_length(pts, res.order, True))


def test_tie_share_tells_grids_from_stipples():
    from tspbot.tour import _construct

    grid = np.stack(np.meshgrid(np.arange(40.0), np.arange(25.0)), -1).reshape(-1, 2)
    for pts, lo, hi in ((grid, 0.99, 1.0), (random_points(1000, 4), 0.0, 0.01)):
        neigh = _construct.candidate_lists(pts, 8)
        share = _construct.tie_share(pts[:, 0].copy(), pts[:, 1].copy(), neigh)
        assert lo <= share <= hi
    none = np.full((3, 8), -1, np.int32)
    assert _construct.tie_share(np.zeros(3), np.zeros(3), none) == 0.0


def test_threshold_top_follows_the_instance():
    # grid-like sets (tied nearest distances) get the plateau threshold, others the default;
    # the threshold starts at the schedule's floor and reaches its top with enough kicks per point
    from tspbot.tour import _solver

    grid = np.stack(np.meshgrid(np.arange(40.0), np.arange(25.0)), -1).reshape(-1, 2)
    g = solve_tour(grid, max_kicks=20 * grid.shape[0], seed=0)
    r = solve_tour(random_points(1000, 4), max_kicks=20000, seed=0)
    assert g.stats["accept_schedule"] == "plateau"
    assert r.stats["accept_schedule"] == "small"
    assert g.stats["accept_top"] == _solver._SCHEDULES["plateau"][1]
    assert r.stats["accept_top"] == _solver._SCHEDULES["small"][1]
    assert 0.0 < r.stats["accept_max"] <= r.stats["accept_top"]
    assert g.crossings == 0
    assert _is_perm(g.order, grid.shape[0])
    short = solve_tour(random_points(1000, 4), max_kicks=2000, seed=0)  # 2 kicks per point
    assert short.stats["accept_max"] == _solver._SCHEDULES["small"][0] > 0.0


def test_threshold_accepting_helps_with_many_kicks(monkeypatch):
    # at 40 kicks per point the default schedule must end shorter than pure descent (measured at
    # 10 s: ml1k +0.00 % against +0.32 %, ml10k +0.25 % against +0.43 %); summed over three seeds
    from tspbot.tour import _solver

    pts = random_points(500, 21)
    plain, thresh = [], []
    for seed in range(3):
        thresh.append(solve_tour(pts, max_kicks=20000, seed=seed).length)
        with monkeypatch.context() as m:
            m.setattr(_solver, "_ACCEPT", 0.0)
            plain.append(solve_tour(pts, max_kicks=20000, seed=seed).length)
    assert sum(thresh) < sum(plain)


def test_same_seed_same_tour():
    pts = random_points(800, 11)
    a = solve_tour(pts, max_kicks=4000, seed=42)
    b = solve_tour(pts, max_kicks=4000, seed=42)
    c = solve_tour(pts, max_kicks=4000, seed=43)
    assert np.array_equal(a.order, b.order)
    assert a.length == b.length
    assert not np.array_equal(a.order, c.order)
    g = solve_tour(pts, max_kicks=4000, seed=np.random.default_rng(5))
    h = solve_tour(pts, max_kicks=4000, seed=np.random.default_rng(5))
    assert np.array_equal(g.order, h.order)


def test_open_path_not_longer_than_cut_tour():
    for seed, pts in enumerate([random_points(700, 3), POINT_SETS["clustered"]()]):
        closed = solve_tour(pts, max_kicks=2000, seed=seed)
        path = solve_tour(pts, max_kicks=2000, seed=seed, closed=False)
        assert _is_perm(path.order, pts.shape[0])
        assert not path.closed
        assert path.crossings == 0
        edges = np.hypot(*(pts[closed.order] - pts[np.roll(closed.order, -1)]).T)
        assert path.length <= closed.length - edges.max() + 1e-9
        assert path.length == pytest.approx(path_length(pts, path.order, False))
        assert count_crossings(pts, path.order, closed=False) == 0


def test_time_limit_is_kept():
    pts = random_points(3000, 9)
    res = solve_tour(pts, time_limit=0.5)
    assert _is_perm(res.order, 3000)
    assert res.stats["kicks"] > 0
    assert res.seconds < 5.0  # generous: the budget is 0.5 s, the point is that it stops


def test_progress_callback():
    seen = []
    solve_tour(random_points(300, 1), max_kicks=5000, progress=seen.append)
    assert seen
    assert {"kicks", "length", "elapsed_s"} <= set(seen[-1])
    assert seen[-1]["kicks"] == 5000


@pytest.mark.parametrize(
    "kwargs",
    [
        {"time_limit": -1.0},
        {"time_limit": float("nan")},
        {"max_kicks": -3},
        {"backend": "concorde"},
        {"candidates": 2},
        {"seed": "x"},
    ],
)
def test_bad_parameters(kwargs):
    with pytest.raises(ParameterError):
        solve_tour(random_points(10), **kwargs)


@pytest.mark.parametrize("bad", [np.zeros((5, 3)), np.array([[0.0, np.nan]] * 4), "abc"])
def test_bad_points(bad):
    with pytest.raises(ParameterError):
        solve_tour(bad)


def test_elkai_backend_when_installed():
    pytest.importorskip("elkai")
    pts = random_points(200, 4)
    res = solve_tour(pts, backend="elkai")
    assert _is_perm(res.order, 200)
    assert res.crossings == 0


def test_elkai_backend_missing_is_a_clear_error():
    try:
        import elkai  # noqa: F401
    except ImportError:
        with pytest.raises(ParameterError, match="elkai"):
            solve_tour(random_points(20), backend="elkai")
    else:
        pytest.skip("elkai is installed")


def test_parallel_ranges_are_deterministic(monkeypatch):
    # from _PARALLEL_MIN points, kicks run on two disjoint tour ranges in parallel threads; the
    # result must still depend only on the seed and the number of kicks
    from tspbot.tour import _solver

    monkeypatch.setattr(_solver, "_PARALLEL_MIN", 0)
    pts = random_points(3000, 12)
    a = solve_tour(pts, max_kicks=6000, seed=8)
    b = solve_tour(pts, max_kicks=6000, seed=8)
    assert a.stats["parallel_ranges"] == 2
    assert a.stats["kicks"] == 6000
    assert np.array_equal(a.order, b.order)
    assert _is_perm(a.order, 3000)
    assert a.crossings == 0
    assert a.length < a.stats["local_search_length"]
    assert a.length == pytest.approx(path_length(pts, a.order, True))


def test_kick_window_follows_the_instance(monkeypatch):
    # the kick window comes from the instance's schedule (issue 27: wider on small, clustered and
    # grid-like sets); on a grid with parallel ranges the same seed still gives the same tour, and
    # the kick phase never hands back a tour longer than its first local optimum
    from tspbot.tour import _solver

    monkeypatch.setattr(_solver, "_PARALLEL_MIN", 0)
    grid = np.stack(np.meshgrid(np.arange(60.0), np.arange(50.0)), -1).reshape(-1, 2)
    a = solve_tour(grid, max_kicks=6000, seed=4)
    b = solve_tour(grid, max_kicks=6000, seed=4)
    assert a.stats["accept_schedule"] == "plateau"
    assert a.stats["kick_window"] == _solver._LOCAL["plateau"]
    assert a.stats["parallel_ranges"] == 2
    assert np.array_equal(a.order, b.order)
    assert _is_perm(a.order, grid.shape[0])
    assert a.crossings == 0
    assert a.length <= a.stats["local_search_length"] + 1e-9
    r = solve_tour(random_points(1000, 4), max_kicks=2000, seed=0)
    assert r.stats["kick_window"] == _solver._LOCAL["small"]
    # a small clustered set keeps the small schedule but gets the clustered window
    blobs = solve_tour(clustered_points(1000, 5), max_kicks=2000, seed=0)
    assert blobs.stats["accept_schedule"] == "small"
    assert blobs.stats["long_edge_share"] >= _solver._CLUSTERED_SCHEDULE
    assert blobs.stats["kick_window"] == _solver._LOCAL["clustered"]
    with monkeypatch.context() as m:
        m.setattr(_solver, "_LOCAL", dict.fromkeys(_solver._LOCAL, 40))
        c = solve_tour(grid, max_kicks=6000, seed=4)
    assert c.stats["kick_window"] == 40
    assert not np.array_equal(a.order, c.order)
