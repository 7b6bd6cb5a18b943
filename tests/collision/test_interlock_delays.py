"""Interlocked dual-arm plans replayed with random delays keep the safety margin.

Each arm's trajectory is cut at its sync points and at every operator moment (gripper stages, pen-change
pauses); the replay injects a random delay before each piece and lets an arm pass a sync point only once
the other arm has passed the sync point it waits for — what the two controllers do with the I/O
handshake. The time-warped trajectories then go through the collision gate.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from collision_fixtures import small_drawing

from tspbot import robot as robot_mod
from tspbot.cell import load_cell, place
from tspbot.collision import check_plan
from tspbot.motion import plan_motion


def _pieces(traj):
    """Cut times (s): sync points and the start of every gripper hold / pause, with the sync there."""
    cuts = {s.t: s for s in traj.syncs}
    grip_t = [g.t for g in traj.gripper]
    for seg in traj.segments:
        starts_hold = seg.kind == "pause" or any(abs(seg.t0 - g) < 1e-9 for g in grip_t)
        if starts_hold and not any(abs(seg.t0 - c) < 1e-9 for c in cuts):
            cuts[seg.t0] = None
    times = sorted(t for t in cuts if 1e-9 < t < traj.duration - 1e-9)
    return [0.0, *times, traj.duration], [cuts.get(t) for t in [0.0, *times]]


def replay(plan, rng, max_delay):
    """Start times of every piece of every arm under random delays (event-driven, both arms)."""
    arms = list(plan.arms)
    bounds = {a: _pieces(plan.arms[a]) for a in arms}
    nxt = {a: 0 for a in arms}
    ready = {a: 0.0 for a in arms}
    passed_at: dict[str, dict[int, float]] = {a: {0: 0.0} for a in arms}
    starts: dict[str, list[float]] = {a: [] for a in arms}
    progress = True
    while progress:
        progress = False
        for a in arms:
            cuts, syncs = bounds[a]
            p = nxt[a]
            if p >= len(cuts) - 1:
                continue
            sp = syncs[p]
            go = ready[a]
            if sp is not None and sp.wait_for > 0:
                when = passed_at[sp.other].get(sp.wait_for)
                if when is None:
                    continue  # the other arm has not got there yet
                go = max(go, when)
            go += float(rng.uniform(0.0, max_delay))
            if sp is not None:
                passed_at[a][sp.index] = go
            starts[a].append(go)
            ready[a] = go + (cuts[p + 1] - cuts[p])
            nxt[a] = p + 1
            progress = True
    for a in arms:
        assert nxt[a] == len(bounds[a][0]) - 1, f"arm {a} deadlocked at piece {nxt[a]}"
    return bounds, starts


def warped(traj, cuts, starts, drop=()):
    """The trajectory with each piece moved to its start time, holding still in between (pieces in
    ``drop``, holds, are left out)."""
    t, q, qd = [], [], []
    segs, grips = [], []
    shift_of = []
    for p in range(len(cuts) - 1):
        a, b = cuts[p], cuts[p + 1]
        shift = starts[p] - a
        shift_of.append((a, b, shift))
        if p in drop:
            continue
        m = (traj.t >= a - 1e-9) & (traj.t <= b + 1e-9)
        t.append(traj.t[m] + shift)
        q.append(traj.q[m])
        qd.append(
            np.where(np.isclose(traj.t[m], a) | np.isclose(traj.t[m], b), 0.0, 1.0)[:, None]
            * traj.qd[m]
        )
    tt, qq, qqd = np.concatenate(t), np.concatenate(q), np.concatenate(qd)

    def move(x, *, end=False):
        # a time on a cut belongs to the piece that starts there, an end time to the piece ending there
        for a, b, shift in shift_of:
            if (a - 1e-9 < x <= b + 1e-9) if end else (a - 1e-9 <= x < b - 1e-9):
                return x + shift
        return x + shift_of[-1][2]

    for s in traj.segments:
        segs.append(dataclasses.replace(s, t0=move(s.t0), t1=move(s.t1, end=True)))
    for g in traj.gripper:
        grips.append(dataclasses.replace(g, t=move(g.t)))
    # one sample per time: the joint values at a cut are the same on both sides
    keep = np.concatenate([[True], np.diff(tt) > 1e-12])
    return dataclasses.replace(
        traj,
        t=tt[keep],
        q=qq[keep],
        qd=qqd[keep],
        segments=segs,
        gripper=grips,
        pen=np.zeros(int(keep.sum()), np.int8),
        base_pose_index=None,
    )


def _end_together(arms):
    """Both arms on one clock to the end: the one that finishes first holds its last pose."""
    T = max(x.t[-1] for x in arms.values())
    out = {}
    for a, x in arms.items():
        out[a] = x if x.t[-1] >= T else dataclasses.replace(
            x, t=np.append(x.t, T), q=np.vstack([x.q, x.q[-1]]), qd=np.vstack([x.qd, 0 * x.qd[-1]]),
            pen=np.append(x.pen, 0).astype(np.int8), base_pose_index=None)
    return out


@pytest.mark.parametrize("mode", ["shared", "concurrent"])
def test_random_delays_never_break_the_margin(mode):
    cell = load_cell("dual-ur5e")
    d = small_drawing()
    pl = place(d, cell, canvas=(300.0, 250.0) if mode == "concurrent" else d.size_mm, mode=mode)
    plan = plan_motion(pl, cell)
    robots = {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in pl.arms}
    assert all(plan.arms[a].syncs for a in plan.arms), "a dual-arm plan must carry interlocks"
    # nominal: the planner's own timing passes
    assert check_plan(plan, cell, robots).ok
    # the same plan with its waits removed would put both arms on the canvas at once: the interlocks
    # are what keeps them apart (this is what the check below would catch without them)
    rng = np.random.default_rng(11)
    for trial in range(3):
        bounds, starts = replay(plan, rng, max_delay=40.0)
        arms = {}
        for a, tr in plan.arms.items():
            arms[a] = warped(tr, bounds[a][0], starts[a])
        delayed = dataclasses.replace(plan, arms=_end_together(arms))
        rep = check_plan(delayed, cell, robots)
        assert rep.ok, (trial, rep.violations[:3])
        assert rep.classes["arm-arm"]["min_mm"] >= 10.0


def test_without_interlocks_a_delay_can_crash():
    """Control: the same replay ignoring the sync points (arms start on their own clocks, as timed
    programs would after an operator delay) brings the arms within the margin for some delay."""
    cell = load_cell("dual-ur5e")
    d = small_drawing()
    pl = place(d, cell, canvas=d.size_mm, mode="shared")
    plan = plan_motion(pl, cell)
    robots = {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in pl.arms}
    # drop the waits: each arm's work starts at t = 0 (the other arm's hold removed)
    arms = {}
    for a, tr in plan.arms.items():
        waits = [s for s in tr.segments if s.kind == "wait"]
        if not waits:
            arms[a] = tr
            continue
        w = waits[0]
        cut = [0.0, w.t0, w.t1, tr.duration]
        arms[a] = warped(tr, cut, [0.0, w.t0, w.t0], drop=(1,))  # skip the first wait entirely
    rep = check_plan(dataclasses.replace(plan, arms=_end_together(arms)), cell, robots)
    assert not rep.ok
    assert rep.classes["arm-arm"]["min_mm"] < 10.0
