"""The collision model and gate on real UR5e / iiwa kinematics: geometry, bounds, planted collisions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from collision_fixtures import small_drawing

from tspbot import robot as robot_mod
from tspbot.cell import Obstacle, describe_cell, load_cell, parse_cell, place
from tspbot.cell._geom import pose_from_xyz_rpy
from tspbot.collision import capsule_points, check_plan, clearance, collision_model
from tspbot.collision.check import motion_bound
from tspbot.errors import InputError, ParameterError, ValidationError
from tspbot.motion import plan_motion, validate


def _robots(placement):
    return {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in placement.arms}


def _plan(cell, drawing=None, mode="shared"):
    d = drawing or small_drawing()
    pl = place(d, cell, canvas=d.size_mm, mode=mode)
    return pl, plan_motion(pl, cell)


@pytest.fixture(scope="module")
def dual():
    return load_cell("dual-ur5e")


@pytest.fixture(scope="module")
def dual_plan(dual):
    return _plan(dual)


def test_capsule_points_follow_the_urdf_frames():
    rng = np.random.default_rng(3)
    for name, tcp in (("ur5e", 0.20), ("iiwa7", 0.18)):
        rob = robot_mod.load(name, tcp=tcp)
        cell = load_cell("dual-ur5e" if name == "ur5e" else "mobile-iiwa")
        model = collision_model(cell)
        bodies = next(iter(model.arms.values()))
        q = rng.uniform(rob.lower, rob.upper, (200, rob.dof))
        base = pose_from_xyz_rpy([0.1, -0.2, 0.3], [0.0, 0.0, 30.0])
        P = capsule_points(rob, bodies, q, base)
        links, flange = rob.fk_links(q), rob.fk_flange(q)  # numpy chain of the URDF / DH flange
        for li, c in enumerate(bodies.capsules):
            T = base @ (flange if c.frame < 0 else links[:, c.frame])
            for e, p in enumerate((c.p0, c.p1)):
                np.testing.assert_allclose(P[:, li, e], (T @ np.append(p, 1.0))[:, :3], atol=1e-12)


def test_motion_bound_covers_the_motion_between_samples():
    rob = robot_mod.load("ur5e", tcp=0.2)
    bodies = collision_model(load_cell("dual-ur5e")).arms["left"]
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(40):
        q0 = rng.uniform(-3, 3, 6)
        q1 = q0 + rng.normal(0, 0.03, 6)
        s = np.linspace(0, 1, 41)[:, None]
        qs = (1 - s) * q0 + s * q1
        P = capsule_points(rob, bodies, qs, np.eye(4))
        infl = motion_bound(bodies, P[[0, -1]], np.stack([q0, q1]))[0]
        # every point of each segment, and of each capsule's surface ring, stays within the bound
        lam = np.linspace(0, 1, 11)[None, :, None]
        seg = (1 - lam) * P[:, :, :1] + lam * P[:, :, 1:2]  # (S, L, 11, 3) segment points over time
        moved = np.linalg.norm(seg - seg[:1], axis=-1).max(axis=(0, 2))
        assert np.all(moved <= infl + 1e-12)
        moving = infl > 0
        worst = max(worst, float((moved[moving] / infl[moving]).max()))
    assert worst > 0.3  # the bound is not vacuous


def _brute_distance(A, ra, B, rb, n=60):
    """Capsule-capsule surface distance by dense sampling of both axes."""
    s = np.linspace(0, 1, n)[:, None]
    pa = (1 - s) * A[0] + s * A[1]
    pb = (1 - s) * B[0] + s * B[1]
    return float(np.min(np.linalg.norm(pa[:, None] - pb[None], axis=-1))) - ra - rb


def test_arm_arm_distance_agrees_with_brute_force(dual):
    from tspbot.collision import check_timelines
    from tspbot.collision.check import ArmTimeline

    model = collision_model(dual)
    rob = robot_mod.load("ur5e", tcp=0.2)
    rng = np.random.default_rng(7)
    n = 30
    qa, qb = rng.uniform(-3, 3, (n, 6)), rng.uniform(-3, 3, (n, 6))
    ta, tb = model.arms["left"], model.arms["right"]
    Pa = capsule_points(rob, ta, qa, model.bases["left"])
    Pb = capsule_points(rob, tb, qb, model.bases["right"])
    t = np.arange(n) * 1.0
    zeros_a, zeros_b = np.zeros((n, len(ta.capsules))), np.zeros((n, len(tb.capsules)))
    rep = check_timelines(
        model,
        [
            ArmTimeline("left", ta, t, Pa, zeros_a, np.full(n, -1)),
            ArmTimeline("right", tb, t, Pb, zeros_b, np.full(n, -1)),
        ],
    )
    got = rep.classes["arm-arm"]["min_mm"] / 1000.0
    want = min(
        _brute_distance(Pa[i, x], ta.radius[x], Pb[i, y], tb.radius[y])
        for i in range(n)
        for x in range(len(ta.capsules))
        for y in range(len(tb.capsules))
    )
    assert got == pytest.approx(want, abs=2e-3)  # the sampled reference overestimates by < 1 mm


def test_demo_plan_keeps_every_link_above_the_table(dual, dual_plan):
    pl, plan = dual_plan
    robots = _robots(pl)
    rep = check_plan(plan, dual, robots)
    assert rep.ok, rep.violations[:3]
    assert rep.classes["environment"]["min_mm"] >= 10.0
    assert rep.classes["self"]["min_mm"] >= 10.0
    assert rep.classes["arm-arm"]["min_mm"] >= 10.0
    # independently: URDF link frames (numpy chain) of every sample; capsule ends minus radius above z = 0
    model = collision_model(dual, robots)
    for name, tr in plan.arms.items():
        rob, bodies = robots[name], model.arms[name]
        links = rob.fk_links(tr.q)
        world = model.bases[name] @ links
        for c in bodies.capsules:
            if c.frame <= 0:
                continue  # base link: stands on the table; tool capsules: checked by the gate above
            for p in (c.p0, c.p1):
                z = (world[:, c.frame] @ np.append(p, 1.0))[:, 2] - c.radius
                assert z.min() > 0.0, (name, c.name, z.min())


def test_validator_gate_reports_collision_figures(dual, dual_plan):
    pl, plan = dual_plan
    rep = validate(plan, _robots(pl), cell=dual)
    assert rep.ok
    assert set(rep.collision["classes"]) == {"self", "environment", "arm-arm"}
    for v in rep.collision["classes"].values():
        assert v["min_mm"] >= 10.0
        assert len(v["bodies"]) == 2
        assert v["t"] >= 0


def test_box_across_the_strokes_is_refused(dual, dual_plan):
    pl, plan = dual_plan
    # a bar 40 mm above the canvas, across the drawing: the gripper passes through it
    rect = pl.canvas
    centre = dual.canvas.to_world(np.array([[rect.x + rect.w / 2, rect.y + rect.h / 2]]))[0]
    bar = Obstacle(
        "bar", pose_from_xyz_rpy(centre + np.array([0.0, 0.0, 0.06]), [0, 0, 0]), np.array([0.6, 0.02, 0.02])
    )
    blocked = dataclasses.replace(dual, obstacles=[*dual.obstacles, bar])
    with pytest.raises(ValidationError) as exc:
        validate(plan, _robots(pl), cell=blocked)
    msg = str(exc.value)
    assert "collision t = " in msg
    assert " s: arm " in msg
    assert "bar" in msg
    assert "mm apart" in msg


def test_bases_too_close_are_refused(dual):
    text = (
        load_cell_text("dual-ur5e")
        .replace("xyz = [-0.45, 0.0, 0.0]", "xyz = [-0.10, 0.0, 0.0]")
        .replace("xyz = [0.45, 0.0, 0.0]", "xyz = [0.10, 0.0, 0.0]")
    )
    near = parse_cell(text, source="near")
    pl, plan = _plan(near)
    rep = check_plan(plan, near, _robots(pl))
    assert not rep.ok
    assert any("arms left and right" in v for v in rep.violations)
    assert rep.classes["arm-arm"]["min_mm"] < 10.0


def test_park_pose_in_the_other_arms_path_is_refused(dual, dual_plan):
    pl, plan = dual_plan
    robots = _robots(pl)
    # hold the right arm still above the middle of the drawing for the whole job
    right = plan.arms["right"]
    rect = pl.canvas
    centre = np.array([[rect.x + rect.w / 2, rect.y + rect.h / 2]])
    from tspbot.cell.reach import canvas_poses

    pose = canvas_poses(dual.canvas_in_base("right"), centre, height_m=0.08)[0]
    q = robots["right"].ik(pose)[0]
    blocked = dataclasses.replace(
        right, q=np.repeat(q[None], len(right.t), 0), qd=np.zeros_like(right.qd)
    )
    plan2 = dataclasses.replace(plan, arms={"left": plan.arms["left"], "right": blocked})
    rep = check_plan(plan2, dual, robots)
    assert not rep.ok
    assert rep.classes["arm-arm"]["min_mm"] < 10.0


def test_clearance_prefers_elbow_up_over_the_table(dual):
    model = collision_model(dual)
    rob = robot_mod.load("ur5e", tcp=0.2)
    from tspbot.cell.reach import canvas_poses

    pose = canvas_poses(dual.canvas_in_base("left"), np.array([[400.0, 200.0]]))[0]
    sols = rob.ik(pose)
    d = clearance(model, rob, "left", sols, path=False)
    elbow_z = (model.bases["left"] @ rob.fk_links(sols)[:, 3])[
        :, 2, 3
    ]  # forearm frame = elbow joint
    assert (d[elbow_z < 0] < 0).all()
    assert (d[elbow_z > 0.1] >= 0.01).any()


def test_cell_obstacles_parse_and_list():
    cell = load_cell("dual-ur5e")
    assert [o.name for o in cell.obstacles] == ["table"]
    assert cell.safety_margin_mm == 10.0
    text = describe_cell(cell, drawable=False)
    assert "obstacle table" in text
    assert "safety margin 10 mm" in text
    lines = collision_model(cell).describe()
    assert any("holder" in x for x in lines)
    assert any("dock_pen" in x for x in lines)
    base = load_cell_text("dual-ur5e")
    with pytest.raises(ParameterError, match=r"obstacles\[1\]\.size_m"):
        parse_cell(
            base
            + '\n[[obstacles]]\nname = "x"\nxyz = [0, 0, 0]\nrpy_deg = [0, 0, 0]\nsize_m = [1, 0, 1]\n'
        )
    with pytest.raises(InputError, match="unknown key"):
        parse_cell(
            base + '\n[[obstacles]]\nname = "x"\nxyz = [0, 0, 0]\nrpy_deg = [0, 0, 0]\n'
            'size_m = [1, 1, 1]\ncolour = "red"\n'
        )


def test_mobile_iiwa_plan_passes_the_gate():
    cell = load_cell("mobile-iiwa")
    d = small_drawing(300.0, 200.0)
    pl, plan = _plan(cell, d)
    rep = check_plan(plan, cell, _robots(pl))
    assert rep.ok, rep.violations[:3]
    assert rep.classes["arm-arm"] is None
    assert rep.classes["environment"]["min_mm"] >= 10.0


def load_cell_text(name: str) -> str:
    from importlib import resources

    return (resources.files("tspbot.data") / "cells" / f"{name}.toml").read_text(encoding="utf-8")


# ------------------------------------------------------------ the streamed check against a reference
def _same_reports(got, want):
    assert got.classes == want.classes
    assert got.violations == want.violations
    assert (got.ok, got.samples, got.margin_mm) == (want.ok, want.samples, want.margin_mm)


def _same_distances(res, ref, margin):
    """Wherever the streamed check gives a distance it is the reference's, with the same pair; it gives
    every one below the margin and the first sample of each row's minimum."""
    for k in (0, 2, 4):
        got, want, kg, kw = res[k], ref[k], res[k + 1], ref[k + 1]
        assert got.shape == want.shape
        fin = np.isfinite(got)
        np.testing.assert_allclose(got[fin], want[fin], rtol=0, atol=1e-12)
        assert np.array_equal(kg[fin], kw[fin])
        assert fin[want < margin].all()
        for r in range(len(want)):
            if np.isfinite(want[r]).any():
                assert fin[r, int(np.argmin(want[r]))]


