"""Path-wise IK: one consistent branch along a pose sequence, continuous joints, no silent flips."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._threads import for_row_blocks
from ..errors import IKError, ParameterError
from . import _kin

if TYPE_CHECKING:  # the model calls follow(); follow only reads the model it is given
    from ._model import RobotModel

_TWO_PI = 2.0 * np.pi
_N_PROBE = 256  # poses sampled along the path to rank branches before following it
_TOL_POS = 1e-7  # m; the closed forms reach ~1e-15, this only catches numerical breakdown
_TOL_ROT = 1e-7  # rad


@dataclass(frozen=True)
class FollowResult:
    """Path-wise IK result.

    Attributes
    ----------
    q : ndarray, shape (N, dof)
        Joint angles (rad), continuous along the path, within the joint limits.
    yaw : ndarray, shape (N,)
        Rotation (rad) about the tool z axis applied to each pose: the arm reaches
        ``poses[i] @ Rz(yaw[i])`` (all zero with ``free_yaw=False``); continuous.
    branch : int
        IK branch used for the whole path (see :meth:`RobotModel.ik`).
    arm_angle : ndarray, shape (N,) or None
        iiwa only: the elbow (arm) angle psi (rad) chosen per pose.
    stats : dict
        ``max_joint_step`` (rad), ``max_joint_step_per_joint`` (list, rad), ``branch_flips`` (always 0:
        a flip raises instead), ``min_singularity_margin`` (rad; UR: wrist |q5| from 0/pi, iiwa: |A6|),
        ``min_elbow_margin`` / ``min_shoulder_margin`` (rad; UR shoulder: metres), ``min_limit_margin``
        (rad, the free A7 / wrist_3 excluded under free yaw), ``limit_margin_per_joint`` (list, rad),
        ``max_yaw_step`` (rad), ``max_position_error_m``, ``max_rotation_error_rad``,
        ``seconds``, ``cpu_seconds``, ``n_poses``.
    """

    q: np.ndarray
    yaw: np.ndarray
    branch: int
    arm_angle: np.ndarray | None
    stats: dict[str, Any] = field(default_factory=dict)


def _ik_error(model: RobotModel, poses: np.ndarray, i: int, why: str) -> IKError:
    p = poses[i, :3, 3]
    err = IKError(
        f"{model.name}: pose {i} of {len(poses)} at ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m "
        f"({model.base_link} frame) cannot be followed: {why}"
    )
    err.index = int(i)  # type: ignore[attr-defined]
    err.position = p.copy()  # type: ignore[attr-defined]
    return err


def _probe_indices(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, _N_PROBE)).round().astype(np.int64))


def follow(
    model: RobotModel,
    poses: Any,
    q0: Any = None,
    *,
    free_yaw: bool = True,
    max_step: float = 0.25,
) -> FollowResult:
    """Continuous path-wise IK along pen-tip poses.

    Parameters
    ----------
    model : RobotModel
    poses : array_like, shape (N, 4, 4)
        Pen-tip poses in the URDF base frame (m), consecutive poses close together (a sampled stroke).
    q0 : array_like, shape (dof,), optional
        Configuration (rad) to start near: it fixes the branch (and for the iiwa the starting arm angle,
        for the +-360 degree UR joints the turn). Without it the branch with the largest singularity
        and limit margins along the path is chosen, and the next one tried if it cannot follow.
    free_yaw : bool
        Turn the pen about its own axis where it helps: the last joint (UR5e wrist 3, iiwa A7) is held
        at ``q0[-1]`` (UR5e without ``q0``: its value at the first pose; iiwa: 0) and ``yaw`` reports
        the rotation used, continuous along the path.
    max_step : float
        Largest joint change (rad) allowed between neighbouring poses.

    Returns
    -------
    FollowResult

    Raises
    ------
    IKError
        A pose is out of reach, or the path cannot be followed without leaving the joint limits,
        coming within ``model.singularity_margin`` of a singularity, or a joint step above
        ``max_step``; the message (and ``err.index``, ``err.position``) says where.
    ParameterError
        Malformed poses, q0 or max_step.
    """

    t0 = time.perf_counter()
    c0 = time.process_time()
    P = model._check_poses(poses)
    if P.ndim != 3 or len(P) == 0:
        raise ParameterError(f"poses must have shape (N, 4, 4) with N >= 1, got {P.shape}")
    s = model._check_seed(q0)
    if not (np.isfinite(max_step) and max_step > 0):
        raise ParameterError(f"max_step must be a positive angle (rad), got {max_step!r}")
    if free_yaw and not model.tcp_is_axial:
        raise ParameterError("free_yaw needs a tool whose z axis is the flange axis; pass free_yaw=False")
    F = model._flange_targets(P)
    if model.name == "ur5e":
        q, yaw, branch, psi = _follow_ur(model, P, F, s, free_yaw, float(max_step))
    else:
        q, yaw, branch, psi = _follow_iiwa(model, P, F, s, free_yaw, float(max_step))
    stats = _stats(model, P, q, yaw, free_yaw)
    if stats["max_position_error_m"] > _TOL_POS or stats["max_rotation_error_rad"] > _TOL_ROT:
        # cannot happen away from exact singularities; never hand out joints that miss the pose
        raise _ik_error(model, P, int(stats.pop("_worst")), "the solution misses the pose by "
                        f"{stats['max_position_error_m']:.2e} m / {stats['max_rotation_error_rad']:.2e} rad "
                        "(numerically singular)")
    stats.pop("_worst")
    stats["seconds"] = time.perf_counter() - t0
    stats["cpu_seconds"] = time.process_time() - c0
    q.setflags(write=False)
    yaw.setflags(write=False)
    return FollowResult(q=q, yaw=yaw, branch=int(branch), arm_angle=psi, stats=stats)


def _stats(model: RobotModel, P: np.ndarray, q: np.ndarray, yaw: np.ndarray, free_yaw: bool) -> dict[str, Any]:
    steps = np.abs(np.diff(q, axis=0)).max(axis=0) if len(q) > 1 else np.zeros(model.dof)
    m = model.margins(q)
    n_lim = model.dof - 1 if free_yaw else model.dof
    lim = np.minimum(q[:, :n_lim] - model.lower[:n_lim], model.upper[:n_lim] - q[:, :n_lim]).min()
    # check against the independent FK (the reached pose is poses[i] @ Rz(yaw[i]))
    T = model.fk(q)
    c, s_ = np.cos(yaw), np.sin(yaw)
    target = P.copy()
    x = P[:, :3, 0].copy()
    y = P[:, :3, 1].copy()
    target[:, :3, 0] = c[:, None] * x + s_[:, None] * y
    target[:, :3, 1] = -s_[:, None] * x + c[:, None] * y
    pos = np.linalg.norm(T[:, :3, 3] - target[:, :3, 3], axis=1)
    pos_err = float(pos.max())
    Rrel = np.swapaxes(target[:, :3, :3], 1, 2) @ T[:, :3, :3]
    cos_a = np.clip((np.trace(Rrel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    # arccos loses precision near 0: use the skew part's norm instead
    sk = np.stack([Rrel[:, 2, 1] - Rrel[:, 1, 2], Rrel[:, 0, 2] - Rrel[:, 2, 0], Rrel[:, 1, 0] - Rrel[:, 0, 1]], 1)
    rot = np.arctan2(0.5 * np.linalg.norm(sk, axis=1), cos_a)
    rot_err = float(rot.max())
    worst = int(np.argmax(np.maximum(pos / _TOL_POS, rot / _TOL_ROT)))
    return {
        "n_poses": len(q),
        "max_joint_step": float(steps.max()),
        "max_joint_step_per_joint": [float(v) for v in steps],
        "branch_flips": 0,
        "min_singularity_margin": float(m["wrist"].min()),
        "min_elbow_margin": float(m["elbow"].min()),
        "min_shoulder_margin": float(m["shoulder"].min()),
        "min_limit_margin": float(lim),
        "limit_margin_per_joint": [float(v) for v in np.minimum(q - model.lower, model.upper - q).min(axis=0)],
        "max_yaw_step": float(np.abs(np.diff(yaw)).max()) if len(yaw) > 1 else 0.0,
        "max_position_error_m": pos_err,
        "max_rotation_error_rad": rot_err,
        "_worst": worst,
    }


# ---------------------------------------------------------------------------------------------- UR5e


def _ur_branch_path(model: RobotModel, P: np.ndarray, F: np.ndarray, br: int, s: np.ndarray | None,
                    free_yaw: bool, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Branch ``br`` for every pose at once, unwrapped and checked; raises IKError where it fails."""
    q6_free = 0.0 if s is None else float(s[5])
    q, ok = np.empty((len(F), 6)), np.zeros(len(F), bool)
    for_row_blocks(lambda lo, hi: _kin.ur_branch_batch_into(F[lo:hi], br, q6_free, model.dh_a, model.dh_d,
                                                            model.dh_alpha, True, q[lo:hi], ok[lo:hi]), len(F))
    if not ok.all():
        i = int(np.argmin(ok))
        raise _ik_error(model, P, i, f"out of reach on branch {br}")
    sing = np.sin(model.singularity_margin)
    bad = (np.abs(np.sin(q[:, 4])) < sing) | (np.abs(np.sin(q[:, 2])) < sing)
    if bad.any():
        i = int(np.argmax(bad))
        which = "wrist (q5 near 0 or 180 deg)" if abs(np.sin(q[i, 4])) < sing else "elbow (arm stretched)"
        raise _ik_error(model, P, i, f"within {np.degrees(model.singularity_margin):.1f} deg of the {which} "
                        f"singularity on branch {br}")
    # continuous angles: atan2 wraps at +-pi, the joints themselves turn +-360 deg
    for j in (0, 1, 3, 5):
        q[:, j] = np.unwrap(q[:, j])
    yaw = np.zeros(len(q))
    if free_yaw:
        target = float(s[5]) if s is not None else float(q[0, 5])
        yaw = target - q[:, 5]
        q[:, 5] = target
    for j in range(6):
        lo, hi = model.lower[j], model.upper[j]
        if s is not None:
            ks = [np.round((s[j] - q[0, j]) / _TWO_PI)]
        else:
            ks = sorted((0.0, -1.0, 1.0, -2.0, 2.0), key=lambda k: abs(np.mean(q[:, j]) + k * _TWO_PI))
        for k in ks:
            v = q[:, j] + k * _TWO_PI
            if v.min() >= lo and v.max() <= hi:
                q[:, j] = v
                break
        else:
            v = q[:, j] + ks[0] * _TWO_PI
            i = int(np.argmax((v < lo) | (v > hi)))
            raise _ik_error(model, P, i, f"joint {model.joint_names[j]} would leave its limits "
                            f"({np.degrees(v[i]):.1f} deg) on branch {br}")
    if len(q) > 1:
        step = np.abs(np.diff(q, axis=0)).max(axis=1)
        if step.max() > max_step:
            i = int(np.argmax(step > max_step)) + 1
            raise _ik_error(model, P, i, f"joint step {step[i - 1]:.3f} rad > max_step {max_step:.3f} on "
                            f"branch {br} (a singularity or a branch change would be needed)")
    return q, yaw


