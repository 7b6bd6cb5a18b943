from __future__ import annotations

import numpy as np
import pytest
from plan_samples import segment, trajectory
from sim_fixtures import make_cell, plan_from_drawing

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import InputError, ParameterError
from tspbot.geometry import densify, densify_reference
from tspbot.sim.render import render_drawing
from tspbot.sim.replay import compare, replay, simulate, tip_in_canvas


def test_replay_reproduces_the_drawing(two_pen_drawing, cell, scara):
    plan = plan_from_drawing(two_pen_drawing, cell, scara, step_mm=0.4)
    sim = simulate(plan, cell, two_pen_drawing, px_per_mm=6)
    dev = sim.stats["deviation"]
    assert dev["max_deviation_mm"] < 0.03  # chords of 0.4 mm samples on the curves
    assert dev["max_missing_mm"] < 0.15
    assert dev["coverage"] == 1.0
    assert set(sim.replay.traces) == {"cyan", "yellow"}
    assert len(sim.replay.traces["yellow"]) == 2  # the triangle and the dot
    arm = sim.stats["arms"]["arm"]
    assert arm["lifted_pen_down_samples"] == 0
    assert arm["max_abs_z_pen_down_mm"] < 1e-9
    # sim.png looks like the preview
    ref = render_drawing(two_pen_drawing, px_per_mm=6).astype(float)
    assert sim.image.shape == ref.shape
    assert np.abs(sim.image.astype(float) - ref).mean() < 1.0


def test_misplaced_base_shows_as_deviation(two_pen_drawing, cell, scara):
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    moved = make_cell(base_xyz=(0.0012, 0.0, 0.0))  # the real base sits 1.2 mm off
    dev = compare(replay(plan, moved), two_pen_drawing)
    assert 1.1 < dev["max_deviation_mm"] < 1.3
    assert dev["coverage"] < 1.0


def test_hovering_pen_draws_nothing(two_pen_drawing, cell, scara):
    plan = plan_from_drawing(two_pen_drawing, cell, scara, z_offset_mm=2.0)
    res = replay(plan, cell, contact_tol_mm=0.5)
    assert res.traces == {}
    assert res.arms["arm"]["lifted_pen_down_samples"] == int(plan.pen.sum())
    assert compare(res, two_pen_drawing)["coverage"] == 0.0
    assert replay(plan, cell, contact_tol_mm=2.5).traces  # a softer pen reaches


def test_rotated_frames(two_pen_drawing, scara):
    c = make_cell(base_xyz=(0.05, 0.02, 0.0))
    ang = np.deg2rad(35)
    rz = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    c.robot("arm").base[:3, :3] = rz
    c.canvas.pose[:3, :3] = rz.T
    c.canvas.pose[:3, 3] = [0.2, -0.05, 0.0]
    plan = plan_from_drawing(two_pen_drawing, c, scara)
    p = tip_in_canvas(plan, c)
    assert np.abs(p[plan.pen == 1, 2]).max() < 1e-9
    assert compare(replay(plan, c), two_pen_drawing)["max_deviation_mm"] < 0.05


def test_mobile_base_poses_per_sample(two_pen_drawing, cell, scara):
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    shifted = make_cell(base_xyz=(0.3, 0.0, 0.0))  # nominal base elsewhere ...
    plan.base_poses = np.broadcast_to(cell.robot("arm").base, (len(plan.t), 4, 4)).copy()  # ... but
    assert compare(replay(plan, shifted), two_pen_drawing)["max_deviation_mm"] < 0.05  # logged here


