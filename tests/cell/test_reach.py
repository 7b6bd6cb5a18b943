from __future__ import annotations

import numpy as np
import pytest

from tspbot.cell import (
    canvas_poses,
    describe_cell,
    drawable_canvas,
    largest_canvas,
    load_cell,
    reachability_map,
    reachability_map_3d,
    reachable_by_ik,
)
from tspbot.cell.reach import get_robot
from tspbot.geometry import inv_pose



@pytest.fixture(scope="module")
def dual():
    return load_cell("dual-ur5e")


@pytest.fixture(scope="module")
def dual_map(dual):
    return reachability_map(dual, resolution_m=0.02)


def _fk_matches(robot, pose, sols) -> bool:
    """FK of an IK solution gives the pose (position and pen axis; the yaw about the pen is free)."""
    t = robot.fk(sols[0])
    return (np.linalg.norm(t[:3, 3] - pose[:3, 3]) < 1e-5
            and np.arccos(np.clip(t[:3, 2] @ pose[:3, 2], -1, 1)) < 1e-4)


def test_map_agrees_with_ik(dual, dual_map):
    rng = np.random.default_rng(0)
    centres = dual_map.centres_mm().reshape(-1, 2)
    for arm in ("left", "right"):
        spec = dual.robot(arm)
        rob = get_robot(spec.model, spec.tcp_m)
        mask = dual_map.masks[arm].ravel()
        assert 0 < mask.sum() < mask.size
        idx = rng.choice(mask.size, 60, replace=False)
        poses = canvas_poses(inv_pose(spec.base) @ dual.canvas.pose, centres[idx])
        # Pen perpendicular to the canvas: tool z = -normal.
        np.testing.assert_allclose(poses[:, :3, 2] @ (inv_pose(spec.base)[:3, :3] @ dual.canvas.normal),
                                   -1.0, atol=1e-12)
        np.testing.assert_array_equal(reachable_by_ik(rob, poses), mask[idx])
        for k, p in zip(idx, poses, strict=True):
            if mask[k]:
                assert _fk_matches(rob, p, rob.ik(p, free_yaw=True))


def test_dual_intersection_smaller_than_each(dual, dual_map):
    both = dual_map.mask
    for arm in ("left", "right"):
        m = dual_map.masks[arm]
        assert both.sum() < m.sum()
        assert not (both & ~m).any()
    assert dual_map.union.sum() > max(m.sum() for m in dual_map.masks.values())
    shared = drawable_canvas(dual, mode="shared", reach=dual_map)["rect"]
    split = drawable_canvas(dual, mode="split", reach=dual_map)["rect"]
    for a in ("left", "right"):
        own = largest_canvas(dual_map.masks[a], margin_mm=dual.canvas.margin_mm,
                             resolution_mm=dual_map.resolution_mm, origin_mm=dual_map.origin_mm)
        assert shared.area_mm2 <= own.area_mm2
    assert split.area_mm2 > shared.area_mm2 > 0
    # The arms stand symmetrically, so their maps mirror each other about the canvas centre.
    np.testing.assert_array_equal(dual_map.masks["left"], dual_map.masks["right"][:, ::-1])


def test_image_and_3d(dual, dual_map):
    r = largest_canvas(dual_map)
    img = dual_map.to_image(rect=r, scale=2)
    assert img.dtype == np.uint8
    assert img.shape == (dual_map.shape[0] * 2, dual_map.shape[1] * 2, 3)
    both = np.repeat(np.repeat(dual_map.mask, 2, 0), 2, 1)
    inner = img[2:-2, 2:-2][both[2:-2, 2:-2]]
    assert ((inner == [220, 40, 40]).all(axis=1) | (inner == 0).all(axis=1)).all()
    m3 = reachability_map_3d(dual, resolution_m=0.1, heights_m=(0.0, 0.2))
    assert m3.points.shape[0] == 2
    assert m3.reachable["left"].shape == m3.points.shape[:3]
    # Level 0 lies on the canvas plane.
    np.testing.assert_allclose(m3.points[0, ..., 2], dual.canvas.pose[2, 3], atol=1e-12)
    assert m3.reachable["left"].any()


def test_iiwa_wall_map():
    cell = load_cell("mobile-iiwa")
    rm = reachability_map(cell, resolution_m=0.04)
    m = rm.masks["arm"]
    assert 0 < m.sum() < m.size
    # The iiwa cannot reach the wall right in front of its shoulder (minimum reach ~0.42 m).
    sh = inv_pose(cell.canvas.pose) @ cell.robots[0].base
    cx, cy = sh[0, 3] * 1e3, (sh[1, 3] - 0.34) * 1e3  # shoulder 0.34 m above the base, canvas y down
    assert not rm.lookup(np.array([[cx, cy]]))[0]


def test_cell_margins_shrink_the_map():
    import dataclasses

    cell = load_cell("mobile-iiwa")
    loose = reachability_map(cell, resolution_m=0.05)
    strict = reachability_map(dataclasses.replace(
        cell, reach_options={"limit_margin": 0.3, "singularity_margin": 0.3}), resolution_m=0.05)
    a, b = loose.masks["arm"], strict.masks["arm"]
    assert not (b & ~a).any()
    assert b.sum() < a.sum()


def test_describe_and_plane_false(dual):
    text = describe_cell(dual, resolution_m=0.04)
    assert "drawable canvas (shared)" in text
    assert "drawable canvas (split)" in text
    assert "m^2" in text
    m3 = reachability_map(dual, "left", plane=False, resolution_m=0.1)
    assert set(m3.reachable) == {"left"}
    assert m3.points.ndim == 4