def _follow_ur(model: RobotModel, P: np.ndarray, F: np.ndarray, s: np.ndarray | None, free_yaw: bool,
               max_step: float) -> tuple[np.ndarray, np.ndarray, int, None]:
    if s is not None:
        # the branch of q0: the branch whose solution at the first pose is nearest to q0
        best, br = np.inf, -1
        q = np.empty(6)
        for b in range(8):
            if _kin.ur_branch(F[0], b, float(s[5]), model.dh_a, model.dh_d, q) != 0:
                continue
            dq = (q - s + np.pi) % _TWO_PI - np.pi
            if free_yaw:
                dq[5] = 0.0
            dist = float(np.linalg.norm(dq))
            if dist < best:
                best, br = dist, b
        if br < 0:
            raise _ik_error(model, P, 0, "out of reach")
        q, yaw = _ur_branch_path(model, P, F, br, s, free_yaw, max_step)
        return q, yaw, br, None
    # rank the branches by their worst singularity margin over a sample of the path
    idx = _probe_indices(len(P))
    sub = np.ascontiguousarray(F[idx])
    scores = np.full(8, -np.inf)
    for b in range(8):
        qs, ok = _kin.ur_branch_batch(sub, b, 0.0, model.dh_a, model.dh_d, model.dh_alpha, False)
        if ok.all():
            scores[b] = min(np.abs(np.sin(qs[:, 4])).min(), np.abs(np.sin(qs[:, 2])).min())
    # branches that fail on the probe come last: running them still finds where the path breaks
    order = [int(b) for b in np.argsort(-scores, kind="stable")]
    return _first_success(order, lambda br: (*_ur_branch_path(model, P, F, br, None, free_yaw, max_step), br, None))


