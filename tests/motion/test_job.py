"""The drawing job: order, tool changes, the estimate, determinism, export tables, real cells."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from motion_fixtures import mobile_task, two_arm_tasks

from tspbot.errors import ParameterError
from tspbot.motion import assign_pens, plan_tasks, validate


@pytest.fixture(scope="module")
def dual():
    tasks = two_arm_tasks()
    return tasks, plan_tasks(tasks, canvas_size_mm=(200, 150))


@pytest.fixture(scope="module")
def mobile():
    task = mobile_task()
    return task, plan_tasks([task], canvas_size_mm=(600, 150), pause_s=20.0)


def test_estimate_equals_duration(dual):
    _, plan = dual
    for arm in plan.arms.values():
        assert arm.duration == pytest.approx(plan.duration, abs=1e-9)
    assert plan.total_min * 60 == pytest.approx(plan.duration, rel=1e-12)
    assert (sum(plan.drawing_min.values()) + plan.other_min) * 60 == pytest.approx(plan.duration, rel=1e-9)
    assert set(plan.drawing_min) == {"cyan", "magenta", "black"}


def test_segments_tile_the_trajectory(dual):
    _, plan = dual
    for arm in plan.arms.values():
        segs = arm.segments
        assert segs[0].t0 == 0.0
        assert segs[0].i0 == 0
        assert segs[-1].t1 == pytest.approx(arm.duration)
        assert segs[-1].i1 == len(arm.t) - 1
        for a, b in itertools.pairwise(segs):
            assert a.t1 == pytest.approx(b.t0)
            assert a.i1 == b.i0
            assert arm.t[a.i0] == pytest.approx(a.t0)
            assert arm.t[a.i1] == pytest.approx(a.t1)
        pen_down = np.zeros(len(arm.t), bool)
        for s in segs:
            if s.kind == "draw":
                assert s.pen == 1
                assert s.stroke >= 0
                pen_down[s.i0 : s.i1 + 1] = True
            else:
                assert s.pen == 0
        np.testing.assert_array_equal(arm.pen == 1, pen_down)


def test_arms_take_turns(dual):
    _, plan = dual
    busy = []
    for arm in plan.arms.values():
        moving = np.zeros(len(arm.t) - 1, bool)
        moving |= np.abs(np.diff(arm.q, axis=0)).max(axis=1) > 0
        for s in arm.segments:
            if s.kind not in ("park", "wait") or np.any(moving[s.i0 : s.i1]):
                busy.append((s.t0, s.t1, arm.arm))
    busy.sort()
    for (_a0, a1, x), (b0, _b1, y) in itertools.pairwise(busy):
        if x != y:
            assert b0 >= a1 - 1e-9, "two arms work on the shared canvas at the same time"
    # the hand-overs are interlocks: every wait ends at a sync point that waits for the other arm
    for arm in plan.arms.values():
        waits = [s for s in arm.segments if s.kind == "wait"]
        at = {round(p.t, 9): p for p in arm.syncs}
        for w in waits:
            p = at[round(w.t1, 9)]
            assert p.wait_for >= 1
            assert p.other != arm.arm
        assert [p.index for p in arm.syncs] == list(range(1, len(arm.syncs) + 1))


def test_tool_changes_and_gripper(dual):
    _, plan = dual
    assert plan.stats["tool_changes"] == 3
    assert sorted(p for _, p in plan.order) == ["black", "cyan", "magenta"]
    for arm in plan.arms.values():
        by_pen = {}
        for ev in arm.gripper:
            by_pen.setdefault(ev.pen, []).append(ev.command)
        for cmds in by_pen.values():
            assert cmds == ["open", "half", "closed", "half", "open"]
        ts = [e.t for e in arm.gripper]
        assert ts == sorted(ts)
        # the gripper closes before the pen touches the canvas and opens after its last stroke
        for pen in by_pen:
            closed = next(e.t for e in arm.gripper if e.pen == pen and e.command == "closed")
            draws = [s for s in arm.segments if s.kind == "draw" and s.layer == pen]
            assert draws
            assert closed < draws[0].t0
            last_open = [e.t for e in arm.gripper if e.pen == pen and e.command == "open"][-1]
            assert last_open > draws[-1].t1


def test_plan_validates(dual):
    tasks, plan = dual
    rep = validate(plan, {t.arm: t.robot for t in tasks})
    assert rep.ok
    for info in rep.arms.values():
        assert info["max_velocity_ratio"] <= 1.05
        assert info["max_accel_ratio"] <= 1.05
        assert info["max_deviation_mm"] <= 0.1


def test_deterministic(dual):
    _tasks, plan = dual
    again = plan_tasks(two_arm_tasks(), canvas_size_mm=(200, 150))
    for name in plan.arms:
        np.testing.assert_array_equal(plan.arms[name].t, again.arms[name].t)
        np.testing.assert_array_equal(plan.arms[name].q, again.arms[name].q)
    assert plan.order == again.order


def test_keep_layer_order():
    plan = plan_tasks(two_arm_tasks(), canvas_size_mm=(200, 150), keep_layer_order=True)
    assert [p for _, p in plan.order] == ["cyan", "magenta", "black"]
    assert plan.total_min * 60 == pytest.approx(plan.duration)


def test_mobile_pauses_and_base_moves(mobile):
    task, plan = mobile
    arm = plan.arms["arm"]
    assert plan.stats["pauses"] == 2
    assert plan.stats["tool_changes"] == 0
    assert [e.message for e in arm.events if e.kind == "pause"] == ["change pen to black", "change pen to red"]
    moves = [e for e in arm.events if e.kind == "base_move"]
    assert len(moves) == plan.stats["base_moves"] >= 1
    # strokes are grouped by region: each pen visits each of its regions once
    assert len(moves) <= 2 * 2 - 1
    for s in arm.segments:
        assert np.all(arm.base_pose_index[s.i0 + 1 : s.i1] == s.region)
        if s.kind == "draw":
            assert np.all(arm.base_pose_index[s.i0 : s.i1 + 1] == s.region)
    # the arm does not move while the base does
    for s in arm.segments:
        if s.kind in ("base_move", "pause"):
            assert np.ptp(arm.q[s.i0 : s.i1 + 1], axis=0).max() == 0.0
    assert plan.total_min * 60 == pytest.approx(plan.duration)
    validate(plan, task.robot)


def test_resample_and_table(dual):
    tasks, plan = dual
    arm = plan.arms["right"]
    r = arm.resample(0.02)
    assert r.duration == pytest.approx(arm.duration)
    assert np.allclose(np.diff(r.t), r.t[1] - r.t[0])
    cols, table = r.to_table()
    assert cols == ["t", *arm.joint_names, "pen"]
    assert table.shape == (len(r.t), arm.dof + 2)
    assert set(np.unique(table[:, -1])) <= {0.0, 1.0}
    # pen-down time is preserved to within one step, and the samples keep the limits
    def down(a):
        return sum(s.duration for s in a.segments if s.pen)

    assert down(r) == pytest.approx(down(arm), abs=0.1)
    q_true = np.interp(r.t, arm.t, arm.q[:, 0])
    assert np.abs(r.q[:, 0] - q_true).max() < 1e-3
    validate(plan.__class__(arms={"right": r}, order=plan.order, drawing_min=plan.drawing_min,
                            other_min=plan.other_min, total_min=plan.total_min, speed_scale=plan.speed_scale),
             tasks[1].robot, tolerance_mm=0.2)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(1, 100), st.sampled_from(["a", "b", "ab"])), min_size=1, max_size=7))
def test_assign_pens_properties(spec):
    pens = [f"p{i}" for i in range(len(spec))]
    costs = {p: {arm: c for arm in who} for p, (c, who) in zip(pens, spec, strict=True)}
    order = assign_pens(costs, pens, ["a", "b"])
    assert sorted(p for _, p in order) == sorted(pens)
    for arm, p in order:
        assert arm in costs[p]
    arms_seq = [a for a, _ in order]
    assert sum(x != y for x, y in itertools.pairwise(arms_seq)) <= 1  # one block per arm
    if all(len(w) == 2 for _, w in spec):
        load = {"a": 0.0, "b": 0.0}
        for a, p in order:
            load[a] += costs[p][a]
        best = min(max(sum(c for c, _ in spec[:k]), sum(c for c, _ in spec[k:])) for k in range(len(spec) + 1))
        assert max(load.values()) == pytest.approx(best)


def test_bad_options():
    with pytest.raises(ParameterError):
        plan_tasks(two_arm_tasks(), lift_mm=50, travel_mm=10)
    with pytest.raises(ParameterError):
        plan_tasks(two_arm_tasks(), speed_scale=0)
    with pytest.raises(ParameterError):
        assign_pens({"x": {}}, ["x"], ["a"])


def test_real_dual_ur5e_cell():
    import tspbot.cell as cell_mod
    import tspbot.robot as robot_mod
    from tspbot.drawing import Drawing, Layer, Pen, Stroke
    from tspbot.motion import plan_motion

    a = np.linspace(0, 4 * np.pi, 150)
    def spiral(cx, cy, r):
        return np.column_stack([cx + r * a / a[-1] * np.cos(a), cy + r * a / a[-1] * np.sin(a)])

    d = Drawing(200, 150, [Layer(Pen("cyan", "#00ffff"), [Stroke(spiral(50, 50, 25))]),
                           Layer(Pen("magenta", "#ff00ff"), [Stroke(spiral(140, 90, 30))])])
    cell = cell_mod.load_cell("dual-ur5e")
    placement = cell_mod.place(d, cell)
    plan = plan_motion(placement, cell)
    robots = {aw.name: robot_mod.load(aw.model, tcp=aw.tcp_m) for aw in placement.arms}
    rep = validate(plan, robots)
    assert rep.ok
    assert plan.total_min * 60 == pytest.approx(plan.duration)
    assert plan.stats["tool_changes"] == sum(1 for aw in placement.arms for pw in aw.pens if pw.dock_pose is not None)


def test_stroke_at_the_edge_of_the_reach_is_approached_on_a_branch_that_reaches_up():
    """Near the edge of an arm's reach a pen-down pose has IK branches that the same pose at the
    approach height has not: the planner must come down on a branch that reaches both (here the left
    UR5e's first stroke starts 0.7 m from its base, where contact has 8 branches and 15 mm up only 4)."""
    import tspbot.cell as cell_mod
    import tspbot.robot as robot_mod
    from tspbot.cell.reach import get_robot
    from tspbot.drawing import Drawing, Layer, Pen, Stroke
    from tspbot.motion import plan_motion

    # the stroke starts near the canvas corner at the smallest world x and largest y (the drawing is
    # mirrored in y onto the table's canvas: drawing (110, 70) lies there)
    d = Drawing(120, 80, [Layer(Pen("cyan", "#00ffff", 0.8), [Stroke([[110.0, 70.0], [80.0, 60.0]])])])
    cell = cell_mod.load_cell("dual-ur5e")
    placement = cell_mod.place(d, cell)
    (s,) = placement.arm("left").pens[0].strokes
    rob = get_robot("ur5e", cell.robot("left").tcp_m)
    T = s.poses[0]
    up = T.copy()
    up[:3, 3] -= 0.015 * T[:3, 2]
    assert len(rob.ik(T, free_yaw=True)) > len(rob.ik(up, free_yaw=True)) > 0  # the case under test
    plan = plan_motion(placement, cell)
    robots = {aw.name: robot_mod.load(aw.model, tcp=aw.tcp_m) for aw in placement.arms}
    assert validate(plan, robots).ok
    assert [g.kind for g in plan.arms["left"].segments].count("draw") >= 1


def test_unwrap_and_wrap_centre_keep_poses_and_limits():
    from tspbot.motion._arm_planner import unwrap_to, wrap_centre

    lo, hi = np.full(2, -2 * np.pi), np.full(2, 2 * np.pi)
    q = np.array([[4.9, 0.1], [5.0, 0.2]])
    u = unwrap_to(q, np.array([-1.3, 0.0]), lo, hi)
    np.testing.assert_allclose(u[:, 0], q[:, 0] - 2 * np.pi)  # the shoulder no longer turns a full circle
    np.testing.assert_allclose(u[:, 1], q[:, 1])
    np.testing.assert_allclose(np.cos(u), np.cos(q))
    np.testing.assert_allclose(np.sin(u), np.sin(q))
    w = wrap_centre(np.array([4.9, -6.0]), lo, hi)
    assert np.all(np.abs(w) <= np.pi)
    # a joint that cannot move by a full turn within its limits is left alone
    tight = unwrap_to(q, np.array([-1.3, 0.0]), np.array([0.0, -1.0]), np.array([6.0, 1.0]))
    np.testing.assert_array_equal(tight, q)
