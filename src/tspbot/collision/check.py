"""The collision gate: minimum distances along whole timelines, with a bound between samples.

:func:`arm_timeline` turns one arm's joint samples into capsule end points in the world plus, per
sample and capsule, an inflation that covers everything the body can do until the next sample (the
joint steps times each joint's lever arm, the base's motion, and the spline's bulge between samples).
:func:`check_plan` runs three pair classes over a :class:`~tspbot.motion.MotionPlan` on one shared time
grid — ``self`` (non-adjacent links and tool of one arm), ``environment`` (every body against the table,
walls, floor, docks, dock pens and the mobile base) and ``arm-arm`` — and reports, per class, the
minimum distance with where it occurs; anything below the cell's safety margin is a violation.

What it does not model: meshes (capsules and boxes are conservative hulls of the vendors' published
dimensions, see ``tspbot/data/robots/collision.toml``), cables and hoses, the gripper's fingers in
between their open and closed envelopes, and deflection under load.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _fk, _kernels
from .geometry import CLOSED, OPEN, ArmBodies, CollisionModel

__all__ = [
    "ArmTimeline",
    "CollisionReport",
    "arm_timeline",
    "chain_arrays",
    "check_plan",
    "clearance",
    "PAIR_CLASSES",
]

PAIR_CLASSES = ("self", "environment", "arm-arm")
_OFF = -1e9  # inflation that switches a capsule off (its distance becomes huge)
DEFAULT_DT = 0.01


@dataclass
class ArmTimeline:
    """One arm's bodies sampled on a time grid.

    Attributes
    ----------
    arm : str
    t : ndarray (T,)
    points : ndarray (T, L, 2, 3)
        Capsule end points in the world (m).
    local_points : ndarray (T, L, 2, 3) or None
        The same in the arm's own base frame (mobile arms, for the body that rides with them).
    inflation : ndarray (T, L)
        Motion bound to the next sample (m); ``_OFF`` where the capsule does not exist (a gripper state).
    context : ndarray (T,), int
        Dock index during a tool change at that dock (its holder and pen may touch the tool), else -1.
    """

    arm: str
    bodies: ArmBodies
    t: np.ndarray
    points: np.ndarray
    inflation: np.ndarray
    context: np.ndarray
    local_points: np.ndarray | None = None


@dataclass
class CollisionReport:
    """What :func:`check_plan` measured.

    Attributes
    ----------
    ok : bool
    margin_mm : float
    classes : dict
        Per pair class (``self``, ``environment``, ``arm-arm``): ``min_mm`` (smallest distance between
        bodies, inflation included, mm), ``t`` (s), ``arms``, ``bodies`` (the two names) — or None where
        the class has no pairs.
    violations : list of str
        One line per stretch of samples below the margin: time, arm(s), the two bodies, the distance.
    samples : int
        Time samples checked (per arm).
    dt : float
    cpu_s, wall_s : float
    """

    ok: bool
    margin_mm: float
    classes: dict[str, Any] = field(default_factory=dict)
    violations: list[str] = field(default_factory=list)
    samples: int = 0
    dt: float = DEFAULT_DT
    cpu_s: float = 0.0
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "margin_mm": self.margin_mm,
            "classes": self.classes,
            "violations": self.violations[:20],
            "n_violations": len(self.violations),
            "samples": self.samples,
            "dt_s": self.dt,
            "cpu_s": round(self.cpu_s, 3),
            "wall_s": round(self.wall_s, 3),
        }


# ------------------------------------------------------------------------------------------- kinematics
def chain_arrays(robot: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pre (dof, 4, 4), axes (dof, 3), tip (4, 4)) of the robot's URDF chain for :func:`_fk.capsule_points`."""
    cached = getattr(robot, "_collision_chain", None)
    if cached is not None:
        return cached
    pre, axes = [], []
    acc = np.eye(4)
    for cj in robot._chain:
        acc = acc @ cj.origin
        if cj.kind in ("revolute", "continuous"):
            pre.append(acc)
            axes.append(np.asarray(cj.axis, float) / np.linalg.norm(cj.axis))
            acc = np.eye(4)
    out = (np.ascontiguousarray(pre), np.ascontiguousarray(axes), np.ascontiguousarray(acc))
    object.__setattr__(robot, "_collision_chain", out)
    return out


