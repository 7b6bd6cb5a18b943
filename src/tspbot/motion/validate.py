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

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot._threads import map_threads
from tspbot.errors import ParameterError, ValidationError
from tspbot.geometry import ordered_distance, polyline_distance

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


#: Samples per block of the limit and contact checks: their temporaries stay a few tens of MB however
#: long the plan (a mural's arm has millions of samples).
_BLOCK = 1 << 17


def _blocks(n: int, overlap: int) -> Iterator[tuple[int, int]]:
    """``[s0, s1)`` sample ranges of :data:`_BLOCK` samples, each reaching ``overlap`` samples into the
    next (differences need their neighbours)."""
    for s0 in range(0, max(n - overlap, 1), _BLOCK):
        yield s0, min(n, s0 + _BLOCK + overlap)


def _check_limits(arm: ArmTrajectory, robot: Any, t: np.ndarray, q: np.ndarray, limit_tol: float,
                  max_step: float, info: dict[str, Any]) -> list[str]:
    """Positions, jumps, velocities and accelerations, block by block; the first violation of each
    kind is reported."""
    names = list(arm.joint_names)
    lower, upper = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    vlim = np.asarray(robot.vmax, float) * arm.speed_scale
    alim = np.asarray(robot.amax, float) * getattr(arm, "accel_scale", 1.0)
    found: dict[str, str] = {}
    margin, max_step_seen, max_rv, max_ra = np.inf, 0.0, 0.0, 0.0
    for s0, s1 in _blocks(len(t), 2):
        qb, tb = q[s0:s1], t[s0:s1]
        below, above = lower - qb, qb - upper
        margin = min(margin, float(-max(below.max(), above.max())))
        bad = (below > 1e-9) | (above > 1e-9)
        if bad.any() and "position" not in found:
            i, j = np.argwhere(bad)[0]
            found["position"] = (f"{_where(arm, s0 + i)}, joint {names[j]}: position {qb[i, j]:.4f} rad "
                                 f"outside [{lower[j]:.4f}, {upper[j]:.4f}]")
        dt = np.diff(tb)
        dq = np.diff(qb, axis=0)
        if len(dt) and dt.min() < 0 and "time" not in found:
            i = int(np.argmin(dt))
            found["time"] = (f"{_where(arm, s0 + i + 1)}: time goes backwards ({tb[i]:.6f} -> "
                             f"{tb[i + 1]:.6f} s)")
        step = np.abs(dq)
        max_step_seen = max(max_step_seen, float(step.max(initial=0.0)))
        jump = (step > max_step) | ((dt[:, None] <= 0) & (step > 1e-9))
        if jump.any() and "jump" not in found:
            i, j = np.argwhere(jump)[0]
            found["jump"] = (f"{_where(arm, s0 + i + 1)}, joint {names[j]}: jump of {step[i, j]:.4f} rad "
                             f"in {dt[i] * 1000:.2f} ms (bound {max_step} rad per sample)")
        # velocities and accelerations by divided differences
        pos = dt > 0
        v = np.zeros_like(dq)
        v[pos] = dq[pos] / dt[pos, None]
        rv = np.abs(v) / vlim
        max_rv = max(max_rv, float(rv.max(initial=0.0)))
        badv = rv > 1.0 + limit_tol
        if badv.any() and "velocity" not in found:
            i, j = np.argwhere(badv)[0]
            found["velocity"] = (f"{_where(arm, s0 + i + 1)}, joint {names[j]}: velocity {v[i, j]:.4f} "
                                 f"rad/s beyond the limit {vlim[j]:.4f} rad/s (+{limit_tol:.0%})")
        if len(dt) >= 2:
            span = dt[:-1] + dt[1:]
            ok = span > 0
            acc = np.zeros((len(span), q.shape[1]))
            acc[ok] = 2.0 * (v[1:][ok] - v[:-1][ok]) / span[ok, None]
            ra = np.abs(acc) / alim
            max_ra = max(max_ra, float(ra.max(initial=0.0)))
            bada = ra > 1.0 + limit_tol
            if bada.any() and "acceleration" not in found:
                i, j = np.argwhere(bada)[0]
                found["acceleration"] = (
                    f"{_where(arm, s0 + i + 1)}, joint {names[j]}: acceleration {acc[i, j]:.3f} "
                    f"rad/s^2 beyond the limit {alim[j]:.3f} rad/s^2 (+{limit_tol:.0%})")
    info["position_margin_rad"] = margin
    info["max_step_rad"] = max_step_seen
    info["max_velocity_ratio"] = max_rv
    info["max_accel_ratio"] = max_ra
    return [found[k] for k in ("position", "time", "jump", "velocity", "acceleration") if k in found]


