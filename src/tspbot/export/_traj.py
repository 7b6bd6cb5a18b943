"""Joint-trajectory helpers shared by the robot exporters: resampling, joint order, limit checks."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tspbot.errors import InputError, ParameterError, ValidationError
from tspbot.export import _plan
from tspbot.motion.interpolate import interpolate_joints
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

#: Samples per block of the limit checks (bounds their temporaries: about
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
    """A :class:`~tspbot.motion.trajectory.SyncPoint` as a plain dict.

    The sample index ``i`` is left out: it refers to the planner's samples, and the exporters
    resample, so the time ``t`` places the sync point.
    """
    if not isinstance(sp, SyncPoint):
        raise InputError(f"sync point {sp!r} is not a tspbot.motion.trajectory.SyncPoint")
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


# What shared_streams() keeps: (kind, id(traj), key) -> (traj, Track), the trajectory held so that
# its id stays its own while the entry lives.
_shared: dict[tuple[Any, ...], tuple[Any, Track]] | None = None
_shared_depth = 0
_shared_lock = threading.Lock()


@contextmanager
def shared_streams() -> Iterator[None]:
    """Within the block, each arm's resampled stream is made once and shared by the exporters.

    ``tspbot plan`` writes the CSV, the ROS bag, the goals and the URScript programs from the same
    8 ms stream of each arm; without this every writer resamples (and checks) it again. Only
    :class:`~tspbot.motion.ArmTrajectory` inputs are shared, by identity (the trajectory is held
    while the block runs, so it is not changed under the cache: treat the plan as read-only inside
    it). Each caller gets its own :class:`Track` (its lists copied) over the same arrays, which are
    made read-only so that no writer can change another's stream. The streams are dropped when the
    outermost block ends; they cost about one stream per arm and kind (~50 MB per hour of 8 ms
    6-joint stream).
    """
    global _shared, _shared_depth
    with _shared_lock:
        if _shared_depth == 0:
            _shared = {}
        _shared_depth += 1
    try:
        yield
    finally:
        with _shared_lock:
            _shared_depth -= 1
            if _shared_depth == 0:
                _shared = None


def drop_shared(kind: str) -> None:
    """Inside :func:`shared_streams`, forget the streams of ``kind`` (``"prepare"``: the resampled
    tracks before rounding; ``"stream"``: the rounded, checked ones) once no writer needs them."""
    with _shared_lock:
        if _shared is not None:
            for k in [k for k in _shared if k[0] == kind]:
                del _shared[k]


def _copy(tr: Track) -> Track:
    """A Track of its own over the same (read-only) arrays."""
    return replace(tr, joint_names=list(tr.joint_names), segments=[dict(s) for s in tr.segments],
                   events=[dict(e) for e in tr.events], syncs=[dict(sp) for sp in tr.syncs],
                   base=[dict(b) for b in tr.base])


def shared(kind: str, traj: Any, key: Any, make: Callable[[], Track]) -> Track:
    """``make()``, or inside :func:`shared_streams` the Track it made before for the same
    trajectory object, ``kind`` and ``key`` (a copy: :func:`_copy`)."""
    cache = _shared
    if cache is None or not isinstance(traj, ArmTrajectory):
        return make()
    k = (kind, id(traj), key)
    hit = cache.get(k)
    if hit is None or hit[0] is not traj:
        tr = make()
        for name in ("t", "q", "pen", "qd"):
            a = getattr(tr, name)
            if isinstance(a, np.ndarray):  # a read-only view: the plan's own arrays stay as they are
                a = a.view()
                a.flags.writeable = False
                setattr(tr, name, a)
        hit = (traj, tr)
        cache[k] = hit
    return _copy(hit[1])


def prepare(traj: Any, dt: float | None) -> Track:
    """The track of ``traj``, on the uniform ``dt`` grid of :func:`resample` when ``dt`` is given
    (shared inside :func:`shared_streams`)."""
    return shared("prepare", traj, dt, lambda: _prepare(traj, dt))


def _prepare(traj: Any, dt: float | None) -> Track:
    tr = track(traj)
    if dt is None:
        return tr
    step = uniform_dt(tr.t)
    if step is not None and abs(step - dt) <= 1e-9 * max(dt, 1.0):
        return tr
    return resample(tr, dt)


def resample(tr: Track, dt: float) -> Track:
    """The track on the uniform grid ``t0 + k * dt`` (s), k = 0 .. ceil((t_end - t0) / dt).

    Positions come from :func:`tspbot.motion.interpolate.interpolate_joints`: with velocities (the
    motion plan's), the two-phase constant-acceleration interpolant through the samples' positions
    and velocities, so that the stream keeps the plan's acceleration limit between its samples;
    without, straight lines. A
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
    qn, qdn = interpolate_joints(t, tr.q, tr.qd, tn)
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
    return _resolve_dt(str(tr.arm), tr.model_name, dt)


def traj_stream_dt(traj: ArmTrajectory | Track, dt: Any) -> float | None:
    """:func:`stream_dt` of a trajectory or track, without building its :class:`Track`."""
    if isinstance(traj, ArmTrajectory):
        return _resolve_dt(str(traj.arm), _model_name(traj), dt)
    return stream_dt(track(traj), dt)  # a Track, or an InputError naming what it is


def _resolve_dt(arm: str, model_name: str, dt: Any) -> float | None:
    if isinstance(dt, str):
        if dt != "plan":
            raise ParameterError(f"dt must be seconds, a mapping arm -> seconds, None or 'plan', got {dt!r}")
        return None
    if isinstance(dt, dict):
        dt = dt.get(arm)
    if dt is None:
        return default_dt(model_name)
    step = float(dt)
    if not (np.isfinite(step) and 0.0005 <= step <= 1.0):
        raise ParameterError(f"arm {arm}: dt must be in [0.0005, 1] s, got {dt!r}")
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


def ur_servo_stream(traj: ArmTrajectory | Track, dt: float | None, *, what: str,
                    decimals: int | None = None, check: bool = True) -> tuple[Track, float]:
    """One UR arm's servo stream, as URScript ``servoj`` and RTDE ``servoJ`` send it.

    Resampled at the servo period (:func:`prepare`), in the controller's joint order, rounded to
    ``decimals`` when given (what a program's text holds), and checked against the plan's limits.

    Parameters
    ----------
    traj : ArmTrajectory or Track
    dt : float, optional
        Servo period (s), in [0.002, 0.2]; default the trajectory's own period when it is uniform and
        in that range, else 8 ms (the controller's 125 Hz).
    what : str
        What the stream is for, in the limit check's message ("RTDE stream").
    decimals : int, optional
        Round the joint values to this many decimals before the check.
    check : bool
        Check positions, speeds and accelerations (:func:`check_stream`).

    Returns
    -------
    (Track, float)
        The stream and its period (s).

    Raises
    ------
    InputError
        If the trajectory is not a 6-joint UR arm's.
    ParameterError
        If ``dt`` is outside [0.002, 0.2] s.
    ValidationError
        If ``check`` and the stream leaves the limits.
    """
    tr = track(traj)
    if family(tr.model_name) != "ur" or tr.q.shape[1] != 6:
        raise InputError(f"arm {tr.arm} ({tr.model_name or 'unknown model'}, {tr.q.shape[1]} joints) "
                         f"is not a 6-joint UR arm: the {what} drives UR arms only")
    step = dt
    if step is None:  # the trajectory's own period when it has one a servo can run at
        own = uniform_dt(tr.t)
        step = own if own is not None and 0.002 <= own <= 0.2 else DEFAULT_DT["ur"]
    if not 0.002 <= step <= 0.2:
        raise ParameterError(f"servo period dt must be in [0.002, 0.2] s, got {step!r}")
    # prepare(traj, ...), not of tr: shared with the other exporters inside shared_streams()
    tr = reorder_ur(prepare(traj, step))
    if decimals is not None:
        tr.q = np.round(tr.q, decimals) + 0.0  # what the program says, checked as such
    if check:
        rounded = f" (rounded to {decimals} decimals)" if decimals is not None else ""
        check_stream(tr, what=f"{step * 1000:g} ms {what}{rounded}")
    return tr, float(step)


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
