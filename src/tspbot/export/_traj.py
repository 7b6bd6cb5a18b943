"""Joint-trajectory helpers shared by the robot exporters: resampling, joint order, limit checks."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import InputError, ParameterError, ValidationError
from tspbot.export import _plan

UR_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
# UR5e joint ranges (rad) and speeds (rad/s) from the UR5e technical specifications
UR5E_LOWER = np.array([-2 * np.pi] * 6)
UR5E_UPPER = np.array([2 * np.pi] * 6)
UR5E_VMAX = np.array([np.pi] * 6)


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


def _model_name(traj: Any) -> str:
    m = getattr(traj, "model", None)
    if isinstance(m, str):
        return m
    return str(getattr(m, "name", "") or "")


def _seg_dict(seg: Any, t: np.ndarray) -> dict[str, Any]:
    i0, i1 = _plan.segment_span(seg, t)
    i0, i1 = max(i0, 0), min(i1, len(t))
    d = {
        "kind": _plan.segment_kind(seg),
        "i0": int(i0),
        "i1": int(i1),
        "t0": float(t[i0]) if i0 < len(t) else float(t[-1]),
        "t1": float(t[i1 - 1]) if i1 > 0 else float(t[0]),
    }
    p = _plan.segment_pen(seg)
    if p is not None:
        d["pen"] = p if isinstance(p, (int, str)) else str(p)
    return d


def _sync_dict(sp: Any) -> dict[str, Any]:
    """A sync point (``tspbot.motion.SyncPoint`` or any object of that shape) as a plain dict.

    The sample index ``i`` is left out: it refers to the planner's samples, and the exporters
    resample, so the time ``t`` places the sync point.
    """
    d = _plan._as_dict(sp)
    try:
        return {
            "t": float(d["t"]),
            "index": int(d["index"]),
            "other": str(d.get("other", "") or ""),
            "wait_for": int(d.get("wait_for", 0) or 0),
            "reason": str(d.get("reason", "") or ""),
        }
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            f"sync point {sp!r} needs a time t, an integer index and an integer wait_for"
        ) from exc


def track(traj: Any) -> Track:
    """Arrays, names and limits of one arm trajectory (see :mod:`tspbot.export._plan`)."""
    t, q, pen = _plan.trajectory_arrays(traj)
    names = _plan.joint_names(traj, q.shape[1])
    model = getattr(traj, "model", None)
    if isinstance(model, str):
        model = _load_model(model)
    lim = {}
    for k in ("lower", "upper", "vmax"):
        v = getattr(model, k, None) if model is not None and not isinstance(model, str) else None
        lim[k] = None if v is None else np.asarray(v, dtype=np.float64).reshape(-1)
    name = _model_name(traj)
    if name.lower().startswith("ur5e"):
        lim = {
            "lower": UR5E_LOWER if lim["lower"] is None else lim["lower"],
            "upper": UR5E_UPPER if lim["upper"] is None else lim["upper"],
            "vmax": UR5E_VMAX if lim["vmax"] is None else lim["vmax"],
        }
    segs = [_seg_dict(s, t) for s in (getattr(traj, "segments", None) or [])]
    qd = getattr(traj, "qd", None)
    qd = None if qd is None else np.asarray(qd, dtype=np.float64)
    if qd is not None and qd.shape != q.shape:
        qd = None
    return Track(
        str(getattr(traj, "arm", "arm")),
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
        [_sync_dict(sp) for sp in (getattr(traj, "syncs", None) or [])],
    )


def _load_model(name: str) -> Any:
    """The robot model called ``name`` for its limits, or None when it cannot be loaded."""
    try:
        from tspbot import robot

        return robot.load(name)
    except Exception:  # noqa: BLE001 - limits then come from the UR5e defaults or are not checked
        return None


def prepare(traj: Any, dt: float | None) -> Track:
    """The track of ``traj``, on a uniform ``dt`` grid when given.

    A trajectory with its own ``resample(dt)`` (the motion plan's, which interpolates with the joint
    velocities) is resampled by it; otherwise :func:`resample` (linear) is used.
    """
    tr = track(traj)
    if dt is None:
        return tr
    step = uniform_dt(tr.t)
    if step is not None and abs(step - dt) <= 1e-9 * max(dt, 1.0):
        return tr
    if hasattr(traj, "resample") and callable(traj.resample):
        rs = track(traj.resample(dt))
        if tr.syncs and not rs.syncs:  # a resample() that drops them must not lose interlocks
            rs.syncs = [dict(sp) for sp in tr.syncs]
        return rs
    return resample(tr, dt)


def resample(tr: Track, dt: float) -> Track:
    """The track on a uniform time grid of step ``dt`` s (last sample kept): q linear, pen held."""
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive number of seconds, got {dt!r}")
    t = tr.t
    if len(t) < 2:
        return tr
    n = int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    tn = t[0] + np.arange(n) * dt
    if tn[-1] < t[-1] - 1e-9:
        tn = np.append(tn, t[-1])
    qn = np.column_stack([np.interp(tn, t, tr.q[:, j]) for j in range(tr.q.shape[1])])
    idx = np.clip(np.searchsorted(t, tn + 1e-12, side="right") - 1, 0, len(t) - 1)
    qdn = None
    if tr.qd is not None:
        qdn = np.column_stack([np.interp(tn, t, tr.qd[:, j]) for j in range(tr.qd.shape[1])])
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
    )
    for s in out.segments:
        s["i0"] = int(np.searchsorted(tn, s["t0"] - 1e-9))
        s["i1"] = int(np.searchsorted(tn, s["t1"] + 1e-9, side="right"))
    return out


def uniform_dt(t: np.ndarray, rtol: float = 1e-6) -> float | None:
    """The step of a uniform time grid, or None when the steps differ."""
    if len(t) < 2:
        return None
    d = np.diff(t)
    return float(d.mean()) if np.ptp(d) <= rtol * max(float(d.mean()), 1e-12) + 1e-12 else None


def check_limits(tr: Track, *, speed_margin: float = 1.05) -> None:
    """Raise :class:`ValidationError` naming the first sample outside the joint limits or speeds."""
    q = tr.q
    for bound, name, bad in (
        (tr.lower, "lower", lambda q, b: q < b - 1e-9),
        (tr.upper, "upper", lambda q, b: q > b + 1e-9),
    ):
        if bound is None:
            continue
        if len(bound) != q.shape[1]:
            raise ValidationError(
                f"arm {tr.arm}: {len(bound)} joint limits for {q.shape[1]} joints"
            )
        mask = bad(q, bound)
        if mask.any():
            i, j = np.argwhere(mask)[0]
            raise ValidationError(
                f"arm {tr.arm}: joint {tr.joint_names[j]} = {q[i, j]:.4f} rad at "
                f"t = {tr.t[i]:.3f} s is beyond its {name} limit {bound[j]:.4f} rad"
            )
    if tr.vmax is not None and len(q) > 1:
        dt = np.diff(tr.t)[:, None]
        v = np.abs(np.diff(q, axis=0)) / np.where(dt > 0, dt, np.inf)
        mask = v > tr.vmax * speed_margin
        if mask.any():
            i, j = np.argwhere(mask)[0]
            raise ValidationError(
                f"arm {tr.arm}: joint {tr.joint_names[j]} moves at {v[i, j]:.3f} rad/s "
                f"at t = {tr.t[i]:.3f} s, above its limit {tr.vmax[j]:.3f} rad/s"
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
    for lim in ("lower", "upper", "vmax"):
        v = getattr(tr, lim)
        if v is not None:
            setattr(tr, lim, v[order])
    return tr