def _tip_positions(robot: Any, q: np.ndarray) -> np.ndarray:
    """Pen-tip positions (T, 3) in the base frame by FK, block by block (FK's (T, 4, 4) poses of a
    mural's millions of samples would be gigabytes)."""
    tip = np.empty((len(q), 3))
    for s0 in range(0, len(q), _BLOCK):
        tip[s0 : s0 + _BLOCK] = np.asarray(robot.fk(q[s0 : s0 + _BLOCK]), float)[:, :3, 3]
    return tip


def _stroke_distance(points: np.ndarray, curve: np.ndarray, tol: float) -> np.ndarray:
    """Distance of each pen-down sample to its stroke's curve (same units), exact wherever it is
    above ``tol`` and for the largest one.

    The samples run along the curve in order, so :func:`ordered_distance` (O(M), an upper bound)
    answers most of them; the k-d tree search (:func:`polyline_distance`, exact) redoes those whose
    bound is above ``tol`` or in the top percent. If the largest exact one is below that cut, the
    maximum might hide among the bounds, and every sample is searched exactly.
    """
    if len(points) < 1000 or len(curve) < 2:
        return polyline_distance(points, curve)
    d = ordered_distance(points, curve, 16)
    cut = min(tol, float(np.quantile(d, 0.99)))
    sel = np.flatnonzero(d > cut)
    if len(sel):
        d[sel] = polyline_distance(points[sel], curve)
    if not len(sel) or d[sel].max() < cut:
        return polyline_distance(points, curve)
    return d


def _check_path(arm: ArmTrajectory, tip: np.ndarray, curves: Sequence[np.ndarray], tol_mm: float,
                info: dict[str, Any]) -> list[str]:
    """Pen-down samples against the planned curve of their stroke."""
    out: list[str] = []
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
        d = _stroke_distance(np.ascontiguousarray(tip[idx]), np.ascontiguousarray(c), tol_mm * 1e-3) * 1000.0
        k = int(np.argmax(d))
        dev = max(dev, float(d[k]))
        n_bad += int(np.count_nonzero(d > tol_mm))
        if d[k] > tol_mm and (worst is None or d[k] > worst[0]):
            worst = (float(d[k]), int(idx[k]), stroke)
    if worst is not None:
        out.append(f"{_where(arm, worst[1])}: pen tip {worst[0]:.3f} mm from the planned curve of stroke "
                   f"{worst[2]} (tolerance {tol_mm} mm; {n_bad} samples beyond it)")
    info["max_deviation_mm"] = dev
    return out