def _first_success(order: list[int], run: Any) -> Any:
    """Run branches in order; if all fail, re-raise the error of the one that got furthest along."""
    best: IKError | None = None
    for br in order:
        try:
            return run(br)
        except IKError as exc:
            if best is None or getattr(exc, "index", -1) > getattr(best, "index", -1):
                best = exc
    assert best is not None
    raise best


# ---------------------------------------------------------------------------------------------- iiwa

_WINDOW = 0.05  # largest arm-angle change (rad) per pose
_W_PSI = 200.0  # weight of the arm-angle change against the limit/singularity penalty


def _iiwa_start(model: RobotModel, F0: np.ndarray, br: int, psi_near: float | None, free_yaw: bool,
                n_grid: int = 360) -> tuple[float, float]:
    """Arm angle for the first pose: best margins, or the closest one to ``psi_near`` with no penalty."""
    M = np.empty((7, 3, 3))
    g2 = 1.0 - 2.0 * ((br >> 2) & 1)
    sign4 = 1.0 - 2.0 * ((br >> 1) & 1)
    g6 = 1.0 - 2.0 * (br & 1)
    ok, q4 = _kin.iiwa_setup_sign(F0, model.dh_d, sign4, M)
    if not ok:
        return 0.0, np.inf
    if psi_near is None:
        return _kin.iiwa_best_psi(M, q4, g2, g6, model.lower, model.upper, model.limit_comfort,
                                  model.singularity_comfort, model.singularity_margin, free_yaw, 72)
    q = np.empty(7)
    best, best_psi = np.inf, psi_near
    for k in range(n_grid):
        dpsi = -np.pi + _TWO_PI * k / n_grid
        _kin.iiwa_psi(M, q4, psi_near + dpsi, g2, g6, q)
        c = _kin.iiwa_cost(q, model.lower, model.upper, model.limit_comfort, model.singularity_comfort,
                           model.singularity_margin, free_yaw) + 0.1 * dpsi * dpsi
        if c < best:
            best, best_psi = c, psi_near + dpsi
    return best_psi, best


