"""Robots and pens that run dry: a fresh pen of the same colour after ``max_length_m`` of line."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

from tspbot import robot as robot_mod
from tspbot.cell import load_cell
from tspbot.errors import ParameterError
from tspbot.motion.penwear import fresh_pen_starts, pen_lives
from tspbot.pipeline import plan_drawing

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "collision"))
from collision_fixtures import small_drawing

CELLS = Path(__file__).resolve().parents[2] / "src" / "tspbot" / "data" / "cells"


def _greedy_runs(lengths, max_m):
    """Runs as pen_runs makes them on whole strokes: each as long as fits, in order."""
    runs, r, used = [], 0, 0.0
    for x in lengths:
        if used > 0 and used + x > max_m:
            r, used = r + 1, 0.0
        runs.append(r)
        used += x
    return runs


@pytest.mark.parametrize("seed", range(20))
def test_one_pen_never_draws_more_than_it_holds(seed):
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.001, 0.03, 200)
    max_m = float(rng.uniform(0.05, 0.6))
    runs = _greedy_runs(lengths, max_m)
    starts = fresh_pen_starts(lengths, runs, max_m)
    # an arm drawing the whole layer in order changes pen exactly where the runs were cut
    assert starts == [k for k in range(1, len(runs)) if runs[k] != runs[k - 1]]
    # an arm drawing part of it, in another order (concurrent mode), still never overdraws a pen
    keep = np.sort(rng.choice(len(lengths), 120, replace=False))
    order = keep[rng.permutation(len(keep))]
    sub_l, sub_r = lengths[order], [runs[k] for k in order]
    lives = pen_lives(len(order), fresh_pen_starts(sub_l, sub_r, max_m))
    assert [k for life in lives for k in life] == list(range(len(order)))
    assert max(sub_l[life.start:life.stop].sum() for life in lives) <= max_m + 1e-9
    # and takes no more pens than the ink needs, plus one per run it cannot share a pen across
    assert len(lives) <= len(set(sub_r)) + int(np.ceil(sub_l.sum() / max_m))


def test_no_limit_one_pen():
    assert fresh_pen_starts([0.1] * 5, [0] * 5, None) == []
    assert pen_lives(5, []) == [range(0, 5)]


def _tip_ink_per_pen(arm_traj, robot, pen):
    """Pen-down tip path (m) between the pen's picks (a gripper closing on it), from FK of the samples."""
    picks = [g.t for g in arm_traj.gripper if g.pen == pen and g.command == "closed"]
    tip = np.asarray(robot.fk(arm_traj.q), float)[:, :3, 3]
    step = np.linalg.norm(np.diff(tip, axis=0), axis=1)
    down = (arm_traj.pen[1:] > 0) & (arm_traj.pen[:-1] > 0)
    seg_t = arm_traj.t[1:]
    bounds = [*picks, np.inf]
    return [float(step[down & (seg_t > a) & (seg_t <= b)].sum()) for a, b in itertools.pairwise(bounds)]


@pytest.fixture(scope="module")
def worn():
    d = small_drawing()
    return d, plan_drawing(d, "dual-ur5e", pen_length_m=0.1, simulate=True)


def test_arms_put_the_worn_pen_back_and_take_a_fresh_one(worn):
    d, res = worn
    robots = {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in res.placement.arms}
    pens = res.motion.stats["pens"]
    for layer in d.layers:
        name = layer.pen.name
        (arm,) = [a for a, p in res.motion.order if p == name]
        tr = res.motion.arms[arm]
        ink = _tip_ink_per_pen(tr, robots[arm], name)
        # three circles of 75 mm: 226 mm of line, three pens of 100 mm
        assert len(ink) == pens[name]["pens_used"] == 3
        assert max(ink) <= 0.1 + 2e-3  # the sampled FK path, within the planner's tolerance
        assert sum(ink) == pytest.approx(pens[name]["ink_m"], rel=0.01)
        # one dock per pen on this cell: the operator refills it before each fresh pen
        pauses = [e for e in tr.events if e.kind == "pause" and f"fresh {name} pen" in e.message]
        assert len(pauses) == 2
        picks = [g for g in tr.gripper if g.pen == name and g.command == "closed"]
        assert all(picks[k].t < pauses[k].t0 < picks[k + 1].t for k in range(2))
    # nothing is lost: the replay drew the whole drawing (the simulation gate passed too)
    assert res.sim.stats["deviation"]["coverage"] > 0.99


def test_a_spare_dock_replaces_the_pause(tmp_path):
    text = (CELLS / "dual-ur5e.toml").read_text(encoding="utf-8")
    text += '\n[[docks]]\npen = 0\narm = "left"\nxyz = [-0.80, -0.15, 0.06]\nrpy_deg = [0.0, 0.0, 0.0]\n'
    cell_file = tmp_path / "spare.toml"
    cell_file.write_text(text, encoding="utf-8")
    cell = load_cell(cell_file)
    d = small_drawing()
    d.layers = d.layers[:1]  # cyan only
    res = plan_drawing(d, cell, pen_length_m=0.12, simulate=False)
    tr = res.motion.arms["left"]
    assert res.motion.stats["pens"]["cyan"]["pens_used"] == 2
    assert not [e for e in tr.events if e.kind == "pause"]
    # the second pick closes the fingers on the spare pen, not on the first dock's
    robot = robot_mod.load("ur5e", tcp=cell.tool.tcp_m)
    picks = [g.t for g in tr.gripper if g.pen == "cyan" and g.command == "closed"]
    assert len(picks) == 2
    base = res.placement.arms[0].base if res.placement.arms[0].name == "left" else res.placement.arms[1].base
    world = [(base @ robot.fk(tr.q[np.searchsorted(tr.t, t)]))[:3, 3] for t in picks]
    docks = [np.asarray(dk.pose)[:3, 3] for dk in cell.docks if dk.arm == "left" and dk.pen == 0]
    for w, dk in zip(world, docks, strict=True):
        assert np.linalg.norm(w[:2] - dk[:2]) < 1e-3


def test_bad_pen_length_is_refused():
    d = small_drawing()
    with pytest.raises(ParameterError, match=r"pen length|--pen-length"):
        plan_drawing(d, "dual-ur5e", pen_length_m=-1.0, simulate=False)
    d.metadata["pen_max_length_m"] = {"cyan": 0.0}
    with pytest.raises(ParameterError, match="cyan"):
        plan_drawing(d, "dual-ur5e", simulate=False)
