"""Tool changes: the five stages, their gripper commands and the reachability of every waypoint."""

from __future__ import annotations

import numpy as np
import pytest
from motion_fixtures import Gantry, dock_pose

from tspbot.errors import IKError, ParameterError
from tspbot.motion import toolchange as tc


def test_pick_stages_in_the_papers_order():
    ops = tc.pick_ops()
    stages = list(dict.fromkeys(op.stage for op in ops[:-1]))
    assert stages == list(tc.STAGES)
    assert [op.command for op in ops if op.kind == "grip"] == ["open", "half", "closed"]
    # moves chain: each starts at the height where the previous one ended
    h = ops[0].h1
    for op in ops:
        assert op.h0 == pytest.approx(h)
        h = op.h1
    assert h == tc.DEFAULT_HEIGHTS["ready"]


def test_place_reverses_pick():
    place = tc.place_ops()
    assert [op.command for op in place if op.kind == "grip"] == ["half", "open"]
    assert place[0].h0 == place[-1].h1 == tc.DEFAULT_HEIGHTS["ready"]
    moves = [op for op in place if op.kind == "move"]
    assert min(op.h1 for op in moves) == tc.DEFAULT_HEIGHTS["half_grasp"]  # the pen goes back to its seat


def test_tool_pose_points_into_the_dock():
    D = dock_pose(0.2, 0.1)
    T = tc.tool_pose_at_dock(D)
    np.testing.assert_allclose(T[:3, 2], -D[:3, 2])
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    S = tc.stage_pose(D, 0.12)
    np.testing.assert_allclose(S[:3, 3], D[:3, 3] + 0.12 * D[:3, 2])


def test_waypoints_reachable_gantry():
    g = Gantry()
    wps = tc.toolchange_waypoints(g, dock_pose(0.1, 0.1))
    assert [w[0] for w in wps] == list(tc.STAGES)
    for _, pose, q in wps:
        np.testing.assert_allclose(g.fk(q), pose, atol=1e-9)


def test_unreachable_dock_names_the_stage():
    with pytest.raises(IKError, match="ready"):
        tc.toolchange_waypoints(Gantry(), dock_pose(0.1, 0.1, z=1.0))


@pytest.mark.parametrize("bad", [{"ready": -1.0}, {"approach": 0.5}, {"nonsense": 0.1}])
def test_bad_heights(bad):
    with pytest.raises(ParameterError):
        tc.check_heights(bad)


def test_waypoints_reachable_dual_ur5e_docks():
    import tspbot.cell as cell_mod
    import tspbot.robot as robot_mod
    cell = cell_mod.load_cell("dual-ur5e")
    g = cell.dock_geometry
    heights = {"ready": g.ready_m, "approach": g.approach_m, "half_grasp": g.half_grasp_m,
               "vertical_lift": g.vertical_lift_m, "full_grasp": g.full_grasp_m}
    assert cell.docks
    for dock in cell.docks:
        spec = cell.robot(dock.arm)
        robot = robot_mod.load(spec.model, tcp=spec.tcp_m)
        D = np.linalg.inv(spec.base) @ dock.pose
        for stage, pose, q in tc.toolchange_waypoints(robot, D, heights=heights):
            T = robot.fk(q)
            assert np.linalg.norm(T[:3, 3] - pose[:3, 3]) < 1e-6, (dock.pen, stage)
            assert np.abs(T[:3, :3] - pose[:3, :3]).max() < 1e-6, (dock.pen, stage)
            assert np.all(q >= robot.lower)
            assert np.all(q <= robot.upper)