def _ref_report(model, tls, ref, margin):
    """check_timelines_ref's report for ``margin`` from its distances ``ref`` (computed once)."""
    from tspbot.collision import check as ck

    pr = ck._pairs(model, [tl.bodies for tl in tls], [tl.local_points is not None for tl in tls])
    return ck._report(pr, tls[0].t, margin, ref, 0.0, 0.0)


def _streamed(plan, cell, robots, model, dt, margin):
    from tspbot.collision import check as ck

    t = ck._grid(plan, dt)
    names = list(plan.arms)
    samples = [ck.arm_samples(plan.arms[a], robots[a], model.arms[a], model, list(cell.docks), t,
                              gripper=cell.tool.gripper, base_world=model.bases[a]) for a in names]
    return ck._joint_distances(model, [robots[a] for a in names], [model.arms[a] for a in names],
                               samples, len(t), margin)[1]


@pytest.mark.parametrize("dt, margin_mm", [(0.01, None), (0.01, 60.0), (0.004, 400.0)])
def test_streamed_gate_matches_the_unfused_reference_on_a_real_plan(dual, dual_plan, dt, margin_mm):
    from tspbot.collision import check as ck

    pl, plan = dual_plan
    robots = _robots(pl)
    model = collision_model(dual, robots)
    margin = model.margin_m if margin_mm is None else margin_mm * 1e-3
    tls = ck.plan_timelines(plan, dual, robots, model, dt=dt)
    ref = ck._ref_distances(model, tls)[1]
    want = _ref_report(model, tls, ref, margin)
    if margin_mm is None:
        _same_reports(ck.check_timelines_ref(model, tls), want)
    _same_reports(check_plan(plan, dual, robots, model=model, dt=dt, margin_mm=margin_mm), want)
    _same_reports(ck.check_timelines(model, tls, margin_m=margin), want)
    _same_distances(_streamed(plan, dual, robots, model, dt, margin), ref, margin)
    if margin_mm == 400.0:  # stretches below the margin in every class, across parallel tasks
        assert len(tls[0].t) > 8192
        assert {v.split(": ")[1].split()[0] for v in want.violations} >= {"arm", "arms"}


