"""The gate before export: check a :class:`MotionPlan` against the robots and the planned drawing.

Checks, per arm, on the trajectory's own samples:

- **positions** within ``[lower, upper]``;
- **jumps**: no joint moves more than ``max_step_rad`` between consecutive samples (nor at all between two
  samples at the same time);
- **velocities** (first divided differences) within ``speed_scale * vmax`` and **accelerations** (second
  divided differences) within ``accel_scale * amax``, each up to a relative ``limit_tol`` (5 %). Divided
  differences are weighted means of the true derivative between the samples, so a trajectory that keeps
  its limits passes and one that breaks them by more than the tolerance over a sample interval fails;
- **path**: during pen-down (``draw``) segments the pen tip (FK) stays within ``tolerance_mm`` of the
  planned curve of its stroke;
- **contact**: outside pen-down segments the pen tip is never at or below the canvas surface (within
  ``tolerance_mm``) over the canvas; approach and lift segments, which end at contact, may come down to
  the surface but not below it;
- **collision** (given the ``cell``): every link, tool and pen keeps the cell's safety margin from the
  arm itself, the other arms and the environment over the whole timeline (:mod:`tspbot.collision`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import ParameterError, ValidationError
from tspbot.geometry import polyline_distance

from .trajectory import ArmTrajectory, MotionPlan

__all__ = ["ValidationReport", "validate"]


@dataclass
class ValidationReport:
    """What :func:`validate` measured.

    Attributes
    ----------
    ok : bool
        No violation.
    arms : dict of str to dict
        Per arm: ``samples``, ``max_velocity_ratio``, ``max_accel_ratio`` (to the planned limits),
        ``max_step_rad``, ``max_deviation_mm`` (pen-down), ``min_clearance_mm`` (pen tip above the canvas
        outside pen-down, approach and lift), ``position_margin_rad`` (smallest distance to a limit).
    violations : list of str
        One line per violated check, saying where (arm, time, sample, joint, value vs limit).
    tolerances : dict
        The tolerances used.
    collision : dict or None
        :meth:`tspbot.collision.CollisionReport.to_dict` when the cell was given: per pair class the
        minimum distance and where it occurs.
    """

    ok: bool
    arms: dict[str, dict[str, Any]] = field(default_factory=dict)
    violations: list[str] = field(default_factory=list)
    tolerances: dict[str, float] = field(default_factory=dict)
    collision: dict[str, Any] | None = None


def _where(arm: ArmTrajectory, i: int) -> str:
    return f"arm {arm.arm}, t = {arm.t[i]:.3f} s (sample {i})"


def _robot_for(robots: Any, name: str) -> Any:
    if isinstance(robots, Mapping):
        if name not in robots:
            raise ParameterError(f"validate: no robot model given for arm {name!r}")
        return robots[name]
    return robots


def _check_arm(arm: ArmTrajectory, robot: Any, curves: Sequence[np.ndarray] | None, tol_mm: float,
               limit_tol: float, max_step: float) -> tuple[dict[str, Any], list[str]]:
    out: list[str] = []
    t, q = np.asarray(arm.t, float), np.asarray(arm.q, float)
    names = list(arm.joint_names)
    lower, upper = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    vlim = np.asarray(robot.vmax, float) * arm.speed_scale
    alim = np.asarray(robot.amax, float) * getattr(arm, "accel_scale", 1.0)
    info: dict[str, Any] = {"samples": len(t)}
    if q.ndim != 2 or q.shape[1] != len(lower) or len(t) != len(q):
        return info, [f"arm {arm.arm}: q has shape {q.shape}, expected ({len(t)}, {len(lower)})"]
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(q).all(axis=1) | ~np.isfinite(t))[0])
        return info, [f"{_where(arm, min(i, len(t) - 1))}: non-finite sample"]
    # positions
    below, above = lower - q, q - upper
    info["position_margin_rad"] = float(-max(below.max(), above.max()))
    bad = (below > 1e-9) | (above > 1e-9)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        out.append(f"{_where(arm, i)}, joint {names[j]}: position {q[i, j]:.4f} rad outside "
                   f"[{lower[j]:.4f}, {upper[j]:.4f}]")
    dt = np.diff(t)
    dq = np.diff(q, axis=0)
    if len(dt) and dt.min() < 0:
        i = int(np.argmin(dt))
        out.append(f"{_where(arm, i + 1)}: time goes backwards ({t[i]:.6f} -> {t[i + 1]:.6f} s)")
    # jumps
    step = np.abs(dq)
    info["max_step_rad"] = float(step.max(initial=0.0))
    jump = (step > max_step) | ((dt[:, None] <= 0) & (step > 1e-9))
    if jump.any():
        i, j = np.argwhere(jump)[0]
        out.append(f"{_where(arm, i + 1)}, joint {names[j]}: jump of {step[i, j]:.4f} rad in "
                   f"{dt[i] * 1000:.2f} ms (bound {max_step} rad per sample)")
    # velocities and accelerations by divided differences
    pos = dt > 0
    v = np.zeros_like(dq)
    v[pos] = dq[pos] / dt[pos, None]
    rv = np.abs(v) / vlim
    info["max_velocity_ratio"] = float(rv.max(initial=0.0))
    badv = rv > 1.0 + limit_tol
    if badv.any():
        i, j = np.argwhere(badv)[0]
        out.append(f"{_where(arm, i + 1)}, joint {names[j]}: velocity {v[i, j]:.4f} rad/s beyond the "
                   f"limit {vlim[j]:.4f} rad/s (+{limit_tol:.0%})")
    if len(dt) >= 2:
        span = dt[:-1] + dt[1:]
        ok = span > 0
        a = np.zeros((len(span), q.shape[1]))
        a[ok] = 2.0 * (v[1:][ok] - v[:-1][ok]) / span[ok, None]
        ra = np.abs(a) / alim
        info["max_accel_ratio"] = float(ra.max(initial=0.0))
        bada = ra > 1.0 + limit_tol
        if bada.any():
            i, j = np.argwhere(bada)[0]
            out.append(f"{_where(arm, i + 1)}, joint {names[j]}: acceleration {a[i, j]:.3f} rad/s^2 beyond "
                       f"the limit {alim[j]:.3f} rad/s^2 (+{limit_tol:.0%})")
    else:
        info["max_accel_ratio"] = 0.0
    # geometry: FK of every sample
    tip = np.asarray(robot.fk(q), float)[:, :3, 3]
    if curves is None:
        curves = arm.planned
    dev = 0.0
    worst: tuple[float, int, int] | None = None
    n_bad = 0
    by_stroke: dict[tuple[int, int], list[np.ndarray]] = {}  # one k-d tree per stroke, not per piece
    for s in arm.segments:
        if not s.pen or s.stroke < 0:
            continue
        if s.stroke >= len(curves):
            out.append(f"arm {arm.arm}: draw segment at t = {s.t0:.3f} s refers to stroke {s.stroke}, "
                       f"but only {len(curves)} planned curves are known")
            continue
        by_stroke.setdefault((s.stroke, s.region), []).append(np.arange(s.i0, s.i1 + 1))
    for (stroke, region), parts in by_stroke.items():
        c = np.asarray(curves[stroke], float)
        if c.shape[-1] == 2:  # canvas mm -> base frame m
            C = arm.canvas_in_base[region]
            c = C[:3, 3] + (c[:, :1] * 1e-3) * C[:3, 0] + (c[:, 1:2] * 1e-3) * C[:3, 1]
        idx = np.concatenate(parts)
        d = polyline_distance(tip[idx], c) * 1000.0
        k = int(np.argmax(d))
        dev = max(dev, float(d[k]))
        n_bad += int(np.count_nonzero(d > tol_mm))
        if d[k] > tol_mm and (worst is None or d[k] > worst[0]):
            worst = (float(d[k]), int(idx[k]), stroke)
    if worst is not None:
        out.append(f"{_where(arm, worst[1])}: pen tip {worst[0]:.3f} mm from the planned curve of stroke "
                   f"{worst[2]} (tolerance {tol_mm} mm; {n_bad} samples beyond it)")
    info["max_deviation_mm"] = dev
    if arm.canvas_in_base is not None:
        kind = np.zeros(len(t), np.int8)  # 0 must be clear, 1 may touch (approach/lift), 2 pen down
        for s in arm.segments:
            if s.kind in ("approach", "lift"):
                kind[s.i0 : s.i1 + 1] = np.maximum(kind[s.i0 : s.i1 + 1], 1)
        for s in arm.segments:
            if s.pen:
                kind[s.i0 : s.i1 + 1] = 2
        kind[np.asarray(arm.pen) == 1] = 2
        C = arm.canvas_in_base[np.asarray(arm.base_pose_index)]
        rel = tip - C[:, :3, 3]
        xmm = np.einsum("ij,ij->i", rel, C[:, :3, 0]) * 1000.0
        ymm = np.einsum("ij,ij->i", rel, C[:, :3, 1]) * 1000.0
        zmm = np.einsum("ij,ij->i", rel, C[:, :3, 2]) * 1000.0
        w, h = arm.canvas_size_mm if arm.canvas_size_mm is not None else (np.inf, np.inf)
        over = (xmm >= -tol_mm) & (xmm <= w + tol_mm) & (ymm >= -tol_mm) & (ymm <= h + tol_mm)
        clear = over & (kind == 0)
        info["min_clearance_mm"] = float(zmm[clear].min()) if clear.any() else float("inf")
        hit = clear & (zmm <= tol_mm)
        if hit.any():
            i = int(np.flatnonzero(hit)[0])
            seg = next((s.kind for s in arm.segments if s.i0 <= i <= s.i1), "?")
            out.append(f"{_where(arm, i)}: pen tip {zmm[i]:.3f} mm from the canvas at ({xmm[i]:.1f}, "
                       f"{ymm[i]:.1f}) mm during a {seg} segment (pen up; contact within {tol_mm} mm)")
        sink = over & (kind == 1) & (zmm < -tol_mm)
        if sink.any():
            i = int(np.flatnonzero(sink)[0])
            out.append(f"{_where(arm, i)}: pen tip {-zmm[i]:.3f} mm below the canvas surface while "
                       f"approaching or lifting")
    return info, out


def validate(
    plan: MotionPlan,
    robots: Any,
    *,
    planned_curves: Mapping[str, Sequence[np.ndarray]] | None = None,
    tolerance_mm: float = 0.1,
    limit_tol: float = 0.05,
    max_step_rad: float = 0.05,
    raise_on_error: bool = True,
    cell: Any = None,
    collision_model: Any = None,
) -> ValidationReport:
    """Check a motion plan; raise :class:`~tspbot.errors.ValidationError` saying where it fails.

    Parameters
    ----------
    plan : MotionPlan
    robots : mapping arm -> RobotModel, or one RobotModel for every arm
        Limits (``lower``, ``upper``, ``vmax``, ``amax``) and ``fk``.
    planned_curves : mapping arm -> list of ndarray, optional
        Per stroke index, the planned pen path: shape (N, 3) in the arm's base frame (m) or (N, 2) canvas
        points (mm). Default: the curves the planner followed (``ArmTrajectory.planned``).
    tolerance_mm : float
        Pen-tip deviation and contact tolerance (mm).
    limit_tol : float
        Relative tolerance on velocity and acceleration limits.
    max_step_rad : float
        Largest joint change between consecutive samples (rad).
    raise_on_error : bool
        Raise on any violation (default); otherwise return the report with ``ok=False``.
    cell : tspbot.cell.Cell, optional
        Also run the collision gate in this cell (its ``safety_margin_mm``).
    collision_model : tspbot.collision.CollisionModel, optional
        The cell's collision model, if already built.

    Returns
    -------
    ValidationReport

    Raises
    ------
    ValidationError
        Listing the violations, each with arm, time, sample index, joint and value against limit.
    """
    for name, v in (("tolerance_mm", tolerance_mm), ("limit_tol", limit_tol), ("max_step_rad", max_step_rad)):
        if not (np.isfinite(v) and v >= 0):
            raise ParameterError(f"{name} must be a finite number >= 0, got {v!r}")
    rep = ValidationReport(ok=True, tolerances={"tolerance_mm": tolerance_mm, "limit_tol": limit_tol,
                                                "max_step_rad": max_step_rad})
    for name, arm in plan.arms.items():
        robot = _robot_for(robots, name)
        curves = None if planned_curves is None else planned_curves.get(name)
        info, errs = _check_arm(arm, robot, curves, tolerance_mm, limit_tol, max_step_rad)
        rep.arms[name] = info
        rep.violations += errs
    if cell is not None:
        from tspbot.collision import check_plan

        robots_map = {name: _robot_for(robots, name) for name in plan.arms}
        coll = check_plan(plan, cell, robots_map, model=collision_model)
        rep.collision = coll.to_dict()
        rep.tolerances["safety_margin_mm"] = coll.margin_mm
        rep.violations += ["collision " + v for v in coll.violations]
    rep.ok = not rep.violations
    if not rep.ok and raise_on_error:
        more = f" (and {len(rep.violations) - 3} more)" if len(rep.violations) > 3 else ""
        raise ValidationError("motion plan rejected: " + "; ".join(rep.violations[:3]) + more)
    return rep