def capsule_points(
    robot: Any,
    bodies: ArmBodies,
    q: np.ndarray,
    base: np.ndarray,
    base_idx: np.ndarray | None = None,
) -> np.ndarray:
    """Capsule end points ``(T, L, 2, 3)`` in the world for joint samples ``q (T, dof)``.

    ``base`` is one (4, 4) base pose or (R, 4, 4) with ``base_idx (T,)`` choosing one per sample.
    """
    q = np.ascontiguousarray(np.asarray(q, float).reshape(-1, robot.dof))
    B = np.asarray(base, float).reshape(-1, 4, 4)
    idx = (
        np.zeros(len(q), np.int64) if base_idx is None else np.ascontiguousarray(base_idx, np.int64)
    )
    pre, axes, tip = chain_arrays(robot)
    return _fk.capsule_points(
        q,
        pre,
        axes,
        tip,
        np.ascontiguousarray(B),
        idx,
        bodies.frames.astype(np.int64),
        np.ascontiguousarray(bodies.local),
    )


def _states(traj: Any, t: np.ndarray, gripper: str) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: fingers state (OPEN / CLOSED) and whether a pen is held."""
    if gripper == "fixed":
        return np.full(len(t), CLOSED, np.int8), np.ones(len(t), bool)
    fingers = np.full(len(t), OPEN, np.int8)
    pen = np.zeros(len(t), bool)
    for ev in sorted(traj.gripper, key=lambda e: e.t):
        after = t >= ev.t - 1e-9
        fingers[after] = CLOSED if ev.command == "closed" else OPEN
        pen[after] = ev.command in ("half", "closed")
    return fingers, pen


def _switch_off(bodies: ArmBodies, infl: np.ndarray, fingers: np.ndarray, pen: np.ndarray) -> None:
    """Switch off (in place, by inflation) the capsules that do not exist at a sample: the finger
    envelope the gripper is not in, the pen when none is held."""
    for li, st in enumerate(bodies.states):
        gone = {"open": fingers != OPEN, "closed": fingers != CLOSED, "pen": ~pen}.get(st)
        if gone is not None:
            infl[gone, li] = _OFF


def arm_timeline(
    traj: Any,
    robot: Any,
    bodies: ArmBodies,
    model: CollisionModel,
    cell_docks: list[Any],
    t: np.ndarray,
    *,
    gripper: str,
    base_world: np.ndarray,
) -> ArmTimeline:
    """Sample one :class:`~tspbot.motion.ArmTrajectory` at times ``t`` and build its capsule timeline."""
    dt = float(t[1] - t[0]) if len(t) > 1 else DEFAULT_DT
    T_end = traj.duration
    t_first = float(traj.t[0]) if len(traj.t) else 0.0
    tt = np.clip(t, t_first, T_end)  # before its first sample / after its last an arm holds still
    q = _hermite(traj, tt)
    # base pose per sample (the trajectory's per-region world poses, else the cell's): the region's,
    # blended between regions during a base move
    bp = np.asarray(traj.base_poses if traj.base_poses is not None else base_world[None], float)
    segs = traj.segments
    seg_idx = traj._segment_at(tt) if segs else np.zeros(len(t), np.int64)
    seg_region = np.array([s.region for s in segs] or [0], np.int64)
    region = seg_region[seg_idx]
    bases = bp[np.minimum(region, len(bp) - 1)].copy()
    frac = np.zeros(len(t))
    nxt = region.copy()
    for k, s in enumerate(segs):
        if s.kind == "base_move" and s.t1 > s.t0:
            later = [x.region for x in segs[k + 1 :] if x.region != s.region]
            if later:
                m = np.flatnonzero(seg_idx == k)
                nxt[m] = later[0]
                frac[m] = np.clip((tt[m] - s.t0) / (s.t1 - s.t0), 0.0, 1.0)
    moving = frac > 0
    if moving.any():
        B1 = bp[np.minimum(nxt[moving], len(bp) - 1)]
        bases[moving, :3, 3] = (1 - frac[moving, None]) * bases[moving, :3, 3] + frac[
            moving, None
        ] * B1[:, :3, 3]
    pts = capsule_points(robot, bodies, q, bases, np.arange(len(t)))
    local_pts = None
    if any(b.kind == "mobile_base" and b.arm == bodies.arm for b in model.boxes):
        local_pts = capsule_points(robot, bodies, q, np.eye(4))
    # the plan keeps |q''| within accel_scale * amax (the validator checks it, 5 % tolerance): between
    # grid samples its curve strays from the chord by at most |q''| dt^2 / 8 per joint
    amax = np.asarray(robot.amax, float) * float(getattr(traj, "accel_scale", 1.0)) * 1.05
    cushion = (amax[:, None] * bodies.lever).sum(axis=0) * dt * dt / 8.0
    infl = motion_bound(bodies, pts, q, cushion)
    _switch_off(bodies, infl, *_states(traj, tt, gripper))
    # tool changes: which dock (the one of the segment's pen, of this arm)
    docks = getattr(traj, "docks", {}) or {}
    seg_ctx = np.full(max(len(segs), 1), -1, np.int64)
    ctx = -1
    for k, s in enumerate(segs):
        if s.kind == "toolchange" and s.layer is not None:
            ctx = docks.get(s.layer, _dock_index(cell_docks, traj.arm, s.layer))
        elif s.kind != "wait":  # a wait inside a tool change stays where it is, gripper and all
            ctx = -1
        seg_ctx[k] = ctx
    context = seg_ctx[seg_idx]
    return ArmTimeline(traj.arm, bodies, t, pts, infl, context, local_pts)


def _dock_index(docks: list[Any], arm: str, pen: str) -> int:
    """Index of the dock named after ``pen`` used by ``arm`` (slot-numbered docks come with the plan)."""
    for k, d in enumerate(docks):
        if d.arm == arm and isinstance(d.pen, str) and d.pen == pen:
            return k
    return -1


def motion_bound(
    bodies: ArmBodies, pts: np.ndarray, q: np.ndarray, cushion: np.ndarray | None = None
) -> np.ndarray:
    """Inflation ``(T, L)`` (m) covering each capsule's motion until the next sample (see ``_fk``)."""
    n_j = np.where(bodies.frames >= 0, np.minimum(bodies.frames, q.shape[1]), q.shape[1]).astype(
        np.int64
    )
    cush = np.zeros(len(bodies.capsules)) if cushion is None else np.asarray(cushion, float)
    return _fk.motion_bound(
        pts,
        np.ascontiguousarray(q, dtype=float),
        bodies.radius,
        n_j,
        bodies.lever.max(axis=0),
        cush,
    )