def test_streamed_gate_matches_the_reference_on_a_mobile_plan():
    from tspbot.collision import check as ck
    from tspbot.drawing import Drawing, Layer, Pen, Stroke

    cell = load_cell("mobile-iiwa")
    a = np.linspace(0.0, 2 * np.pi, 60)
    circles = [Stroke(np.column_stack([40 + 480 * k + 12 * np.cos(a), 100 + 12 * np.sin(a)]))
               for k in range(5)]
    pl, plan = _plan(cell, Drawing(2000.0, 200.0, [Layer(Pen("black", "#000000", 0.4), circles)]))
    robots = _robots(pl)
    model = collision_model(cell, robots)
    tls = ck.plan_timelines(plan, cell, robots, model)
    assert tls[0].local_points is not None  # the Ridgeback's body rides with the arm
    assert any(s.kind == "base_move" for tr in plan.arms.values() for s in tr.segments)
    assert len(np.unique(tls[0].points[:, 0, 0], axis=0)) > 2  # the base moves between regions
    ref = ck._ref_distances(model, tls)[1]
    for margin in (model.margin_m, 0.3):
        want = _ref_report(model, tls, ref, margin)
        _same_reports(check_plan(plan, cell, robots, model=model, margin_mm=margin * 1e3), want)
        _same_distances(_streamed(plan, cell, robots, model, 0.01, margin), ref, margin)