def _iiwa_run(model: RobotModel, P: np.ndarray, F: np.ndarray, br: int, psi0: float, q7: float,
              free_yaw: bool, max_step: float, hold_first: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, psi, yaw, fail, code = _kin.iiwa_follow(
        F, model.dh_d, model.lower, model.upper, br, psi0, q7, free_yaw, model.limit_comfort,
        model.singularity_comfort, model.singularity_margin, _WINDOW, _W_PSI, max_step, hold_first)
    if fail >= 0:
        why = {
            1: "out of reach",
            2: (f"no elbow angle keeps the joint limits and {np.degrees(model.singularity_margin):.1f} deg "
                f"from the A2/A6 singularities on branch {br}"),
            3: f"a joint step above max_step {max_step:.3f} rad would be needed on branch {br}",
        }[int(code)]
        raise _ik_error(model, P, int(fail), why)
    return q, yaw, psi


def _follow_iiwa(model: RobotModel, P: np.ndarray, F: np.ndarray, s: np.ndarray | None, free_yaw: bool,
                 max_step: float) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    q7 = (float(s[6]) if s is not None else 0.0) if free_yaw else 0.0
    if s is not None:
        br = (4 if s[1] < 0 else 0) + (2 if s[3] < 0 else 0) + (1 if s[5] < 0 else 0)
        psi_near = float(_kin.iiwa_arm_angle(s, model.dh_d))
        # start at q0's own arm angle when it is usable there (a path continuing from q0 starts at q0),
        # else at the nearest arm angle with the best margins
        M = np.empty((7, 3, 3))
        ok, q4 = _kin.iiwa_setup_sign(F[0], model.dh_d, 1.0 - 2.0 * ((br >> 1) & 1), M)
        qs = np.empty(7)
        hold = False
        if ok and np.isfinite(psi_near):
            _kin.iiwa_psi(M, q4, psi_near, 1.0 - 2.0 * ((br >> 2) & 1), 1.0 - 2.0 * (br & 1), qs)
            hold = bool(np.isfinite(_kin.iiwa_cost(qs, model.lower, model.upper, model.limit_comfort,
                                                   model.singularity_comfort, model.singularity_margin,
                                                   free_yaw)))
        if hold:
            psi0 = psi_near
        else:
            psi0, cost = _iiwa_start(model, F[0], br, psi_near if np.isfinite(psi_near) else None, free_yaw)
            if not np.isfinite(cost):
                raise _ik_error(model, P, 0, f"no elbow angle within the limits on the branch of q0 ({br})")
        q, yaw, psi = _iiwa_run(model, P, F, br, psi0, q7, free_yaw, max_step, hold)
        return q, yaw, br, psi
    # rank branches by their worst best-arm-angle penalty over a sample of the path
    idx = _probe_indices(len(P))
    M = np.empty((7, 3, 3))
    scores = np.zeros(8)
    for br in range(8):
        g2 = 1.0 - 2.0 * ((br >> 2) & 1)
        sign4 = 1.0 - 2.0 * ((br >> 1) & 1)
        g6 = 1.0 - 2.0 * (br & 1)
        worst = 0.0
        for i in idx:
            ok, q4 = _kin.iiwa_setup_sign(F[i], model.dh_d, sign4, M)
            if not ok:
                worst = np.inf
                break
            _, c = _kin.iiwa_best_psi(M, q4, g2, g6, model.lower, model.upper, model.limit_comfort,
                                      model.singularity_comfort, model.singularity_margin, free_yaw, 36)
            worst = max(worst, c)
            if not np.isfinite(worst):
                break
        scores[br] = worst
    order = [int(b) for b in np.argsort(scores, kind="stable")]

    def run(br: int) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
        psi0, cost = _iiwa_start(model, F[0], br, None, free_yaw)
        if not np.isfinite(cost):
            raise _ik_error(model, P, 0, f"no elbow angle reaches the first pose within the limits and "
                            f"singularity margins on branch {br}")
        q, yaw, psi = _iiwa_run(model, P, F, br, psi0, q7, free_yaw, max_step)
        return q, yaw, br, psi

    return _first_success(order, run)
