"""Joint-trajectory helpers shared by the robot exporters: resampling, joint order, limit checks."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tspbot.errors import InputError, ParameterError, ValidationError
from tspbot.export import _plan
from tspbot.motion.trajectory import ArmTrajectory, Segment, SyncPoint

UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
#: The joint limits every exported stream is checked against (each ``(dof,)``, from the robot model).
LIMIT_NAMES = ("lower", "upper", "vmax", "amax")

#: Default sample period (s) of the exported streams per robot family: the UR controller's
#: 125 Hz servo period (``servoj`` ``t``), and the 200 Hz ``update_rate`` of lbr_fri_ros2_stack's
#: controller manager (``lbr_bringup/config/lbr_controllers.yml``).
DEFAULT_DT = {"ur": 0.008, "iiwa": 0.005}

#: Relative tolerance of the stream limit check: the planner's own (``tspbot.motion.timing``
#: tightens any interval whose exact in-between speed or acceleration exceeds a limit by 2 %).
LIMIT_TOL = 0.02

#: Samples per block of the resampling and limit checks (bounds their temporaries: about
#: 30 arrays of ``_BLOCK x dof`` float64, 25 MB for 7 joints).
_BLOCK = 1 << 14


@dataclass
class Track:
    """One arm's trajectory as plain arrays (what the writers use)."""

    arm: str
    model_name: str
    joint_names: list[str]
    t: np.ndarray  # (T,) s
    q: np.ndarray  # (T, dof) rad
    pen: np.ndarray  # (T,) int8
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    vmax: np.ndarray | None = None
    qd: np.ndarray | None = None  # (T, dof) rad/s when the plan has them
    segments: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    # dual-arm interlocks: t (s), index, other, wait_for, reason; by time, not by sample index
    syncs: list[dict[str, Any]] = field(default_factory=list)
    amax: np.ndarray | None = None  # rad/s^2, unscaled
    speed_scale: float = 1.0
    accel_scale: float = 1.0
    # a mobile base's moves: t (s), region, pose (4 x 4 list, m) of the arm base in the world
    base: list[dict[str, Any]] = field(default_factory=list)


def _model_name(traj: ArmTrajectory) -> str:
    m = traj.model
    return m if isinstance(m, str) else str(getattr(m, "name", "") or "")


def _seg_dict(seg: Segment, t: np.ndarray) -> dict[str, Any]:
    """A segment on the samples ``[i0, i1)`` of ``t``; ``pen`` is its layer (pen name) if it has one."""
    i0, i1 = _plan.segment_span(seg)
    i0, i1 = max(i0, 0), min(i1, len(t))
    d: dict[str, Any] = {
        "kind": str(seg.kind),
        "i0": int(i0),
        "i1": int(i1),
        "t0": float(t[i0]) if i0 < len(t) else float(t[-1]),
        "t1": float(t[i1 - 1]) if i1 > 0 else float(t[0]),
    }
    if seg.layer is not None:
        d["pen"] = str(seg.layer)
    return d


def _sync_dict(sp: SyncPoint) -> dict[str, Any]:
    """A :class:`~tspbot.motion.SyncPoint` as a plain dict.

    The sample index ``i`` is left out: it refers to the planner's samples, and the exporters
    resample, so the time ``t`` places the sync point.
    """
    if not isinstance(sp, SyncPoint):
        raise InputError(f"sync point {sp!r} is not a tspbot.motion.SyncPoint")
    return {"t": float(sp.t), "index": int(sp.index), "other": str(sp.other),
            "wait_for": int(sp.wait_for), "reason": str(sp.reason)}


def plan_arms(plan: Any) -> list[ArmTrajectory | Track]:
    """The arm trajectories of a plan (:func:`tspbot.export._plan.arm_trajectories`), or the tracks
    of a plan directory (:func:`tspbot.export.trajectories.read_plan_dir`, a list of :class:`Track`)."""
    if isinstance(plan, Track):
        return [plan]
    if isinstance(plan, (list, tuple)) and plan and all(isinstance(p, Track) for p in plan):
        return list(plan)
    return _plan.arm_trajectories(plan)


