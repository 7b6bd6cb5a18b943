"""Forward kinematics against the official URDFs, read by an independent reader (yourdfpy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tspbot import robot
from tspbot.errors import ParameterError
from tspbot.robot import _kin, _reference

yourdfpy = pytest.importorskip("yourdfpy")

URDFS = {
    "ur5e": ("ur5e/ur5e.urdf", "base_link", "tool0"),
    "iiwa7": ("iiwa7/iiwa7.urdf", "lbr_link_0", "lbr_link_ee"),
}


def _random_q(model: robot.RobotModel, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(model.lower, model.upper, size=(n, model.dof))


def _urdf_check(model: robot.RobotModel, urdf_path: Path, base: str, tip: str) -> None:
    u = yourdfpy.URDF.load(str(urdf_path), load_meshes=False, build_collision_scene_graph=False)
    assert list(u.actuated_joint_names) == list(model.joint_names)
    q = _random_q(model, 60, seed=3)
    T = model.fk_flange(q)
    links = model.fk_links(q)
    for i in range(len(q)):
        u.update_cfg(q[i])
        ref = u.get_transform(tip, base)
        np.testing.assert_allclose(T[i], ref, rtol=0, atol=1e-9)
        for k, name in enumerate(model.link_names):
            np.testing.assert_allclose(links[i, k], u.get_transform(name, base), rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_fk_equals_official_urdf(name: str, shared: Path) -> None:
    rel, base, tip = URDFS[name]
    _urdf_check(robot.load(name), shared / "data" / "robots" / rel, base, tip)


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_fk_equals_packaged_urdf(name: str) -> None:
    model = robot.load(name)
    _, base, tip = URDFS[name]
    _urdf_check(model, model.urdf_path, base, tip)


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_compiled_fk_matches_numpy_reference(name: str) -> None:
    model = robot.load(name)
    q = _random_q(model, 200, seed=5)
    got = _kin.dh_fk_batch(q, model.dh_a, model.dh_d, model.dh_alpha)
    ref = _reference.dh_fk(q, model.dh_a, model.dh_d, model.dh_alpha)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)


def test_fk_shapes_and_tcp() -> None:
    ur = robot.load("ur5e", tcp=0.25)
    q = _random_q(ur, 12, seed=1).reshape(3, 4, 6)
    T = ur.fk(q)
    assert T.shape == (3, 4, 4, 4)
    F = ur.fk_flange(q)
    # the pen tip lies 0.25 m along the flange z axis
    np.testing.assert_allclose(T[..., :3, 3], F[..., :3, 3] + 0.25 * F[..., :3, 2], atol=1e-15)
    assert ur.fk_links(q).shape == (3, 4, 7, 4, 4)
    tool = np.eye(4)
    tool[:3, 3] = [0.01, 0.0, 0.2]
    assert not robot.load("ur5e", tcp=tool).tcp_is_axial


def test_controller_base_frame() -> None:
    ur = robot.load("ur5e")
    C = ur.controller_base_T_base_link
    np.testing.assert_allclose(C, np.diag([-1.0, -1.0, 1.0, 1.0]), atol=1e-15)
    np.testing.assert_allclose(robot.load("iiwa7").controller_base_T_base_link, np.eye(4), atol=0)


def test_limits_and_defaults() -> None:
    ur = robot.load("ur5e")
    iw = robot.load("iiwa7", accel_limits=4.0)
    assert ur.dof == 6
    assert iw.dof == 7
    np.testing.assert_allclose(np.degrees(ur.upper), [360, 360, 180, 360, 360, 360])
    np.testing.assert_allclose(np.degrees(iw.upper), [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(np.degrees(iw.vmax), [98, 98, 100, 130, 140, 180, 180])
    np.testing.assert_allclose(ur.amax, 5.0)
    np.testing.assert_allclose(iw.amax, 4.0)
    np.testing.assert_allclose(robot.load("iiwa7").amax, 10.0)
    assert np.all(ur.lower == -ur.upper)


@pytest.mark.parametrize(
    "kwargs",
    [{"tcp": -0.1}, {"tcp": np.ones((4, 4))}, {"accel_limits": 0.0}, {"accel_limits": [1.0, 2.0]}],
)
def test_bad_parameters(kwargs: dict) -> None:
    with pytest.raises(ParameterError):
        robot.load("ur5e", **kwargs)


def test_unknown_robot() -> None:
    with pytest.raises(ParameterError, match="ur5e"):
        robot.load("puma560")


def test_bad_joint_shape() -> None:
    with pytest.raises(ParameterError):
        robot.load("ur5e").fk(np.zeros(7))
