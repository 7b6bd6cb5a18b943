"""Path-wise IK on drawing paths: one branch, small joint steps, exact poses, refusals that say where."""

from __future__ import annotations

import numpy as np
import pytest
from _robot_paths import (
    bezier_strokes,
    canvas_poses,
    iiwa_table_canvas,
    iiwa_wall_canvas,
    ur_table_canvas,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot import robot
from tspbot.errors import IKError, ParameterError


def _check_refusal(exc: IKError, P: np.ndarray) -> None:
    """A path the arm cannot follow is refused at a named pose, with that pose's position."""
    assert 0 <= exc.index < len(P)
    assert f"pose {exc.index} " in str(exc)
    np.testing.assert_allclose(exc.position, P[exc.index, :3, 3])


def _check_result(model: robot.RobotModel, P: np.ndarray, res: robot.FollowResult, max_step: float) -> None:
    q, yaw = res.q, res.yaw
    assert q.shape == (len(P), model.dof)
    assert yaw.shape == (len(P),)
    assert np.all(q >= model.lower)
    assert np.all(q <= model.upper)
    # the arm reaches each pose turned about its own pen axis by yaw
    T = model.fk(q)
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.zeros((len(P), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    np.testing.assert_allclose(T[:, :3, 3], P[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(T[:, :3, :3], P[:, :3, :3] @ Rz, atol=1e-9)
    steps = np.abs(np.diff(q, axis=0))
    assert steps.max() <= max_step
    assert np.abs(np.diff(yaw)).max() < 0.05  # smooth pen yaw
    assert res.stats["branch_flips"] == 0
    assert res.stats["max_joint_step"] == pytest.approx(steps.max())


def _branch_of(model: robot.RobotModel, q: np.ndarray) -> np.ndarray:
    """Per-pose branch signature (independent of the solver's bookkeeping)."""
    if model.name == "ur5e":
        # elbow sign, wrist sign, shoulder side (sign of the wrist centre's offset from the pan axis plane)
        return np.stack([np.sign(np.sin(q[:, 2])), np.sign(np.sin(q[:, 4]))], axis=1)
    return np.sign(q[:, [1, 3, 5]])


def test_ur5e_follows_table_drawing(ur5e: robot.RobotModel, drawing_xy: np.ndarray) -> None:
    P = canvas_poses(ur_table_canvas(), drawing_xy)
    res = ur5e.follow(P)
    _check_result(ur5e, P, res, max_step=0.02)
    sig = _branch_of(ur5e, res.q)
    assert np.all(sig == sig[0])
    assert res.stats["min_singularity_margin"] > ur5e.singularity_margin
    # free yaw holds wrist 3 still
    assert np.ptp(res.q[:, 5]) == 0.0


def test_ur5e_follow_starts_at_q0(ur5e: robot.RobotModel, drawing_xy: np.ndarray) -> None:
    P = canvas_poses(ur_table_canvas(), drawing_xy[:300])
    first = ur5e.follow(P)
    # a q0 of another branch (elbow mirrored) and wrapped by -2 pi on the pan joint is kept
    sols = ur5e.ik(P[0], seed=first.q[0])
    other = sols[1] - np.array([2 * np.pi, 0, 0, 0, 0, 0]) * (sols[1][0] > 0)
    res = ur5e.follow(P, other, free_yaw=False)
    np.testing.assert_allclose(res.q[0], other, atol=1e-7)
    assert res.branch != first.branch
    assert np.abs(res.yaw).max() == 0.0
    _check_result(ur5e, P, res, max_step=0.05)


@pytest.mark.parametrize("canvas", [iiwa_table_canvas, iiwa_wall_canvas], ids=["table", "wall"])
def test_iiwa_follows_drawing(iiwa7: robot.RobotModel, drawing_xy: np.ndarray, canvas) -> None:
    P = canvas_poses(canvas(), drawing_xy)
    res = iiwa7.follow(P)
    _check_result(iiwa7, P, res, max_step=0.05)
    sig = _branch_of(iiwa7, res.q)
    assert np.all(sig == sig[0])
    assert res.stats["min_singularity_margin"] >= iiwa7.singularity_margin
    assert np.abs(res.q[:, 5]).min() >= iiwa7.singularity_margin
    assert np.abs(np.diff(res.arm_angle)).max() <= 0.05 + 1e-12
    assert np.all(res.q[:, 6] == 0.0)  # A7 held, the pen's yaw absorbs it


def test_iiwa_fixed_yaw_respects_a7(iiwa7: robot.RobotModel, drawing_xy: np.ndarray) -> None:
    P = canvas_poses(iiwa_table_canvas(), drawing_xy[:500])
    try:
        res = iiwa7.follow(P, free_yaw=False)
    except IKError as exc:  # a fixed yaw may be impossible; then it must say where
        _check_refusal(exc, P)
        return
    assert np.all(res.yaw == 0.0)
    _check_result(iiwa7, P, res, max_step=0.05)


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_unreachable_pose_is_named(name: str, drawing_xy: np.ndarray) -> None:
    model = robot.load(name)
    canvas = ur_table_canvas() if name == "ur5e" else iiwa_table_canvas()
    P = canvas_poses(canvas, drawing_xy[:200])
    P[137, :3, 3] += [1.5, 0.0, 0.0]
    with pytest.raises(IKError, match=r"pose 137 ") as info:
        model.follow(P)
    assert info.value.index == 137
    np.testing.assert_allclose(info.value.position, P[137, :3, 3])


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_jump_is_refused(name: str, drawing_xy: np.ndarray) -> None:
    model = robot.load(name)
    canvas = ur_table_canvas() if name == "ur5e" else iiwa_table_canvas()
    P = canvas_poses(canvas, drawing_xy[:200])
    # the second half turns the pen upside down about the canvas x axis: no small step reaches it
    flip = np.diag([1.0, -1.0, -1.0])
    P2 = P.copy()
    P2[100:, :3, :3] = P[100:, :3, :3] @ flip
    with pytest.raises(IKError) as info:
        model.follow(P2, max_step=0.2)
    assert 0 <= info.value.index <= 100
    assert f"pose {info.value.index} " in str(info.value)


def test_ur5e_wrist_singularity_is_refused(ur5e: robot.RobotModel) -> None:
    # a short line through a q5 = 0 pose, on the branch of that configuration (given as q0)
    q = np.array([0.4, -1.3, 1.6, -1.0, 0.0, 0.3])
    base = ur5e.fk(q)
    P = np.tile(base, (50, 1, 1))
    P[:, 2, 3] += np.linspace(-0.02, 0.02, 50)
    q0 = ur5e.ik(P[0], seed=q)[0]
    with pytest.raises(IKError, match="singularity"):
        ur5e.follow(P, q0)
    # without q0 the other shoulder side, where the wrist is not singular, is chosen
    res = ur5e.follow(P)
    assert res.stats["min_singularity_margin"] > 0.1


def test_reachable_matches_ik(ur5e: robot.RobotModel, iiwa7: robot.RobotModel) -> None:
    rng = np.random.default_rng(0)
    for model in (ur5e, iiwa7):
        pts = rng.uniform([-1.0, -1.0, -0.3], [1.0, 1.0, 1.0], size=(120, 3))
        P = np.tile(np.diag([1.0, -1.0, -1.0, 1.0]), (len(pts), 1, 1))
        P[:, :3, 3] = pts
        r = model.reachable(P, singularity_margin=0.0)
        n_ik = np.array([len(model.ik(p, free_yaw=True)) > 0 for p in P])
        assert r.shape == (120,)
        # the grid-based check may miss a thin arm-angle interval, never invent one
        assert np.all(n_ik[r])
        assert r.sum() >= 0.9 * n_ik.sum()
        assert 0 < r.sum() < len(r)


def test_reachable_ur_canvas_map(ur5e: robot.RobotModel) -> None:
    # 1 cm map of the table around the UR5e: ring-shaped reach
    xs = np.arange(-0.9, 0.905, 0.01)
    X, Y = np.meshgrid(xs, xs)
    P = np.tile(np.diag([1.0, -1.0, -1.0, 1.0]), (X.size, 1, 1))
    P[:, 0, 3], P[:, 1, 3] = X.ravel(), Y.ravel()
    r = ur5e.reachable(P).reshape(X.shape)
    rad = np.hypot(X, Y)
    assert r[(rad > 0.3) & (rad < 0.6)].all()
    assert not r[rad > 0.95].any()


def test_follow_rejects_bad_parameters(ur5e: robot.RobotModel) -> None:
    P = np.tile(np.eye(4), (3, 1, 1))
    with pytest.raises(ParameterError):
        ur5e.follow(P, max_step=0.0)
    with pytest.raises(ParameterError):
        ur5e.follow(P[0])
    with pytest.raises(ParameterError):
        ur5e.follow(P, q0=np.zeros(7))


def test_iiwa_tracker_matches_numpy_reference(iiwa7: robot.RobotModel, drawing_xy: np.ndarray) -> None:
    from tspbot.robot import _follow, _kin, _reference

    # the wall canvas makes the arm angle move (the penalty bands are entered)
    P = canvas_poses(iiwa_wall_canvas(), drawing_xy[:400])
    F = iiwa7._flange_targets(P)
    res = iiwa7.follow(P)
    assert np.ptp(res.arm_angle) > 0.0
    psi0 = float(res.arm_angle[0])
    q, psi, yaw, fail, code = _kin.iiwa_follow(
        F, iiwa7.dh_d, iiwa7.lower, iiwa7.upper, res.branch, psi0, 0.0, True, iiwa7.limit_comfort,
        iiwa7.singularity_comfort, iiwa7.singularity_margin, _follow._WINDOW, _follow._W_PSI, 0.25, False)
    assert fail == -1
    assert code == 0
    rq, rpsi, ryaw = _reference.iiwa_track(
        F, iiwa7.dh_d, iiwa7.lower, iiwa7.upper, res.branch, psi0, 0.0, comfort=iiwa7.limit_comfort,
        sing_comfort=iiwa7.singularity_comfort, hard_sing=iiwa7.singularity_margin,
        window=_follow._WINDOW, w_psi=_follow._W_PSI)
    np.testing.assert_allclose(psi, rpsi, atol=1e-7)
    np.testing.assert_allclose(q, rq, atol=1e-6)
    np.testing.assert_allclose(yaw, ryaw, atol=1e-6)


def test_single_pose_path(ur5e: robot.RobotModel, iiwa7: robot.RobotModel) -> None:
    for model, canvas in ((ur5e, ur_table_canvas()), (iiwa7, iiwa_table_canvas())):
        P = canvas_poses(canvas, np.array([[0.1, 0.1]]))
        res = model.follow(P)
        assert res.q.shape == (1, model.dof)
        assert res.stats["max_joint_step"] == 0.0
        np.testing.assert_allclose(model.fk(res.q[0])[:3, 3], P[0, :3, 3], atol=1e-9)


@settings(max_examples=15, deadline=None)
@given(
    name=st.sampled_from(["ur5e", "iiwa7"]),
    radius=st.floats(0.25, 0.85),
    bearing=st.floats(-np.pi, np.pi),
    height=st.floats(-0.2, 0.4),
    spin=st.floats(-np.pi, np.pi),
)
def test_follow_succeeds_or_says_where(name: str, radius: float, bearing: float, height: float,
                                       spin: float) -> None:
    model = robot.load(name)
    xy = _PROP_XY
    C = np.eye(4)
    c, s = np.cos(spin), np.sin(spin)
    C[:3, 0], C[:3, 1] = [c, s, 0.0], [-s, c, 0.0]
    C[:3, 3] = [radius * np.cos(bearing), radius * np.sin(bearing), height]
    P = canvas_poses(C, xy)
    try:
        res = model.follow(P)
    except IKError as exc:
        _check_refusal(exc, P)
        return
    _check_result(model, P, res, max_step=0.25)
    assert res.stats["min_singularity_margin"] >= model.singularity_margin


_PROP_XY = bezier_strokes(3, rng=3, width=0.12, height=0.10)[:250]


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_follow_from_q0_starts_exactly_at_q0(name: str, drawing_xy: np.ndarray) -> None:
    # a path continuing from a configuration must start there (no jump from q0 to the first sample),
    # even when q0 sits inside the iiwa's comfort band near a limit
    model = robot.load(name)
    canvas = ur_table_canvas() if name == "ur5e" else iiwa_wall_canvas()
    P = canvas_poses(canvas, drawing_xy[:300])
    first = model.follow(P)
    q0 = np.array(first.q[0])
    if name == "iiwa7":
        sols = model.ik(P[0] @ _rz(first.yaw[0]), seed=q0)
        # move q0 along its self-motion towards A1's limit band by re-solving at another arm angle
        from tspbot.robot import _kin

        F = model._flange_targets((P[0] @ _rz(first.yaw[0]))[None])[0]
        M = np.empty((7, 3, 3))
        ok, q4 = _kin.iiwa_setup_sign(F, model.dh_d, np.sign(q0[3]), M)
        assert ok
        assert len(sols)
        best = None
        for psi in np.linspace(-np.pi, np.pi, 721):
            q = np.empty(7)
            _kin.iiwa_psi(M, q4, psi, np.sign(q0[1]), np.sign(q0[5]), q)
            pen = _kin.iiwa_cost(q, model.lower, model.upper, model.limit_comfort, model.singularity_comfort,
                                 model.singularity_margin, True)
            if np.isfinite(pen) and pen > 0.05 and (best is None or pen > best[0]):
                best = (pen, q.copy())
        assert best is not None
        q0 = best[1]
        q0[6] = 0.0
    res = model.follow(P, q0)
    np.testing.assert_allclose(res.q[0], q0, atol=1e-9)
    _check_result(model, P, res, max_step=0.05)


def _rz(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    R = np.eye(4)
    R[:2, :2] = [[c, -s], [s, c]]
    return R
