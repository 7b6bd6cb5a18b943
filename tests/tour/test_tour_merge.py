"""Partition crossover (tour merging, issue 27): the child is one tour, never longer than its base,
takes the better of two parents part by part, and merged kick runs reproduce at a fixed effort."""

from __future__ import annotations

import numpy as np
import pytest
from tour_fixtures import clustered_points, grid_points, random_points

from tspbot.tour import _merge, _solver, count_crossings, solve_tour
from tspbot.tour._solver import path_length


def _xy(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])


def _two_tours(pts: np.ndarray, kicks: int = 600) -> tuple[np.ndarray, np.ndarray]:
    a = solve_tour(pts, time_limit=None, max_kicks=kicks, seed=1).order
    b = solve_tour(pts, time_limit=None, max_kicks=kicks, seed=2).order
    return a, b


@pytest.mark.parametrize(
    "pts",
    [random_points(800, 5), clustered_points(800, 6), grid_points(28, 28)],
    ids=["random", "clustered", "grid"],
)
def test_child_is_a_tour_never_longer_than_its_base(pts):
    x, y = _xy(pts)
    a, b = _two_tours(pts)
    la, lb = path_length(pts, a, True), path_length(pts, b, True)
    for base, other, lbase in ((a, b, la), (b, a, lb)):
        child, gain, parts = _merge.partition_crossover(x, y, base, other)
        assert np.array_equal(np.sort(child), np.arange(pts.shape[0]))
        lc = path_length(pts, child, True)
        assert gain >= 0.0
        assert parts >= 0
        assert lc == pytest.approx(lbase - gain, rel=1e-9, abs=1e-6)
        assert lc <= lbase + 1e-6
        # every edge of the child is an edge of one parent
        edges = {frozenset(e) for t in (a, b) for e in zip(t.tolist(), np.roll(t, -1).tolist(), strict=True)}
        assert all(frozenset(e) in edges for e in zip(child.tolist(), np.roll(child, -1).tolist(), strict=True))


def test_child_takes_the_better_part_of_each_parent():
    # a ring of 40 points with two dents: each parent takes one dent the long way (a detour),
    # so the child, shorter than both, must take each parent's good part
    t = np.linspace(0.0, 2.0 * np.pi, 40, endpoint=False)
    pts = np.c_[100.0 * np.cos(t), 100.0 * np.sin(t)]
    x, y = _xy(pts)
    ring = np.arange(40)

    def detour(order, i):
        # visit i+1 before i: a 2-opt-worse local swap of two consecutive points
        o = order.copy()
        o[i], o[i + 1] = o[i + 1], o[i]
        return o

    a = detour(ring, 5)
    b = detour(ring, 25)
    child, gain, parts = _merge.partition_crossover(x, y, a, b)
    lr = path_length(pts, ring, True)
    assert path_length(pts, child, True) == pytest.approx(lr)
    assert parts == 1
    assert gain > 0.0
    assert path_length(pts, child, True) < min(path_length(pts, a, True), path_length(pts, b, True))


def test_identical_and_tiny_tours():
    pts = random_points(50, 1)
    x, y = _xy(pts)
    a = solve_tour(pts, time_limit=None, max_kicks=50, seed=0).order
    child, gain, parts = _merge.partition_crossover(x, y, a, a[::-1].copy())
    assert np.array_equal(child, a)
    assert gain == 0.0
    assert parts == 0
    small = np.arange(3)
    child, gain, parts = _merge.partition_crossover(x[:3], y[:3], small, small)
    assert np.array_equal(child, small)
    assert gain == 0.0


def test_merged_runs_reproduce_and_stay_crossing_free(monkeypatch):
    # merging from 5,000 points by default; lowered so the test stays small
    monkeypatch.setattr(_solver, "_MERGE_MIN", 500)
    monkeypatch.setattr(_solver, "_MERGE_RUNS", {"small": 2, "large": 2, "plateau": 2})
    pts = clustered_points(1500, 8)
    r1 = solve_tour(pts, time_limit=None, max_kicks=4001, seed=5)
    r2 = solve_tour(pts, time_limit=None, max_kicks=4001, seed=5)
    assert r1.stats["merge_runs"] == 2
    assert r1.stats["kicks"] == 4001
    assert np.array_equal(r1.order, r2.order)
    assert count_crossings(pts, r1.order) == 0
    # never longer than the better of the two runs (the merge, then only improving moves)
    assert r1.stats["ils_length"] <= min(r1.stats["merge_run_lengths"]) + 1e-6
    timed = solve_tour(pts, time_limit=1.5, seed=5)
    assert timed.stats["merge_runs"] == 2
    assert timed.seconds < 1.5 + 0.5


def test_mismatched_inputs_are_refused():
    from tspbot.errors import ParameterError

    pts = random_points(10, 2)
    x, y = _xy(pts)
    with pytest.raises(ParameterError, match="shape"):
        _merge.partition_crossover(x, y, np.arange(10), np.arange(9))
    with pytest.raises(ParameterError, match="shape"):
        _merge.partition_crossover(x[:5], y, np.arange(10), np.arange(10))


def test_runs_are_merged_on_sets_given_alpha_lists_when_asked(monkeypatch):
    big = _solver._MERGE_ALPHA_MIN
    # off by default: one run everywhere
    assert _solver._merge_runs("clustered", big, "alpha") == 1
    assert _solver._merge_runs("large", big, "delaunay") == 1
    monkeypatch.setattr(_solver, "_MERGE_RUNS_ALPHA", 2)
    assert _solver._merge_runs("large", big, "alpha") == 2
    assert _solver._merge_runs("clustered", big, "alpha") == 2
    assert _solver._merge_runs("large", big, "delaunay") == _solver._MERGE_RUNS["large"] == 1
    assert _solver._merge_runs("small", big - 1, "alpha") == 1
    # end to end on a small tightly clustered set, the size thresholds lowered
    monkeypatch.setattr(_solver, "_MERGE_MIN", 500)
    monkeypatch.setattr(_solver, "_MERGE_ALPHA_MIN", 500)
    rng = np.random.default_rng(4)
    centres = rng.random((12, 2)) * 1e5
    pts = centres[rng.integers(0, 12, 1500)] + rng.normal(scale=300.0, size=(1500, 2))
    res = solve_tour(pts, time_limit=None, max_kicks=3000, seed=7)
    assert res.stats["candidate_kind"] == "alpha"
    assert res.stats["merge_runs"] == 2
    assert res.length <= min(res.stats["merge_run_lengths"]) + 1e-6
    assert count_crossings(pts, res.order) == 0
    uni = solve_tour(random_points(1500, 2), time_limit=None, max_kicks=300, seed=7)
    assert "merge_runs" not in uni.stats