def test_tip_positions_in_blocks_and_rows(two_pen_drawing, cell, scara, monkeypatch):
    """FK runs block by block (a mural's millions of samples) and can take some rows only: both give
    exactly the whole array's numbers, per-sample base poses included."""
    import importlib

    rp = importlib.import_module("tspbot.sim.replay")
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    moved = cell.robot("arm").base.copy()
    moved[0, 3] += 0.01
    plan.base_poses = np.stack([cell.robot("arm").base, moved])  # two regions, 10 mm apart
    plan.base_pose_index = (np.arange(len(plan.t)) * 2 // len(plan.t)).astype(np.int64)
    whole = tip_in_canvas(plan, cell)
    monkeypatch.setattr(rp, "_FK_BLOCK", 7)
    np.testing.assert_array_equal(tip_in_canvas(plan, cell), whole)
    rows = np.flatnonzero(plan.pen == 1)[::3]
    np.testing.assert_array_equal(tip_in_canvas(plan, cell, rows=rows), whole[rows])
    plan.base_pose_index = np.zeros(len(plan.t), np.int64)  # every sample from the first base
    shift = np.linalg.norm(whole - tip_in_canvas(plan, cell), axis=1)
    second = (np.arange(len(plan.t)) * 2 // len(plan.t)) == 1
    np.testing.assert_allclose(shift[second], 10.0, atol=1e-9)  # the second region's tips, 10 mm off
    np.testing.assert_allclose(shift[~second], 0.0, atol=1e-12)


def test_fidelity_against_reference(two_pen_drawing, cell, scara):
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    good = render_drawing(two_pen_drawing, px_per_mm=4).astype(float) / 255
    blank = np.ones_like(good)
    f_good = simulate(plan, cell, two_pen_drawing, px_per_mm=4, reference_rgb=good).stats[
        "fidelity"
    ]
    f_blank = simulate(plan, cell, two_pen_drawing, px_per_mm=4, reference_rgb=blank).stats[
        "fidelity"
    ]
    assert f_good["delta_e_mean"] < 0.2 * f_blank["delta_e_mean"]
    assert f_good["psnr_tone"] > f_blank["psnr_tone"] + 10
    assert f_good["ssim_tone"] > 0.99


def test_errors(two_pen_drawing, cell, scara):
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    with pytest.raises(ParameterError):
        replay(plan, cell, contact_tol_mm=0)
    plan.q = plan.q[:-1]
    with pytest.raises(InputError, match="shape"):
        replay(plan, cell)


def test_densify_kernel_matches_reference():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 10, (50, 2))
    a, b = densify(p, 0.3), densify_reference(p, 0.3)
    np.testing.assert_allclose(a, b)
    assert np.hypot(*np.diff(a, axis=0).T).max() <= 0.3 + 1e-12


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_real_robot_replay(name):
    import tspbot.robot as robot
    model = robot.load(name, tcp=0.2)
    if not hasattr(model, "ik"):
        pytest.skip(f"the {name} model has no ik yet")
    # a canvas 0.45 m in front of the base, 0.1 m up, facing up; the tool points down at it
    canvas = np.eye(4)
    canvas[:3, 3] = [0.45, -0.1, 0.1]
    from types import SimpleNamespace

    spec = SimpleNamespace(name="arm", model=name, base=np.eye(4), tcp_m=0.2)
    cell = SimpleNamespace(
        robots=[spec],
        robot=lambda n: spec,
        canvas=SimpleNamespace(pose=canvas, max_w_mm=300, max_h_mm=300),
    )
    xy = np.column_stack([np.linspace(20, 180, 81), 50 + 30 * np.sin(np.linspace(0, 3, 81))])
    d = Drawing(200, 150, [Layer(Pen("k", "#000000", 0.5), [Stroke(xy)])])
    q, seed = [], None
    for x, y in xy:
        pose = np.eye(4)
        pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool z down into the canvas
        pose[:3, 3] = canvas[:3, 3] + [x * 1e-3, y * 1e-3, 0.0]
        sols = model.ik(pose, seed=seed)
        assert len(sols)
        seed = sols[0]
        q.append(sols[0])
    t = np.arange(len(q)) * 0.05
    traj = trajectory(
        "arm",
        name,  # the planner stores the robot's name; the replay loads it with the cell's pen length
        model.joint_names,
        t,
        np.array(q),
        pen=np.ones(len(q), np.int8),
        segments=[segment(t, "draw", float(t[0]), float(t[-1]), pen=1, layer="k", stroke=0)],
    )
    res = replay(traj, cell)
    assert set(res.traces) == {"k"}
    dev = compare(res, d)
    assert dev["max_deviation_mm"] < 0.05
    assert dev["coverage"] > 0.99
