"""Both arms drawing at once: the canvas split, the blocks the schedule may wait between, the plan."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from collision_fixtures import small_drawing

from tspbot import robot as robot_mod
from tspbot.cell import load_cell, place
from tspbot.cell.placement import _split_at_x
from tspbot.collision import check_plan
from tspbot.errors import ParameterError
from tspbot.motion import plan_motion
from tspbot.motion.coordinate import rest_blocks


def test_split_at_x_cuts_exactly_on_the_line():
    rng = np.random.default_rng(4)
    for _ in range(20):
        pts = np.cumsum(rng.normal(0, 5, (300, 2)), axis=0) + 50
        x = float(np.median(pts[:, 0]))
        runs = _split_at_x(pts, x, ["L", "R"])
        total = sum(np.hypot(*np.diff(r, axis=0).T).sum() for _, r in runs)
        assert total == pytest.approx(np.hypot(*np.diff(pts, axis=0).T).sum(), rel=1e-12)
        for (a, r), (b, r2) in itertools.pairwise(runs):
            assert a != b
            assert np.allclose(r[-1], r2[0])
            assert r[-1][0] == pytest.approx(x)
        for a, r in runs:
            assert (r[:, 0] <= x + 1e-9).all() if a == "L" else (r[:, 0] >= x - 1e-9).all()


@pytest.fixture(scope="module")
def concurrent_plan():
    cell = load_cell("dual-ur5e")
    d = small_drawing()
    pl = place(d, cell, canvas=(300.0, 250.0), mode="concurrent")
    return cell, pl, plan_motion(pl, cell)


def test_every_pen_is_drawn_by_both_arms_from_their_own_docks(concurrent_plan):
    _, pl, plan = concurrent_plan
    for aw in pl.arms:
        assert sorted(p.pen.name for p in aw.pens) == ["cyan", "magenta"]
        for pw in aw.pens:
            assert (
                pw.dock_pose is not None
            )  # no manual pen change: the arm has a dock for every pen
    assert set(plan.order) == {(a, p) for a in ("left", "right") for p in ("cyan", "magenta")}


def test_waits_only_at_pen_up_rest_points(concurrent_plan):
    _cell, _pl, plan = concurrent_plan
    for arm in plan.arms.values():
        kinds = [s.kind for s in arm.segments]
        for k, s in enumerate(arm.segments):
            if s.kind == "wait":
                assert kinds[k - 1] not in ("draw", "approach")
                assert kinds[k + 1] not in (
                    "draw",
                    "lift",
                )
                assert np.allclose(arm.q[s.i0], arm.q[s.i1])
        for a, b, i0, i1 in rest_blocks(arm):
            assert i1 > i0
            assert b > a
        idx = [p.index for p in arm.syncs]
        assert idx == list(range(1, len(idx) + 1))
        waits = [p.wait_for for p in arm.syncs]
        assert waits == sorted(waits)


def test_concurrent_plan_passes_the_gate(concurrent_plan):
    cell, pl, plan = concurrent_plan
    robots = {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in pl.arms}
    rep = check_plan(plan, cell, robots)
    assert rep.ok, rep.violations[:3]


def test_concurrent_plan_reports_both_arms(concurrent_plan):
    _cell, _pl, plan = concurrent_plan
    c = plan.stats["concurrent"]
    assert c["makespan_min"] == pytest.approx(plan.total_min, abs=1e-3)
    for a in ("left", "right"):
        assert c["busy_min"][a] > 0
        assert c["busy_min"][a] + c["waiting_min"][a] <= c["makespan_min"] + 1e-3
    assert (
        len({round(a.duration, 6) for a in plan.arms.values()}) == 1
    )  # one clock, ending together


def test_concurrent_needs_two_fixed_arms():
    with pytest.raises(ParameterError, match="two fixed arms"):
        place(small_drawing(300.0, 200.0), load_cell("mobile-iiwa"), mode="concurrent")