def track(traj: ArmTrajectory | Track) -> Track:
    """Arrays, names and limits (:func:`model_limits`) of one arm trajectory."""
    if isinstance(traj, Track):  # e.g. read back from a plan directory
        return replace(traj, segments=[dict(s) for s in traj.segments],
                       events=[dict(e) for e in traj.events], syncs=[dict(sp) for sp in traj.syncs],
                       base=[dict(b) for b in traj.base])
    if not isinstance(traj, ArmTrajectory):
        raise InputError(f"{type(traj).__name__} is not an arm trajectory (tspbot.motion.ArmTrajectory)")
    t, q, pen = _plan.trajectory_arrays(traj)
    names = _plan.joint_names(traj, q.shape[1])
    lim = model_limits(traj, q.shape[1])
    name = _model_name(traj)
    segs = [_seg_dict(s, t) for s in traj.segments]
    qd = np.asarray(traj.qd, dtype=np.float64)
    if qd.shape != q.shape:
        raise InputError(f"trajectory of arm {traj.arm!r}: qd has shape {qd.shape}, q {q.shape}")
    return Track(
        str(traj.arm),
        name,
        names,
        t,
        q,
        pen,
        lim["lower"],
        lim["upper"],
        lim["vmax"],
        qd,
        segs,
        _plan.gripper_events(traj),
        [_sync_dict(sp) for sp in traj.syncs],
        lim["amax"],
        float(traj.speed_scale),
        float(traj.accel_scale),
        _plan.base_moves(traj),
    )


def model_limits(traj: Any, dof: int) -> dict[str, np.ndarray]:
    """The joint limits (:data:`LIMIT_NAMES`, each ``(dof,)``) of a trajectory's robot model.

    ``traj.model`` is a robot name (what :class:`tspbot.motion.ArmTrajectory` holds), loaded with
    :func:`tspbot.robot.load`, or a :class:`tspbot.robot.RobotModel`. The limits come from that model
    only: nothing is assumed for a model tspbot does not know.

    Raises
    ------
    InputError
        The model is not one of :mod:`tspbot.robot`'s, or its limits do not fit the ``dof`` joints.
    """
    from tspbot import robot

    arm = getattr(traj, "arm", "?")
    model = getattr(traj, "model", None)
    if isinstance(model, str):
        try:
            model = robot.load(model)
        except ParameterError as exc:
            raise InputError(f"arm {arm}: {exc}; without its model's joint limits the trajectory "
                             "cannot be checked, so it is not exported") from exc
    if not isinstance(model, robot.RobotModel):
        raise InputError(f"arm {arm}: its model {model!r} is neither a robot name nor a "
                         "tspbot.robot.RobotModel, so its joint limits are unknown; nothing is exported")
    out = {}
    for k in LIMIT_NAMES:
        v = np.asarray(getattr(model, k), dtype=np.float64).reshape(-1)
        if len(v) != dof:
            raise InputError(f"arm {arm}: robot {model.name} has {len(v)} {k} limits for the "
                             f"trajectory's {dof} joints")
        out[k] = v
    return out


def require_limits(tr: Track) -> None:
    """Refuse a track that lacks one of :data:`LIMIT_NAMES` or has one of the wrong length.

    Raises
    ------
    ValidationError
        Naming the arm and the limits that are missing: an unknown limit is never skipped.
    """
    dof = tr.q.shape[1] if tr.q.ndim == 2 else 0
    missing = [k for k in LIMIT_NAMES if getattr(tr, k) is None]
    if missing:
        raise ValidationError(
            f"arm {tr.arm}: the {', '.join(missing)} joint limit(s) of model {tr.model_name or '?'} "
            "are unknown, so the stream cannot be checked against them; nothing is exported (plan "
            "again, or give a robot model tspbot knows)")
    for k in LIMIT_NAMES:
        n = len(np.asarray(getattr(tr, k)).reshape(-1))
        if n != dof:
            raise ValidationError(f"arm {tr.arm}: {n} {k} joint limits for {dof} joints")


def prepare(traj: Any, dt: float | None) -> Track:
    """The track of ``traj``, on the uniform ``dt`` grid of :func:`resample` when ``dt`` is given."""
    tr = track(traj)
    if dt is None:
        return tr
    step = uniform_dt(tr.t)
    if step is not None and abs(step - dt) <= 1e-9 * max(dt, 1.0):
        return tr
    return resample(tr, dt)