@pytest.mark.parametrize("n", [1, 2, 257, 9000])
def test_streamed_check_matches_the_reference_on_random_configurations(n):
    from tspbot.collision import check as ck

    text = (
        load_cell_text("dual-ur5e")
        .replace("xyz = [-0.45, 0.0, 0.0]", "xyz = [-0.28, 0.0, 0.0]")
        .replace("xyz = [0.45, 0.0, 0.0]", "xyz = [0.28, 0.0, 0.0]")
    )
    cell = parse_cell(text, source="near")  # bases 0.56 m apart: the arms meet
    model = collision_model(cell)
    rob = robot_mod.load("ur5e", tcp=0.2)
    rng = np.random.default_rng(n)
    t = np.arange(n) * 0.01
    samples, tls = [], []
    for arm in ("left", "right"):
        b = model.arms[arm]
        # a random walk through the joint space with some jumps: small and large motion bounds
        steps = rng.normal(0.0, 0.03, (n, rob.dof))
        steps[rng.random(n) < 0.02] *= 30.0
        q = np.clip(rng.uniform(-2.0, 2.0, rob.dof) + np.cumsum(steps, axis=0), rob.lower, rob.upper)
        fingers = np.repeat(rng.integers(0, 2, n // 50 + 1), 50)[:n].astype(np.int8)
        pen = np.repeat(rng.random(n // 70 + 1) < 0.6, 70)[:n]
        ctx = np.repeat(rng.integers(-1, len(cell.docks), n // 30 + 1), 30)[:n].astype(np.int64)
        cushion = rng.uniform(0.0, 2e-3, len(b.capsules))
        samples.append(ck.ArmSamples(q, model.bases[arm][None], np.zeros(n, np.int64), fingers, pen,
                                     ctx, cushion, False))
        P = capsule_points(rob, b, q, model.bases[arm])
        infl = motion_bound(b, P, q, cushion)
        ck._switch_off(b, infl, fingers, pen)
        tls.append(ck.ArmTimeline(arm, b, t, P, infl, ctx))
    bodies = [model.arms["left"], model.arms["right"]]
    ref = ck._ref_distances(model, tls)[1]
    if n > 1000:
        # real collisions to find
        assert (ref[4] < 0.0).any()
        assert (ref[0] < 0.05).any()
    for margin in (0.01, 0.1, 3.0):
        _same_distances(ck._joint_distances(model, [rob, rob], bodies, samples, n, margin)[1], ref,
                        margin)
        _same_distances(ck._point_distances(model, tls, margin)[1], ref, margin)
        want = _ref_report(model, tls, ref, margin)
        _same_reports(ck.check_samples(model, [rob, rob], bodies, samples, t, margin), want)
        _same_reports(ck.check_timelines(model, tls, margin_m=margin), want)
