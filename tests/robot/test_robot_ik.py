"""Inverse kinematics: FK(IK(pose)) = pose, limits, all UR branches, the iiwa arm angle."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot import robot
from tspbot.errors import ParameterError
from tspbot.robot import _kin, _reference

UR = robot.load("ur5e")
IIWA = robot.load("iiwa7")


def _pose_err(model: robot.RobotModel, q: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    T = model.fk(q)
    return float(np.abs(T[..., :3, 3] - pose[:3, 3]).max()), float(np.abs(T[..., :3, :3] - pose[:3, :3]).max())


def _q_from_unit(model: robot.RobotModel, u: list[float]) -> np.ndarray:
    # stay a little inside the limits so that the generating configuration itself is a valid solution
    lo, hi = model.lower * 0.95, model.upper * 0.95
    return lo + (hi - lo) * np.asarray(u)


unit6 = st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6)
unit7 = st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7)


@settings(max_examples=60, deadline=None)
@given(unit6)
def test_ur_ik_roundtrip_and_limits(u: list[float]) -> None:
    q = _q_from_unit(UR, u)
    pose = UR.fk(q)
    sols = UR.ik(pose, seed=q)
    assert len(sols) >= 1
    for s in sols:
        pe, re = _pose_err(UR, s, pose)
        assert pe <= 1e-9
        assert re <= 1e-9
        assert np.all(s >= UR.lower)
        assert np.all(s <= UR.upper)
    # the seed is one of the solutions, so it comes first (away from singular poses)
    if abs(np.sin(q[4])) > 1e-3 and abs(np.sin(q[2])) > 1e-3:
        np.testing.assert_allclose(sols[0], q, atol=1e-7)


def test_ur_all_eight_branches_generic_pose() -> None:
    q = np.array([0.3, -1.1, 1.4, -1.9, 1.2, 0.4])
    pose = UR.fk(q)
    sols = UR.ik(pose)
    assert sols.shape == (8, 6)
    # 8 distinct configurations (compare angles modulo 2 pi)
    d = np.abs(((sols[:, None] - sols[None]) + np.pi) % (2 * np.pi) - np.pi).max(axis=2)
    assert np.all(d[~np.eye(8, dtype=bool)] > 1e-3)
    for s in sols:
        pe, re = _pose_err(UR, s, pose)
        assert pe <= 1e-9
        assert re <= 1e-9


def test_ur_wrapping_follows_seed() -> None:
    q = np.array([0.3, -1.1, 1.4, -1.9, 1.2, 0.4])
    seed = q + np.array([-2 * np.pi, 0, 0, 2 * np.pi, -2 * np.pi, -2 * np.pi])
    sols = UR.ik(UR.fk(q), seed=seed)
    np.testing.assert_allclose(sols[0], seed, atol=1e-9)


def test_ur_kernel_matches_numpy_reference() -> None:
    rng = np.random.default_rng(11)
    q = rng.uniform(-np.pi, np.pi, size=(300, 6))
    F = _kin.dh_fk_batch(q, UR.dh_a, UR.dh_d, UR.dh_alpha)
    for br in range(8):
        got, ok = _kin.ur_branch_batch(F, br, 0.0, UR.dh_a, UR.dh_d, UR.dh_alpha, False)
        ref, ok_ref = _reference.ur_branch(F, br, UR.dh_a, UR.dh_d)
        assert np.array_equal(ok, ok_ref)
        diff = np.abs((got[ok] - ref[ok] + np.pi) % (2 * np.pi) - np.pi)
        assert diff.max() < 1e-6


@settings(max_examples=60, deadline=None)
@given(unit7)
def test_iiwa_ik_roundtrip_and_limits(u: list[float]) -> None:
    q = _q_from_unit(IIWA, u)
    pose = IIWA.fk(q)
    sols = IIWA.ik(pose, seed=q)
    assert len(sols) >= 1
    for s in sols:
        pe, re = _pose_err(IIWA, s, pose)
        assert pe <= 1e-9
        assert re <= 1e-9
        assert np.all(s >= IIWA.lower)
        assert np.all(s <= IIWA.upper)
    # the seed's own arm angle and branch reproduce it
    if min(abs(q[1]), abs(q[3]), abs(q[5])) > 1e-3:
        np.testing.assert_allclose(sols[0], q, atol=1e-7)


def test_iiwa_kernel_matches_numpy_reference() -> None:
    rng = np.random.default_rng(2)
    M = np.empty((7, 3, 3))
    got = np.empty(7)
    n = 0
    for _ in range(200):
        q = rng.uniform(IIWA.lower, IIWA.upper)
        T = _kin.dh_fk_batch(q[None], IIWA.dh_a, IIWA.dh_d, IIWA.dh_alpha)[0]
        psi = rng.uniform(-np.pi, np.pi)
        br = int(rng.integers(8))
        ref = _reference.iiwa_at_arm_angle(T, psi, br, IIWA.dh_d)
        ok, q4 = _kin.iiwa_setup_sign(T, IIWA.dh_d, 1.0 - 2.0 * ((br >> 1) & 1), M)
        assert ok == (ref is not None)
        _kin.iiwa_psi(M, q4, psi, 1.0 - 2.0 * ((br >> 2) & 1), 1.0 - 2.0 * (br & 1), got)
        np.testing.assert_allclose(got, ref, atol=1e-9)
        # every arm angle reproduces the pose (the null-space motion keeps the flange fixed)
        Tq = _kin.dh_fk_batch(got[None], IIWA.dh_a, IIWA.dh_d, IIWA.dh_alpha)[0]
        np.testing.assert_allclose(Tq, T, atol=1e-12)
        # and the arm angle of the result is psi
        assert abs(np.angle(np.exp(1j * (_kin.iiwa_arm_angle(got, IIWA.dh_d) - psi)))) < 1e-9
        n += 1
    assert n == 200


def test_iiwa_without_seed_keeps_margins() -> None:
    q = np.radians([10.0, 50.0, -5.0, -80.0, 10.0, 60.0, 20.0])
    pose = IIWA.fk(q)
    sols = IIWA.ik(pose)
    assert 1 <= len(sols) <= 8
    best = sols[0]
    m = IIWA.margins(best)
    assert m["wrist"] > IIWA.singularity_margin
    assert m["limits"] > 0.0
    pe, re = _pose_err(IIWA, best, pose)
    assert pe <= 1e-9
    assert re <= 1e-9


@pytest.mark.parametrize("model", [UR, IIWA], ids=["ur5e", "iiwa7"])
def test_free_yaw_rotates_only_about_the_pen(model: robot.RobotModel) -> None:
    rng = np.random.default_rng(4)
    q = rng.uniform(model.lower * 0.5, model.upper * 0.5)
    pose = model.fk(q)
    seed = q.copy()
    seed[-1] = 0.3
    sols = model.ik(pose, seed=seed, free_yaw=True)
    assert len(sols) >= 1
    for s in sols:
        assert s[-1] == pytest.approx(0.3)
        T = model.fk(s)
        np.testing.assert_allclose(T[:3, 3], pose[:3, 3], atol=1e-9)
        np.testing.assert_allclose(T[:3, 2], pose[:3, 2], atol=1e-9)  # same pen axis


def test_unreachable_pose_gives_no_solution() -> None:
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 0.0, 0.3]
    assert UR.ik(pose).shape == (0, 6)
    assert IIWA.ik(pose).shape == (0, 7)


def test_ik_rejects_bad_input() -> None:
    with pytest.raises(ParameterError):
        UR.ik(np.eye(3))
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ParameterError):
        UR.ik(bad)
    with pytest.raises(ParameterError):
        UR.ik(np.eye(4), seed=np.zeros(5))
    tool = np.eye(4)
    tool[:3, 3] = [0.02, 0.0, 0.2]
    with pytest.raises(ParameterError, match="free_yaw"):
        robot.load("ur5e", tcp=tool).ik(np.eye(4), free_yaw=True)


def test_ur_polish_removes_twist_rounding() -> None:
    # the closed form assumes exact pi/2 twists; the official ones are rounded (1.570796327), which
    # alone leaves ~1e-10 errors; the Gauss-Newton polish brings them to rounding level
    rng = np.random.default_rng(8)
    q = rng.uniform(-np.pi, np.pi, size=(200, 6))
    q = q[(np.abs(np.sin(q[:, 4])) > 0.1) & (np.abs(np.sin(q[:, 2])) > 0.1)]
    F = _kin.dh_fk_batch(q, UR.dh_a, UR.dh_d, UR.dh_alpha)
    raw_err, pol_err = 0.0, 0.0
    for br in range(8):
        raw, ok = _kin.ur_branch_batch(F, br, 0.0, UR.dh_a, UR.dh_d, UR.dh_alpha, False)
        pol, ok2 = _kin.ur_branch_batch(F, br, 0.0, UR.dh_a, UR.dh_d, UR.dh_alpha, True)
        assert np.array_equal(ok, ok2)
        raw_err = max(raw_err, np.abs(_kin.dh_fk_batch(raw[ok], UR.dh_a, UR.dh_d, UR.dh_alpha) - F[ok]).max())
        pol_err = max(pol_err, np.abs(_kin.dh_fk_batch(pol[ok], UR.dh_a, UR.dh_d, UR.dh_alpha) - F[ok]).max())
    assert raw_err > 1e-11  # the rounding is real ...
    assert pol_err < 1e-13  # ... and removed