def _hermite(traj: Any, t: np.ndarray) -> np.ndarray:
    """Joint values at times ``t`` (within the trajectory's span): cubic Hermite through its samples,
    as :meth:`~tspbot.motion.ArmTrajectory.resample` (and the exporters) interpolate it."""
    from scipy.interpolate import CubicHermiteSpline

    keep = np.concatenate([[True], np.diff(traj.t) > 0])
    if keep.sum() < 2:
        return np.ascontiguousarray(np.repeat(np.asarray(traj.q[:1], float), len(t), 0))
    spl = CubicHermiteSpline(traj.t[keep], traj.q[keep], traj.qd[keep], axis=0)
    return np.ascontiguousarray(spl(t))


def _box_arrays(boxes: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    C = np.array([b.pose[:3, 3] for b in boxes], float).reshape(-1, 3)
    R = np.array([b.pose[:3, :3] for b in boxes], float).reshape(-1, 3, 3)
    H = np.array([b.half for b in boxes], float).reshape(-1, 3)
    return np.ascontiguousarray(C), np.ascontiguousarray(R), np.ascontiguousarray(H)


def env_pairs(
    model: CollisionModel, bodies: ArmBodies, boxes: list[Any], *, dock: int = -1
) -> np.ndarray:
    """(capsule, box) pairs of one arm against ``boxes``, without the allowed contacts.

    The base link (joint 0) may touch what its arm is mounted on; during a tool change at ``dock`` the
    tool capsules may touch that dock's holder and pen.
    """
    mounted = model.mounted.get(bodies.arm, set())
    out = []
    for li, c in enumerate(bodies.capsules):
        for bi, b in enumerate(boxes):
            if c.joint == 0 and b.name in mounted:
                continue
            if c.tool and dock >= 0 and b.dock == dock and b.kind in ("holder", "dock_pen"):
                continue
            out.append((li, bi))
    return np.array(out, np.int64).reshape(-1, 2)


_CHUNK = 8192  # samples per chunk of the environment pass
# Pairs whose boxes are further apart than this in a chunk are not computed there: they cannot be
# below the margin, and a class minimum above it is reported as found among the nearer pairs.
_CULL_M = 0.10


def _obb_aabb(C: np.ndarray, R: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ext = np.einsum("bij,bj->bi", np.abs(R), H)
    return C - ext, C + ext


def _aabb_gap(lo_a, hi_a, lo_b, hi_b) -> np.ndarray:
    g = np.maximum(0.0, np.maximum(lo_a - hi_b, lo_b - hi_a))
    return np.sqrt((g * g).sum(axis=-1))


def _self_min(tl: ArmTimeline) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: least distance between the arm's self pairs and the pair index (chunk-culled)."""
    b = tl.bodies
    n = len(tl.t)
    d = np.full(n, np.inf)
    k = np.zeros(n, np.int64)
    boxes_c = _fk.chunk_aabb(tl.points, b.radius, tl.inflation, _CHUNK)
    sp = b.self_pairs
    for ci, c0 in enumerate(range(0, n, _CHUNK)):
        c1 = min(n, c0 + _CHUNK)
        lo, hi = boxes_c[ci, :, 0], boxes_c[ci, :, 1]
        near = np.flatnonzero(_aabb_gap(lo[sp[:, 0]], hi[sp[:, 0]], lo[sp[:, 1]], hi[sp[:, 1]]) < _CULL_M)
        if len(near) == 0:
            continue
        P, infl = tl.points[c0:c1], tl.inflation[c0:c1]
        dd, kk = _kernels.pairs_min(P, b.radius, infl, P, b.radius, infl, np.ascontiguousarray(sp[near]))
        d[c0:c1], k[c0:c1] = dd, near[kk]
    return d, k


def _env_min(model: CollisionModel, tl: ArmTimeline) -> tuple[np.ndarray, np.ndarray, list[Any]]:
    """Per sample: min distance to the environment, the box index, the capsule index."""
    n = len(tl.t)
    world = [b for b in model.boxes if b.kind != "mobile_base"]
    riding = [b for b in model.boxes if b.kind == "mobile_base" and b.arm == tl.arm]
    d = np.full(n, np.inf)
    cap = np.full(n, -1, np.int64)
    box = np.full(n, -1, np.int64)
    C, R, H = _box_arrays(world)
    ra = tl.bodies.radius
    if world:
        # Pairs that are never allowed, and those a tool change allows (the tool with its dock): the
        # latter are recomputed without the allowed ones only where such a sample's nearest pair is an
        # allowed one. Chunks of samples drop the pairs whose bounding boxes are far apart there.
        everything = env_pairs(model, tl.bodies, world)
        allowed_any = np.array([tl.bodies.capsules[c].tool and world[b].kind in ("holder", "dock_pen")
                                for c, b in everything], bool)
        box_lo, box_hi = _obb_aabb(C, R, H)
        boxes_c = _fk.chunk_aabb(tl.points, ra, tl.inflation, _CHUNK)
        for ci, c0 in enumerate(range(0, n, _CHUNK)):
            c1 = min(n, c0 + _CHUNK)
            lo, hi = boxes_c[ci, :, 0], boxes_c[ci, :, 1]
            gap = _aabb_gap(lo[everything[:, 0]], hi[everything[:, 0]], box_lo[everything[:, 1]],
                            box_hi[everything[:, 1]])
            near = gap < _CULL_M
            for pairs in (everything[near & ~allowed_any], everything[near & allowed_any]):
                if len(pairs) == 0:
                    continue
                dd, kk = _kernels.boxes_min(tl.points[c0:c1], ra, tl.inflation[c0:c1], C, R, H, pairs)
                sl = slice(c0, c1)
                better = dd < d[sl]
                d[sl][better] = dd[better]
                cap[sl][better] = pairs[kk[better], 0]
                box[sl][better] = pairs[kk[better], 1]
        ctx_box = np.array([world[b].dock for b in range(len(world))]) if world else np.zeros(0, int)
        hit = np.flatnonzero((tl.context >= 0) & (box >= 0))
        hit = hit[ctx_box[box[hit]] == tl.context[hit]] if len(hit) else hit
        for ctx in np.unique(tl.context[hit]):
            m = hit[tl.context[hit] == ctx]
            pairs = env_pairs(model, tl.bodies, world, dock=int(ctx))
            dd, kk = _kernels.boxes_min(np.ascontiguousarray(tl.points[m]), ra,
                                        np.ascontiguousarray(tl.inflation[m]), C, R, H, pairs)
            d[m], cap[m], box[m] = dd, pairs[kk, 0], pairs[kk, 1]
    if riding and tl.local_points is not None:
        C2, R2, H2 = _box_arrays(riding)
        pairs = env_pairs(model, tl.bodies, riding)
        if len(pairs):
            dd, kk = _kernels.boxes_min(tl.local_points, ra, tl.inflation, C2, R2, H2, pairs)
            better = dd < d
            d[better] = dd[better]
            cap[better] = pairs[kk[better], 0]
            box[better] = pairs[kk[better], 1] + len(world)
    return d, np.stack([cap, box], 1), world + riding


def _runs(bad: np.ndarray) -> list[np.ndarray]:
    idx = np.flatnonzero(bad)
    if len(idx) == 0:
        return []
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)


def check_timelines(
    model: CollisionModel, timelines: list[ArmTimeline], *, margin_m: float | None = None
) -> CollisionReport:
    """Collision check of arm timelines sampled on one grid (see :func:`check_plan`)."""
    w0, c0 = time.perf_counter(), time.process_time()
    margin = model.margin_m if margin_m is None else float(margin_m)
    rep = CollisionReport(
        ok=True,
        margin_mm=margin * 1000.0,
        samples=len(timelines[0].t) if timelines else 0,
        dt=float(timelines[0].t[1] - timelines[0].t[0])
        if timelines and len(timelines[0].t) > 1
        else DEFAULT_DT,
    )
    found: dict[str, list[tuple[float, float, str, str, str]]] = {c: [] for c in PAIR_CLASSES}

    def record(cls: str, d: np.ndarray, t: np.ndarray, arms: str, name: Any) -> None:
        """The class minimum and one line per stretch below the margin; ``name(j)``: the two bodies
        nearest at sample j (looked up only for the samples reported)."""
        if len(d) == 0:
            return
        k = int(np.argmin(d))
        found[cls].append((float(d[k]), float(t[k]), arms, *name(k)))
        for run in _runs(d < margin):
            j = run[int(np.argmin(d[run]))]
            a, b = name(j)
            rep.violations.append(
                f"t = {t[j]:.2f} s: {arms}: {a} and {b} are {d[j] * 1000:.1f} mm apart "
                f"(safety margin {margin * 1000:g} mm)"
            )

    for tl in timelines:
        b = tl.bodies
        if len(b.self_pairs):
            d, k = _self_min(tl)
            record("self", d, tl.t, f"arm {tl.arm}",
                   lambda j, b=b, k=k: (b.capsules[b.self_pairs[k[j], 0]].name,
                                        b.capsules[b.self_pairs[k[j], 1]].name))
        d, ck, boxes = _env_min(model, tl)
        ok = np.isfinite(d)
        if ok.any():
            record("environment", np.where(ok, d, np.inf), tl.t, f"arm {tl.arm}",
                   lambda j, b=b, ck=ck, boxes=boxes: (
                       b.capsules[ck[j, 0]].name if ck[j, 0] >= 0 else "-",
                       boxes[ck[j, 1]].name if ck[j, 1] >= 0 else "-"))
    for i in range(len(timelines)):
        for j in range(i + 1, len(timelines)):
            A, B = timelines[i], timelines[j]
            la, lb = len(A.bodies.capsules), len(B.bodies.capsules)
            pairs = np.array([(x, y) for x in range(la) for y in range(lb)], np.int64)
            d, k = _kernels.pairs_min(
                A.points,
                A.bodies.radius,
                A.inflation,
                B.points,
                B.bodies.radius,
                B.inflation,
                pairs,
            )
            record("arm-arm", d, A.t, f"arms {A.arm} and {B.arm}",
                   lambda j, A=A, B=B, k=k, pairs=pairs: (
                       f"{A.arm} {A.bodies.capsules[pairs[k[j], 0]].name}",
                       f"{B.arm} {B.bodies.capsules[pairs[k[j], 1]].name}"))
    for cls in PAIR_CLASSES:
        if found[cls]:
            d, t, arms, a, b = min(found[cls])
            rep.classes[cls] = {
                "min_mm": round(d * 1000.0, 2),
                "t": round(t, 3),
                "arms": arms,
                "bodies": [a, b],
            }
        else:
            rep.classes[cls] = None
    rep.violations.sort(key=lambda s: float(s.split()[2]))
    rep.ok = not rep.violations
    rep.wall_s = time.perf_counter() - w0
    rep.cpu_s = time.process_time() - c0
    return rep


def plan_timelines(
    plan: Any, cell: Any, robots: dict[str, Any], model: CollisionModel, *, dt: float = DEFAULT_DT
) -> list[ArmTimeline]:
    """Every arm of ``plan`` on one time grid of step ``dt`` (s)."""
    T = plan.duration
    n = max(int(np.ceil(T / dt)), 1)
    t = np.arange(n + 1) * dt
    out = []
    for name, traj in plan.arms.items():
        out.append(
            arm_timeline(
                traj,
                robots[name],
                model.arms[name],
                model,
                list(cell.docks),
                t,
                gripper=cell.tool.gripper,
                base_world=model.bases[name],
            )
        )
    return out


def check_plan(
    plan: Any,
    cell: Any,
    robots: dict[str, Any],
    *,
    model: CollisionModel | None = None,
    dt: float = DEFAULT_DT,
    margin_mm: float | None = None,
) -> CollisionReport:
    """Minimum distances of a :class:`~tspbot.motion.MotionPlan` in its cell, against the safety margin.

    Parameters
    ----------
    plan : MotionPlan
    cell : Cell
    robots : mapping arm -> RobotModel
    model : CollisionModel, optional
        Default :func:`~tspbot.collision.collision_model` of the cell.
    dt : float
        Time grid (s); the inflation covers the motion between grid points.
    margin_mm : float, optional
        Default the cell's ``safety_margin_mm``.
    """
    from .geometry import collision_model

    model = model or collision_model(cell, robots)
    tls = plan_timelines(plan, cell, robots, model, dt=dt)
    return check_timelines(model, tls, margin_m=None if margin_mm is None else margin_mm * 1e-3)


def clearance(
    model: CollisionModel,
    robot: Any,
    arm: str,
    q: np.ndarray,
    *,
    base: np.ndarray | None = None,
    pen: bool = True,
    fingers: int = CLOSED,
    dock: int = -1,
    path: bool = True,
) -> np.ndarray:
    """Smallest distance (m) of one arm to itself and the environment at each of ``q (N, dof)``.

    For planning: ranks IK branches and checks moves before they go into a plan (the gate checks the
    final plan again, the other arm and a mobile base's body included). ``pen``, ``fingers``: what
    the gripper holds; ``dock``: the dock whose holder and pen the tool may touch.
    """
    bodies = model.arms[arm]
    B = model.bases[arm] if base is None else base
    pts = capsule_points(robot, bodies, q, B)
    n = len(pts)
    infl = np.zeros((n, len(bodies.capsules)))
    if path and len(q) > 1:
        infl = motion_bound(bodies, pts, np.asarray(q, float))
    _switch_off(bodies, infl, np.full(n, fingers), np.full(n, bool(pen)))
    d = np.full(n, np.inf)
    if len(bodies.self_pairs):
        d = np.minimum(
            d,
            _kernels.pairs_min(
                pts, bodies.radius, infl, pts, bodies.radius, infl, bodies.self_pairs
            )[0],
        )
    world = [b for b in model.boxes if b.kind != "mobile_base"]
    pairs = env_pairs(model, bodies, world, dock=dock)
    if len(pairs):
        C, R, H = _box_arrays(world)
        d = np.minimum(d, _kernels.boxes_min(pts, bodies.radius, infl, C, R, H, pairs)[0])
    return d