def _two_phase(t: np.ndarray, q: np.ndarray, qd: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per interval and joint, the two constant accelerations ``a1``, ``a2`` (rad/s^2) and the
    switch time ``c`` (s from the interval's start) of a C1 interpolant through the samples'
    positions and velocities at both ends.

    Where the samples allow a velocity between the two end velocities, the interpolant is the one
    of least peak acceleration among those: accelerate, then coast (or coast, then accelerate).
    Elsewhere it is the least-peak bang-bang (``a``, then ``-a``). The planner's joint motions are
    bang-coast-bang moves and time-optimal paths with piecewise-constant path acceleration, so this
    keeps the plan's acceleration limit between samples, where a cubic through the same samples
    overshoots it (by 5.6 % at 5 ms on the iiwa's 10 ms travel samples).
    """
    h = np.diff(t)[:, None]
    v0 = qd[:-1]
    dv = qd[1:] - v0
    p = (q[1:] - q[:-1]) / h - v0  # mean velocity over the interval, above v0
    # bang-bang: x = a h solves x^2 + (2 dv - 4 p) x - dv^2 = 0; its root with |x| >= |dv| puts
    # the switch inside the interval (written without the cancellation of the textbook form)
    w = 2 * p - dv
    x = w + np.where(w >= 0, 1.0, -1.0) * np.sqrt(w * w + dv * dv)
    with np.errstate(divide="ignore", invalid="ignore"):
        switch = np.where(x != 0, (dv / x + 1) / 2, 0.5)
        r = np.where(dv != 0, p / dv, np.inf)  # where the mean lies between v0 and v1
        mono = (r > 0) & (r < 1)
        front = r >= 0.5
        frac = 2 * np.where(front, 1 - r, r)  # share of the interval spent accelerating
        a_m = np.where(mono, dv / (frac * h), 0.0)
    a_b = x / h
    a1 = np.where(mono, np.where(front, a_m, 0.0), a_b)
    a2 = np.where(mono, np.where(front, 0.0, a_m), -a_b)
    c = np.where(mono, np.where(front, frac, 1 - frac), switch) * h
    return a1, a2, c


def resample(tr: Track, dt: float) -> Track:
    """The track on the uniform grid ``t0 + k * dt`` (s), k = 0 .. ceil((t_end - t0) / dt).

    With velocities (the motion plan's), positions follow the two-phase constant-acceleration
    interpolant of :func:`_two_phase` through the samples' positions and velocities, so that the
    stream keeps the plan's acceleration limit between its samples; without, straight lines. A
    grid point after the last sample holds the last pose, so every step is exactly ``dt``. ``pen``
    is that of the last sample at or before the grid point.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive number of seconds, got {dt!r}")
    t = tr.t
    if len(t) < 2:
        return tr
    n = int(np.ceil((t[-1] - t[0]) / dt - 1e-9)) + 1
    tn = t[0] + np.arange(n) * dt
    te = np.minimum(tn, t[-1])
    qdn = None
    keep = np.concatenate([np.diff(t) > 0, [True]])  # the last of samples at one time
    if tr.qd is not None and keep.sum() >= 2:
        rows = np.flatnonzero(keep)  # the plan's samples used; q and qd are gathered per block
        tk = t[rows]
        qn = np.empty((n, tr.q.shape[1]))
        qdn = np.empty((n, tr.q.shape[1]))
        k_all = np.clip(np.searchsorted(tk, te, side="right") - 1, 0, len(tk) - 2)
        # in blocks of grid points: the interpolant is per interval, so each block needs only the
        # intervals under it, and the temporaries stay small however long the plan is
        for g0 in range(0, n, _BLOCK):
            g1 = min(g0 + _BLOCK, n)
            k = k_all[g0:g1]
            k0, k1 = int(k[0]), int(k[-1]) + 2
            qk, vk = tr.q[rows[k0:k1]], tr.qd[rows[k0:k1]]
            a1, a2, c = _two_phase(tk[k0:k1], qk, vk)
            kl = k - k0
            tau = np.clip(te[g0:g1] - tk[k], 0.0, tk[k + 1] - tk[k])[:, None]
            v0, ck, a1k, a2k = vk[kl], c[kl], a1[kl], a2[kl]
            first = tau <= ck
            u = tau - ck
            vc = v0 + a1k * ck
            qc = qk[kl] + v0 * ck + a1k * ck**2 / 2
            qn[g0:g1] = np.where(first, qk[kl] + v0 * tau + a1k * tau**2 / 2,
                                 qc + vc * u + a2k * u**2 / 2)
            qdn[g0:g1] = np.where(first, v0 + a1k * tau, vc + a2k * u)
        qdn[tn > t[-1]] = 0.0
    else:
        qn = np.column_stack([np.interp(te, t, tr.q[:, j]) for j in range(tr.q.shape[1])])
    idx = np.clip(np.searchsorted(t, te + 1e-12, side="right") - 1, 0, len(t) - 1)
    out = Track(
        tr.arm,
        tr.model_name,
        tr.joint_names,
        tn,
        qn,
        tr.pen[idx],
        tr.lower,
        tr.upper,
        tr.vmax,
        qdn,
        [dict(s) for s in tr.segments],
        [dict(e) for e in tr.events],
        [dict(sp) for sp in tr.syncs],
        tr.amax,
        tr.speed_scale,
        tr.accel_scale,
        [dict(b) for b in tr.base],
    )
    for s in out.segments:
        s["i0"] = int(np.searchsorted(tn, s["t0"] - 1e-9))
        s["i1"] = int(np.searchsorted(tn, s["t1"] + 1e-9, side="right"))
    return out


def family(model_name: str) -> str:
    """``"ur"``, ``"iiwa"`` or ``""``: the robot family of a model name (for defaults)."""
    m = model_name.lower()
    if m.startswith("ur"):
        return "ur"
    if "iiwa" in m or m.startswith(("lbr", "kuka")):
        return "iiwa"
    return ""


def default_dt(model_name: str) -> float:
    """The default sample period (s) of a model's exported stream (:data:`DEFAULT_DT`; 8 ms else)."""
    return DEFAULT_DT.get(family(model_name), 0.008)


def stream_dt(tr: Track, dt: Any) -> float | None:
    """The sample period an exporter uses: ``dt`` if a number, a per-arm mapping's entry,
    the model's default for ``None``, or ``None`` (the plan's own samples) for ``"plan"``."""
    if isinstance(dt, str):
        if dt != "plan":
            raise ParameterError(f"dt must be seconds, a mapping arm -> seconds, None or 'plan', got {dt!r}")
        return None
    if isinstance(dt, dict):
        dt = dt.get(tr.arm)
    if dt is None:
        return default_dt(tr.model_name)
    step = float(dt)
    if not (np.isfinite(step) and 0.0005 <= step <= 1.0):
        raise ParameterError(f"arm {tr.arm}: dt must be in [0.0005, 1] s, got {dt!r}")
    return step


def check_stream(tr: Track, *, tol: float = LIMIT_TOL, what: str = "stream") -> dict[str, float]:
    """Check an exported stream (after resampling and rounding) against the plan's limits.

    Positions within ``lower``/``upper``; velocities (first divided differences) within
    ``speed_scale * vmax`` and accelerations (second divided differences) within
    ``accel_scale * amax``, each up to the relative tolerance ``tol`` (the motion validator's).
    Every limit must be known (:func:`require_limits`).

    Returns
    -------
    dict
        ``max_velocity_ratio`` and ``max_accel_ratio`` (to the plan's limits).

    Raises
    ------
    ValidationError
        Naming the arm, joint, time and value of the first sample beyond a limit, or the limits
        that are unknown.
    """
    check_limits(tr, speed_margin=np.inf)
    t, q = tr.t, tr.q
    out = {"max_velocity_ratio": 0.0, "max_accel_ratio": 0.0}
    if len(t) < 2:
        return out
    vlim = tr.vmax * tr.speed_scale
    alim = tr.amax * tr.accel_scale
    # worst (ratio, sample, joint) of each check, found in blocks of samples that overlap by two
    # (a second difference spans three samples), so the temporaries stay small
    worst = {"v": (0.0, 0, 0, 0.0), "a": (0.0, 0, 0, 0.0)}
    for s0 in range(0, len(t) - 1, _BLOCK):
        s1 = min(s0 + _BLOCK + 2, len(t))
        tb, qb = t[s0:s1], q[s0:s1]
        dt = np.diff(tb)
        pos = dt > 0
        v = np.zeros((len(dt), q.shape[1]))
        v[pos] = np.diff(qb, axis=0)[pos] / dt[pos, None]
        rows = min(_BLOCK, len(dt))  # the velocities this block owns
        vals = [("v", np.abs(v[:rows]), vlim, 1)]
        if len(dt) >= 2:
            span = dt[:-1] + dt[1:]
            ok = span > 0
            acc = np.zeros((len(span), q.shape[1]))
            acc[ok] = 2.0 * (v[1:][ok] - v[:-1][ok]) / span[ok, None]
            vals.append(("a", np.abs(acc[:rows]), alim, 1))
        for key, val, lim, off in vals:
            ratio = val / lim
            m = int(np.argmax(ratio))
            i, j = np.unravel_index(m, ratio.shape)
            r = float(ratio[i, j])
            if r > worst[key][0]:
                worst[key] = (r, s0 + int(i) + off, int(j), float(val[i, j]))
    out["max_velocity_ratio"] = worst["v"][0]
    out["max_accel_ratio"] = worst["a"][0]
    for key, name, unit, lim in (("v", "speed", "rad/s", vlim), ("a", "acceleration", "rad/s^2", alim)):
        r, i, j, val = worst[key]
        if r > 1.0 + tol:
            raise ValidationError(
                f"arm {tr.arm}: the exported {what} has joint {tr.joint_names[j]} at {name} "
                f"{val:.3f} {unit} at t = {t[i]:.3f} s, beyond the plan's limit "
                f"{lim[j]:.3f} {unit} (+{tol:.0%}); export at another dt (the plan's samples are "
                "sparser than the stream there) or replan with lower speed/acceleration scales"
            )
    return out


def uniform_dt(t: np.ndarray, rtol: float = 1e-6) -> float | None:
    """The step of a uniform time grid, or None when the steps differ."""
    if len(t) < 2:
        return None
    d = np.diff(t)
    return float(d.mean()) if np.ptp(d) <= rtol * max(float(d.mean()), 1e-12) + 1e-12 else None


def check_limits(tr: Track, *, speed_margin: float = 1.05) -> None:
    """Raise :class:`ValidationError` naming the first sample outside the joint limits or speeds
    (or the limits that are unknown: :func:`require_limits`)."""
    require_limits(tr)
    q, t = tr.q, tr.t
    for s0 in range(0, len(q), _BLOCK):  # in blocks, so the masks stay small
        qb = q[s0:s0 + _BLOCK]
        for bound, name, bad in (
            (tr.lower, "lower", lambda q, b: q < b - 1e-9),
            (tr.upper, "upper", lambda q, b: q > b + 1e-9),
        ):
            mask = bad(qb, bound)
            if mask.any():
                i, j = np.argwhere(mask)[0]
                raise ValidationError(
                    f"arm {tr.arm}: joint {tr.joint_names[j]} = {qb[i, j]:.4f} rad at "
                    f"t = {t[s0 + i]:.3f} s is beyond its {name} limit {bound[j]:.4f} rad"
                )
    if len(q) > 1 and np.isfinite(speed_margin):
        for s0 in range(0, len(q) - 1, _BLOCK):
            qb, tb = q[s0:s0 + _BLOCK + 1], t[s0:s0 + _BLOCK + 1]
            dt = np.diff(tb)[:, None]
            v = np.abs(np.diff(qb, axis=0)) / np.where(dt > 0, dt, np.inf)
            mask = v > tr.vmax * speed_margin
            if mask.any():
                i, j = np.argwhere(mask)[0]
                raise ValidationError(
                    f"arm {tr.arm}: joint {tr.joint_names[j]} moves at {v[i, j]:.3f} rad/s "
                    f"at t = {t[s0 + i]:.3f} s, above its limit {tr.vmax[j]:.3f} rad/s"
                )


def ur_order(names: list[str]) -> np.ndarray | None:
    """Column order that puts joints in the UR controller's order, or None if they are not UR joints."""
    order = []
    for j in UR_JOINTS:
        hits = [k for k, n in enumerate(names) if n == j or n.endswith(("_" + j, "/" + j))]
        if len(hits) != 1:
            return None
        order.append(hits[0])
    return np.array(order)


def reorder_ur(tr: Track) -> Track:
    """The track with its joints in the UR controller's order (unchanged if they are not UR joints)."""
    order = ur_order(tr.joint_names)
    if order is None:
        return tr
    tr.q = tr.q[:, order]
    if tr.qd is not None:
        tr.qd = tr.qd[:, order]
    tr.joint_names = [tr.joint_names[k] for k in order]
    for lim in LIMIT_NAMES:
        v = getattr(tr, lim)
        if v is not None:
            setattr(tr, lim, v[order])
    return tr