def _check_contact(arm: ArmTrajectory, tip: np.ndarray, tol_mm: float, info: dict[str, Any]) -> list[str]:
    """Outside pen-down segments the tip stays off the canvas; approach and lift reach it, not below."""
    out: list[str] = []
    kind = np.zeros(len(tip), np.int8)  # 0 must be clear, 1 may touch (approach/lift), 2 pen down
    for s in arm.segments:
        if s.kind in ("approach", "lift"):
            kind[s.i0 : s.i1 + 1] = np.maximum(kind[s.i0 : s.i1 + 1], 1)
    for s in arm.segments:
        if s.pen:
            kind[s.i0 : s.i1 + 1] = 2
    kind[np.asarray(arm.pen) == 1] = 2
    w, h = arm.canvas_size_mm if arm.canvas_size_mm is not None else (np.inf, np.inf)
    base_idx = np.asarray(arm.base_pose_index)
    clearance = np.inf
    hit_at = sink_at = None
    for s0, s1 in _blocks(len(tip), 0):
        C = arm.canvas_in_base[base_idx[s0:s1]]
        rel = tip[s0:s1] - C[:, :3, 3]
        xmm = np.einsum("ij,ij->i", rel, C[:, :3, 0]) * 1000.0
        ymm = np.einsum("ij,ij->i", rel, C[:, :3, 1]) * 1000.0
        zmm = np.einsum("ij,ij->i", rel, C[:, :3, 2]) * 1000.0
        kb = kind[s0:s1]
        over = (xmm >= -tol_mm) & (xmm <= w + tol_mm) & (ymm >= -tol_mm) & (ymm <= h + tol_mm)
        clear = over & (kb == 0)
        if clear.any():
            clearance = min(clearance, float(zmm[clear].min()))
        hit = clear & (zmm <= tol_mm)
        if hit.any() and hit_at is None:
            i = int(np.flatnonzero(hit)[0])
            hit_at = (s0 + i, zmm[i], xmm[i], ymm[i])
        sink = over & (kb == 1) & (zmm < -tol_mm)
        if sink.any() and sink_at is None:
            i = int(np.flatnonzero(sink)[0])
            sink_at = (s0 + i, zmm[i])
    info["min_clearance_mm"] = clearance
    if hit_at is not None:
        i, z, x, y = hit_at
        seg = next((s.kind for s in arm.segments if s.i0 <= i <= s.i1), "?")
        out.append(f"{_where(arm, i)}: pen tip {z:.3f} mm from the canvas at ({x:.1f}, "
                   f"{y:.1f}) mm during a {seg} segment (pen up; contact within {tol_mm} mm)")
    if sink_at is not None:
        out.append(f"{_where(arm, sink_at[0])}: pen tip {-sink_at[1]:.3f} mm below the canvas surface while "
                   f"approaching or lifting")
    return out


def _check_arm(arm: ArmTrajectory, robot: Any, curves: Sequence[np.ndarray] | None, tol_mm: float,
               limit_tol: float, max_step: float) -> tuple[dict[str, Any], list[str]]:
    t, q = np.asarray(arm.t, float), np.asarray(arm.q, float)
    lower = np.asarray(robot.lower, float)
    info: dict[str, Any] = {"samples": len(t)}
    if q.ndim != 2 or q.shape[1] != len(lower) or len(t) != len(q):
        return info, [f"arm {arm.arm}: q has shape {q.shape}, expected ({len(t)}, {len(lower)})"]
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(q).all(axis=1) | ~np.isfinite(t))[0])
        return info, [f"{_where(arm, min(i, len(t) - 1))}: non-finite sample"]
    out = _check_limits(arm, robot, t, q, limit_tol, max_step, info)
    tip = _tip_positions(robot, q)  # geometry: FK of every sample
    out += _check_path(arm, tip, arm.planned if curves is None else curves, tol_mm, info)
    if arm.canvas_in_base is not None:
        out += _check_contact(arm, tip, tol_mm, info)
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
    def check(name: str) -> tuple[dict[str, Any], list[str]]:
        curves = None if planned_curves is None else planned_curves.get(name)
        return _check_arm(plan.arms[name], _robot_for(robots, name), curves, tolerance_mm, limit_tol, max_step_rad)

    # the arms are checked on threads (their FK and distance kernels release the GIL), reported in order
    names = list(plan.arms)
    for name, (info, errs) in zip(names, map_threads(check, names), strict=True):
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
