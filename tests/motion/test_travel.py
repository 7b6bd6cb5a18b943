"""Pen-up travel keeps the pen off the canvas, also where a joint move sags through it."""

from __future__ import annotations

import numpy as np
import pytest

import tspbot.robot as robot_mod
from tspbot.motion._arm_planner import ArmPlanner, _joint_line
from tspbot.motion._timeline import Options, Timeline

# A branch change captured from a 40k-point mural (960 x 400 mm) on mobile-iiwa, pen up 10 mm at both
# ends, near the edge of the reach: the straight joint line between them dips 6 mm into the wall and
# neither end can be lifted 5 cm. The plan used to take it as it was, and the gate refused the plan.
Q0 = [1.353131886633994, -1.8967418130727014, -1.5148613036633585, -2.0154906589550428, -2.653827662842186,
      0.2669510635699455, -0.33248431913465337]
Q1 = [-0.8151843455078004, 0.6549924040830444, 0.0526893190313756, -2.020073399032607, -0.8376703718982225,
      -1.2214509627757955, 0.0]
CANVAS = [[0.0, 0.0, -1.0, 0.62], [1.0, 0.0, 0.0, -0.615], [0.0, -1.0, 0.0, 0.94], [0.0, 0.0, 0.0, 1.0]]
OPTS = Options(speed_scale=0.2, accel_scale=1.0, grid_factor=4, lift_m=0.01, travel_m=0.03, hop_m=0.05,
               step_m=0.001, gripper_s=1.0, pause_s=30.0, base_speed_m_s=0.3, base_settle_s=2.0, dt=0.01,
               heights={"ready": 0.12, "approach": 0.03, "half_grasp": 0.0, "vertical_lift": 0.02,
                        "full_grasp": 0.02})


@pytest.fixture(scope="module")
def iiwa():
    return robot_mod.load("iiwa7", tcp=0.18)


def _planner(robot, q0):
    return ArmPlanner(robot, "arm", Timeline(np.asarray(q0, float)), OPTS, np.asarray([CANVAS], float),
                      canvas_size_mm=(6000.0, 1200.0))


def _tip_heights(planner, q):
    return planner.heights(np.asarray(q, float), 0)


def test_sagging_joint_move_is_raised_over_the_canvas(iiwa):
    p = _planner(iiwa, Q0)
    assert np.min(_tip_heights(p, _joint_line(np.asarray(Q0), np.asarray(Q1)))) < -0.005  # the case sags
    p.clear_ptp(np.asarray(Q1), 0, "travel", layer="k")
    q = np.vstack(p.tl.q)
    np.testing.assert_allclose(q[-1], Q1, atol=1e-12)
    z = _tip_heights(p, q)
    assert np.isfinite(z).any()  # the move passes over the sheet
    assert np.min(z) >= 0.5 * OPTS.lift_m
    # the validator checks the interpolated motion too: every joint step between samples is small
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.05


def test_move_that_keeps_clear_is_one_direct_leg(iiwa):
    p = _planner(iiwa, Q1)
    here = p.fk(np.asarray(Q1))
    # a few cm along the canvas at the same height, on the same branch: nothing to raise
    target = here.copy()
    target[:3, 3] += 0.03 * np.asarray(CANVAS)[:3, 0]
    q1 = iiwa.ik(target, np.asarray(Q1))
    q1 = np.asarray(q1, float).reshape(-1, 7)[0]
    p.clear_ptp(q1, 0, "travel", layer="k")
    assert len(p.tl.segments) == 1
    assert np.min(_tip_heights(p, np.vstack(p.tl.q))) >= 0.5 * OPTS.lift_m


def test_joint_line_spacing():
    a, b = np.zeros(7), np.linspace(-1.0, 1.0, 7)
    line = _joint_line(a, b)
    np.testing.assert_allclose(line[[0, -1]], [a, b])
    assert np.max(np.abs(np.diff(line, axis=0))) <= 0.005 + 1e-12
