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
    assert rep.classes["self"]["min_mm"] >= 10.0 and rep.classes["arm-arm"]["min_mm"] >= 10.0
    # independently: URDF link frames (numpy chain) of every sample; capsule ends minus radius above z = 0
    model = collision_model(dual, robots)
    for name, tr in plan.arms.items():
        rob, bodies = robots[name], model.arms[name]
        links = rob.fk_links(tr.q)
        world = model.bases[name] @ links
        for li, c in enumerate(bodies.capsules):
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
        assert v["min_mm"] >= 10.0 and len(v["bodies"]) == 2 and v["t"] >= 0


def test_box_across_the_strokes_is_refused(dual, dual_plan):
    pl, plan = dual_plan
    # a bar 40 mm above the canvas, across the drawing: the gripper passes through it
    rect = pl.canvas
    centre = dual.canvas.to_world(np.array([[rect.x + rect.w / 2, rect.y + rect.h / 2]]))[0]
    bar = Obstacle(
        "bar", pose_from_xyz_rpy(centre + [0, 0, 0.06], [0, 0, 0]), np.array([0.6, 0.02, 0.02])
    )
    blocked = dataclasses.replace(dual, obstacles=[*dual.obstacles, bar])
    with pytest.raises(ValidationError) as exc:
        validate(plan, _robots(pl), cell=blocked)
    msg = str(exc.value)
    assert "collision t = " in msg and " s: arm " in msg and "bar" in msg and "mm apart" in msg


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
    assert (d[elbow_z < 0] < 0).all() and (d[elbow_z > 0.1] >= 0.01).any()


def test_cell_obstacles_parse_and_list():
    cell = load_cell("dual-ur5e")
    assert [o.name for o in cell.obstacles] == ["table"] and cell.safety_margin_mm == 10.0
    text = describe_cell(cell, drawable=False)
    assert "obstacle table" in text and "safety margin 10 mm" in text
    lines = collision_model(cell).describe()
    assert any("holder" in x for x in lines) and any("dock_pen" in x for x in lines)
    base = load_cell_text("dual-ur5e")
    with pytest.raises(ParameterError, match="obstacles\\[1\\].size_m"):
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
    assert rep.classes["arm-arm"] is None and rep.classes["environment"]["min_mm"] >= 10.0


def load_cell_text(name: str) -> str:
    from importlib import resources

    return (resources.files("tspbot.data") / "cells" / f"{name}.toml").read_text(encoding="utf-8")
