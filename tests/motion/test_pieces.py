"""A stroke's timed pieces: cut before timing, the same pieces as timing every candidate, any threads."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import tspbot.robot as robot_mod
from tspbot import _threads
from tspbot.geometry import ordered_distance
from tspbot.motion._arm_planner import ArmPlanner, follow, split_at_corners
from tspbot.motion._timeline import Options, Timeline
from tspbot.motion.timing import path_samples, time_path

OPTS = Options(speed_scale=0.2, accel_scale=1.0, grid_factor=4, lift_m=0.01, travel_m=0.03, hop_m=0.05,
               step_m=0.001, gripper_s=1.0, pause_s=30.0, base_speed_m_s=0.3, base_settle_s=2.0, dt=0.01,
               heights={"ready": 0.12, "approach": 0.03, "half_grasp": 0.0, "vertical_lift": 0.02,
                        "full_grasp": 0.02})
Q0 = np.array([0.3, -1.7, 1.9, -1.77, -1.57, 0.0])


@pytest.fixture(scope="module")
def ur5e():
    return robot_mod.load("ur5e", tcp=0.15)


@pytest.fixture(scope="module")
def stroke(ur5e):
    """Joint path and pen-tip poses of a 0.3 m zigzag whose gentle corners the corner split keeps (the
    tolerance cuts them), between two straight lines at sharp turns (where the stroke is cut first)."""
    start = ur5e.fk(Q0)
    corners = np.array([[0.0, -0.03], [0.0, 0.0], [0.06, 0.012], [0.12, 0.0], [0.18, 0.012], [0.24, 0.0],
                        [0.3, 0.012], [0.3, 0.042]])
    pts = []
    for a, b in itertools.pairwise(corners):
        n = int(np.ceil(np.linalg.norm(b - a) / 0.001))
        pts.append(a + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (b - a))
    pts = np.vstack([*pts, corners[-1:]])
    poses = np.repeat(start[None], len(pts), axis=0)
    poses[:, :3, 3] += pts[:, 0, None] * start[:3, 0] + pts[:, 1, None] * start[:3, 1]
    q = follow(ur5e, poses, Q0, free_yaw=False, what="test stroke")
    return q, poses


def _planner(robot, tol_m: float) -> ArmPlanner:
    opts = dataclasses.replace(OPTS, path_tol_m=tol_m)
    return ArmPlanner(robot, "arm", Timeline(Q0.copy()), opts, np.eye(4)[None], canvas_size_mm=None)


def _pieces_timing_each(pl: ArmPlanner, q: np.ndarray, poses: np.ndarray) -> list:
    """The rule as it was first written: time each candidate piece, check its samples, cut, repeat."""
    p = poses[:, :3, 3]
    todo, start = [], 0
    for piece in split_at_corners(q, poses):
        todo.append((start, start + len(piece) - 1))
        start += len(piece) - 1
    todo.reverse()
    out = []
    while todo:
        a, b = todo.pop()
        tp = pl.time(q[a : b + 1])
        if b - a >= 2 and len(tp.t) > 2:
            tip = pl.fk(tp.q)[:, :3, 3]
            seg = np.ascontiguousarray(p[a : b + 1])
            d = ordered_distance(np.ascontiguousarray(tip), seg, 4)
            bad = np.flatnonzero(d > pl.o.path_tol_m)
            if len(bad):
                cuts = set()
                for run in np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1):
                    k = int(run[np.argmax(d[run])])
                    c = a + int(np.argmin(np.linalg.norm(seg - tip[k], axis=1)))
                    cuts.add(min(max(c, a + 1), b - 1))
                bounds = [a, *sorted(cuts), b]
                todo.extend((lo, hi) for lo, hi in reversed(list(itertools.pairwise(bounds))) if hi > lo)
                continue
        out.append(tp)
    return out


def test_path_samples_are_the_timed_samples(ur5e):
    rng = np.random.default_rng(3)
    q = Q0 + np.cumsum(rng.normal(0.0, 0.004, (400, 6)), axis=0)
    q[50] = q[49]  # a repeated waypoint is merged by both
    for gf in (1, 4):
        assert np.array_equal(path_samples(q, grid_factor=gf), time_path(ur5e, q, grid_factor=gf).q)
    one = np.repeat(q[:1], 3, axis=0)
    assert np.array_equal(path_samples(one), time_path(ur5e, one).q)


@pytest.mark.parametrize("tol_mm", [0.002, 0.0005])
def test_pieces_cut_before_timing_match_timing_every_candidate(ur5e, stroke, tol_mm, monkeypatch):
    q, poses = stroke
    ref = _pieces_timing_each(_planner(ur5e, tol_mm * 1e-3), q, poses)
    assert len(ref) > 3  # the tolerance does cut this stroke
    for threads in ("1", "3"):
        monkeypatch.setenv("TSPBOT_THREADS", threads)
        got = _planner(ur5e, tol_mm * 1e-3).verified_pieces(q, poses)
        assert len(got) == len(ref)
        for g, r in zip(got, ref, strict=True):
            assert np.array_equal(g.t, r.t)
            assert np.array_equal(g.q, r.q)
            assert np.array_equal(g.qd, r.qd)
    # the pieces chain end to end over the whole stroke, and every sample keeps the tolerance
    pl = _planner(ur5e, tol_mm * 1e-3)
    np.testing.assert_array_equal(got[0].q[0], q[0])
    np.testing.assert_array_equal(got[-1].q[-1], q[-1])
    for a, b in itertools.pairwise(got):
        np.testing.assert_array_equal(a.q[-1], b.q[0])
    tip = np.vstack([pl.fk(g.q)[:, :3, 3] for g in got])
    d = ordered_distance(np.ascontiguousarray(tip), np.ascontiguousarray(poses[:, :3, 3]), 4)
    assert d.max() <= tol_mm * 1e-3


def test_map_threads_keeps_order_and_raises(monkeypatch):
    monkeypatch.setenv("TSPBOT_THREADS", "4")
    assert _threads.map_threads(lambda x: x * x, range(50)) == [x * x for x in range(50)]
    # a call from inside a worker runs in line instead of waiting on the pool it is part of
    nested = _threads.map_threads(lambda x: sum(_threads.map_threads(lambda y: y + x, range(10))), range(8))
    assert nested == [sum(y + x for y in range(10)) for x in range(8)]

    def boom(x):
        if x == 7:
            raise ValueError("seven")
        return x

    with pytest.raises(ValueError, match="seven"):
        _threads.map_threads(boom, range(20))
    monkeypatch.setenv("TSPBOT_THREADS", "1")
    assert _threads.thread_count() == 1
    monkeypatch.setenv("TSPBOT_THREADS", "zero")
    assert 1 <= _threads.thread_count() <= 4


@pytest.mark.parametrize("n", [0, 1, 16_383, 16_384, 50_001, 200_000])
def test_row_blocks_cover_every_row_once(n, monkeypatch):
    monkeypatch.setenv("TSPBOT_THREADS", "3")
    hits = np.zeros(n, np.int64)
    blocks = []

    def mark(lo, hi):
        blocks.append((lo, hi))
        hits[lo:hi] += 1

    _threads.for_row_blocks(mark, n, min_rows=16_384)
    assert (hits == 1).all()
    assert len(blocks) == max(1, min(3, n // 16_384))
    assert all(hi - lo >= min(n, 16_384) for lo, hi in blocks)


def test_fk_and_ik_in_row_blocks_equal_one_block(ur5e, monkeypatch):
    rng = np.random.default_rng(5)
    q = Q0 + rng.uniform(-0.3, 0.3, (40_000, 6))
    monkeypatch.setenv("TSPBOT_THREADS", "1")
    T1 = ur5e.fk(q)
    monkeypatch.setenv("TSPBOT_THREADS", "3")
    T3 = ur5e.fk(q)
    assert np.array_equal(T1, T3)
    # the path IK over the poses (computed in blocks) reproduces them
    poses = ur5e.fk(Q0 + np.linspace(0.0, 0.2, 40_000)[:, None] * np.array([1.0, 0.3, -0.2, 0.1, 0.2, 0.5]))
    qf = follow(ur5e, poses, Q0, free_yaw=False, what="test")
    np.testing.assert_allclose(ur5e.fk(qf)[:, :3, 3], poses[:, :3, 3], atol=1e-9)
