"""The collision gate: minimum distances along whole timelines, with a bound between samples.

:func:`arm_samples` samples one arm's trajectory on the gate's grid (joints, base pose, gripper state,
tool-change dock); per sample and capsule an inflation covers everything the body can do until the next
sample (the joint steps times each joint's lever arm, the base's motion, and the spline's bulge between
samples). :func:`check_plan` runs three pair classes over a :class:`~tspbot.motion.MotionPlan` on one
shared time grid — ``self`` (non-adjacent links and tool of one arm), ``environment`` (every body
against the table, walls, floor, docks, dock pens and the mobile base) and ``arm-arm`` — and reports,
per class, the minimum distance with where it occurs; anything below the cell's safety margin is a
violation.

The check streams (``_stream``): capsules, bounds and distances are computed block by block from the
joint samples, never as whole-timeline arrays. :func:`arm_timeline` / :func:`plan_timelines` still build
those arrays for callers that need them (swept volumes of the concurrent scheduler), and
:func:`check_timelines` checks them with the same kernels; :func:`check_timelines_ref` is the plain
reference both are tested against.

What it does not model: meshes (capsules and boxes are conservative hulls of the vendors' published
dimensions, see ``tspbot/data/robots/collision.toml``), cables and hoses, the gripper's fingers in
between their open and closed envelopes, and deflection under load.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot._threads import map_threads

from . import _fk, _kernels, _stream
from .geometry import CLOSED, OPEN, ArmBodies, CollisionModel

__all__ = [
    "PAIR_CLASSES",
    "ArmSamples",
    "ArmTimeline",
    "CollisionReport",
    "arm_samples",
    "arm_timeline",
    "chain_arrays",
    "check_plan",
    "check_samples",
    "check_timelines",
    "check_timelines_ref",
    "clearance",
    "plan_timelines",
]

PAIR_CLASSES = ("self", "environment", "arm-arm")
_OFF = _stream.OFF  # inflation that switches a capsule off (its distance becomes huge)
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


@dataclass
class ArmSamples:
    """One arm's joint samples on the check's grid, before any kinematics: what the streamed check
    (:func:`check_samples`) reads.

    Attributes
    ----------
    q : ndarray (T, dof)
        Joints (rad).
    bases : ndarray (B, 4, 4)
        Base poses in the world; ``base_idx (T,)`` picks one per sample.
    fingers : ndarray (T,) int8
        Gripper state (``OPEN`` / ``CLOSED``); ``pen (T,)`` bool: a pen is held.
    context : ndarray (T,) int
        Dock of the tool change at each sample (its holder and pen may touch the tool), else -1.
    cushion : ndarray (L,)
        Per capsule, the spline's own curve between samples (m), added to the motion bound.
    riding : bool
        Whether a box rides with the arm (a mobile base): its pairs need the end points in the arm's
        own base frame.
    """

    q: np.ndarray
    bases: np.ndarray
    base_idx: np.ndarray
    fingers: np.ndarray
    pen: np.ndarray
    context: np.ndarray
    cushion: np.ndarray
    riding: bool


def arm_samples(
    traj: Any,
    robot: Any,
    bodies: ArmBodies,
    model: CollisionModel,
    cell_docks: list[Any],
    t: np.ndarray,
    *,
    gripper: str,
    base_world: np.ndarray,
) -> ArmSamples:
    """Joints, base pose, gripper state and tool-change dock of one arm at times ``t``."""
    dt = float(t[1] - t[0]) if len(t) > 1 else DEFAULT_DT
    T_end = traj.duration
    t_first = float(traj.t[0]) if len(traj.t) else 0.0
    tt = np.clip(t, t_first, T_end)  # before its first sample / after its last an arm holds still
    q = _joints_at(traj, tt)
    # base pose per sample (the trajectory's per-region world poses, else the cell's): the region's,
    # blended between regions during a base move (one pose per moving sample, after the regions')
    bp = np.asarray(traj.base_poses if traj.base_poses is not None else base_world[None], float)
    segs = traj.segments
    seg_idx = traj._segment_at(tt) if segs else np.zeros(len(t), np.int64)
    seg_region = np.array([s.region for s in segs] or [0], np.int64)
    region = seg_region[seg_idx]
    idx = np.minimum(region, len(bp) - 1).astype(np.int64)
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
    bases = bp
    if moving.any():
        blend = bp[idx[moving]].copy()
        B1 = bp[np.minimum(nxt[moving], len(bp) - 1)]
        blend[:, :3, 3] = (1 - frac[moving, None]) * blend[:, :3, 3] + frac[moving, None] * B1[:, :3, 3]
        bases = np.concatenate([bp, blend])
        idx[moving] = len(bp) + np.arange(int(moving.sum()))
    # the plan keeps |q''| within accel_scale * amax (the validator checks it, 5 % tolerance): between
    # grid samples its curve strays from the chord by at most |q''| dt^2 / 8 per joint
    amax = np.asarray(robot.amax, float) * float(getattr(traj, "accel_scale", 1.0)) * 1.05
    cushion = (amax[:, None] * bodies.lever).sum(axis=0) * dt * dt / 8.0
    fingers, pen = _states(traj, tt, gripper)
    # tool changes: which dock (the one of the segment's pen, of this arm)
    docks = getattr(traj, "docks", {}) or {}
    seg_ctx = np.full(max(len(segs), 1), -1, np.int64)
    ctx = -1
    for k, s in enumerate(segs):
        if s.kind == "toolchange" and getattr(s, "dock", -1) >= 0:
            ctx = s.dock  # the planner says which dock (a spare pen's, say)
        elif s.kind == "toolchange" and s.layer is not None:
            ctx = docks.get(s.layer, _dock_index(cell_docks, traj.arm, s.layer))
        elif s.kind != "wait":  # a wait inside a tool change stays where it is, gripper and all
            ctx = -1
        seg_ctx[k] = ctx
    riding = any(b.kind == "mobile_base" and b.arm == bodies.arm for b in model.boxes)
    return ArmSamples(q, np.ascontiguousarray(bases), idx, fingers, pen, seg_ctx[seg_idx], cushion,
                    riding)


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
    s = arm_samples(traj, robot, bodies, model, cell_docks, t, gripper=gripper,
                     base_world=base_world)
    pts = capsule_points(robot, bodies, s.q, s.bases, s.base_idx)
    local_pts = capsule_points(robot, bodies, s.q, np.eye(4)) if s.riding else None
    infl = motion_bound(bodies, pts, s.q, s.cushion)
    _switch_off(bodies, infl, s.fingers, s.pen)
    return ArmTimeline(traj.arm, bodies, t, pts, infl, s.context, local_pts)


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
        np.ascontiguousarray(pts, dtype=float),
        np.ascontiguousarray(q, dtype=float),
        bodies.radius,
        n_j,
        bodies.lever.max(axis=0),
        cush,
    )


def _joints_at(traj: Any, t: np.ndarray) -> np.ndarray:
    """Joint values at times ``t`` (within the trajectory's span), as the exporters stream them
    (:func:`tspbot.motion.interpolate.interpolate_joints`: two-phase constant acceleration through
    the samples' positions and velocities, evaluated block by block)."""
    from tspbot.motion.interpolate import interpolate_joints

    qd = getattr(traj, "qd", None)
    q, _ = interpolate_joints(traj.t, np.asarray(traj.q, float),
                              None if qd is None else np.asarray(qd, float), t)
    return np.ascontiguousarray(q)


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


def _runs(bad: np.ndarray) -> list[np.ndarray]:
    idx = np.flatnonzero(bad)
    if len(idx) == 0:
        return []
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)


@dataclass
class _Pairs:
    """Every pair the check computes, as the streamed kernels take them (arms padded to the largest
    capsule count), and what names a pair in the report."""

    arms: list[str]
    bodies: list[ArmBodies]
    ncap: np.ndarray
    rad: np.ndarray
    tool: np.ndarray
    spairs: np.ndarray
    nsp: np.ndarray
    epairs: np.ndarray
    nep: np.ndarray
    boxes: list[Any]
    box_arrays: tuple[np.ndarray, ...]
    apairs: np.ndarray


def _pairs(model: CollisionModel, bodies: list[ArmBodies], riding: list[bool]) -> _Pairs:
    """Self pairs, environment pairs (world boxes, then the boxes riding with the arm where its end
    points in its own frame are known) without the fixed allowed contacts, and arm pairs."""
    N = len(bodies)
    L = max([len(b.capsules) for b in bodies] + [1])
    boxes = list(model.boxes)
    world = [k for k, b in enumerate(boxes) if b.kind != "mobile_base"]
    ncap = np.array([len(b.capsules) for b in bodies], np.int64)
    rad = np.zeros((N, L))
    tool = np.zeros((N, L), bool)
    sp, ep = [], []
    for i, b in enumerate(bodies):
        rad[i, : ncap[i]] = b.radius
        tool[i, : ncap[i]] = [c.tool for c in b.capsules]
        sp.append(np.asarray(b.self_pairs, np.int64).reshape(-1, 2))
        e = env_pairs(model, b, [boxes[k] for k in world])
        e[:, 1] = np.asarray(world, np.int64)[e[:, 1]] if len(e) else e[:, 1]
        parts = [e]
        if riding[i]:
            ride = [k for k, x in enumerate(boxes) if x.kind == "mobile_base" and x.arm == b.arm]
            r = env_pairs(model, b, [boxes[k] for k in ride])
            r[:, 1] = np.asarray(ride, np.int64)[r[:, 1]] if len(r) else r[:, 1]
            parts.append(r)
        ep.append(np.concatenate(parts))

    def pad(lists: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        n = np.array([len(x) for x in lists], np.int64)
        out = np.zeros((N, max(int(n.max(initial=0)), 1), 2), np.int64)
        for i, x in enumerate(lists):
            out[i, : len(x)] = x
        return out, n

    spairs, nsp = pad(sp)
    epairs, nep = pad(ep)
    C, R, H = _box_arrays(boxes)
    ext = np.einsum("bij,bj->bi", np.abs(R), H)  # world box of each oriented box
    box_arrays = (
        C,
        R,
        H,
        np.ascontiguousarray(C - ext),
        np.ascontiguousarray(C + ext),
        np.array([b.kind == "mobile_base" for b in boxes], bool),
        np.array([b.dock for b in boxes], np.int64),
        np.array([b.kind in ("holder", "dock_pen") for b in boxes], bool),
    )
    apairs = np.array([(i, j) for i in range(N) for j in range(i + 1, N)], np.int64).reshape(-1, 2)
    return _Pairs([b.arm for b in bodies], bodies, ncap, rad, tool, spairs, nsp, epairs, nep, boxes,
                  box_arrays, apairs)


def _report(
    pr: _Pairs, t: np.ndarray, margin: float, res: tuple[np.ndarray, ...], w0: float, c0: float
) -> CollisionReport:
    """The report from per-sample least distances and pairs (+inf / -1 where a sample is neither below
    the margin nor a candidate for its class minimum)."""
    ds, ks, de, ke, da, ka = res
    rep = CollisionReport(
        ok=True,
        margin_mm=margin * 1000.0,
        samples=len(t),
        dt=float(t[1] - t[0]) if len(t) > 1 else DEFAULT_DT,
    )
    found: dict[str, list[tuple[float, float, str, str, str]]] = {c: [] for c in PAIR_CLASSES}

    def record(cls: str, d: np.ndarray, arms: str, name: Any) -> None:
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

    for i, (arm, b) in enumerate(zip(pr.arms, pr.bodies, strict=True)):
        if pr.nsp[i]:
            sp = pr.spairs[i]
            record("self", ds[i], f"arm {arm}",
                   lambda j, b=b, k=ks[i], sp=sp: (b.capsules[sp[k[j], 0]].name,
                                                   b.capsules[sp[k[j], 1]].name))
        if pr.nep[i] and np.isfinite(de[i]).any():
            ep = pr.epairs[i]
            record("environment", de[i], f"arm {arm}",
                   lambda j, b=b, k=ke[i], ep=ep: (b.capsules[ep[k[j], 0]].name,
                                                   pr.boxes[ep[k[j], 1]].name))
    for p, (i, j) in enumerate(pr.apairs):
        A, B = pr.bodies[i], pr.bodies[j]
        nb = len(B.capsules)
        record("arm-arm", da[p], f"arms {A.arm} and {B.arm}",
               lambda s, A=A, B=B, k=ka[p], nb=nb: (f"{A.arm} {A.capsules[k[s] // nb].name}",
                                                    f"{B.arm} {B.capsules[k[s] % nb].name}"))
    for cls in PAIR_CLASSES:
        if found[cls]:
            d, tk, arms, a, b = min(found[cls])
            rep.classes[cls] = {
                "min_mm": round(d * 1000.0, 2),
                "t": round(tk, 3),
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


def _margin(model: CollisionModel, margin_m: float | None) -> float:
    return model.margin_m if margin_m is None else float(margin_m)


def _point_distances(
    model: CollisionModel, timelines: list[ArmTimeline], margin: float
) -> tuple[_Pairs, tuple[np.ndarray, ...]]:
    """Per-sample distances of :func:`check_timelines` (streamed over the given end points)."""
    t = timelines[0].t if timelines else np.zeros(0)
    riding = [tl.local_points is not None for tl in timelines]
    pr = _pairs(model, [tl.bodies for tl in timelines], riding)
    N, K, T = len(timelines), len(pr.apairs), len(t)
    if N == 0 or T == 0:
        return pr, (np.full((N, T), np.inf), np.full((N, T), -1, np.int64), np.full((N, T), np.inf),
                    np.full((N, T), -1, np.int64), np.full((K, T), np.inf),
                    np.full((K, T), -1, np.int64))
    for tl in timelines:
        if len(tl.t) != T or tl.points.shape[0] != T or tl.inflation.shape[0] != T:
            raise ValueError("every timeline must have the same samples")
    f = np.ascontiguousarray
    pts = tuple(f(tl.points, dtype=float) for tl in timelines)
    infl = tuple(f(tl.inflation, dtype=float) for tl in timelines)
    locs = tuple(f(tl.local_points, dtype=float) if r else p
                 for tl, r, p in zip(timelines, riding, pts, strict=True))
    ctx = np.stack([np.asarray(tl.context, np.int64) for tl in timelines])
    return pr, _stream.check_points(pts, infl, locs, np.array(riding, bool), pr.ncap, pr.rad, pr.tool,
                                    ctx, pr.spairs, pr.nsp, pr.epairs, pr.nep, *pr.box_arrays,
                                    pr.apairs, float(margin))


def check_timelines(
    model: CollisionModel, timelines: list[ArmTimeline], *, margin_m: float | None = None
) -> CollisionReport:
    """Collision check of arm timelines sampled on one grid (see :func:`check_plan`)."""
    w0, c0 = time.perf_counter(), time.process_time()
    margin = _margin(model, margin_m)
    pr, res = _point_distances(model, timelines, margin)
    t = timelines[0].t if timelines else np.zeros(0)
    return _report(pr, t, margin, res, w0, c0)


def check_timelines_ref(
    model: CollisionModel, timelines: list[ArmTimeline], *, margin_m: float | None = None
) -> CollisionReport:
    """Reference for :func:`check_timelines` (tests, benchmark baseline): every allowed pair's exact
    distance at every sample, one pair at a time, without culling, bounds or fusion."""
    w0, c0 = time.perf_counter(), time.process_time()
    margin = _margin(model, margin_m)
    pr, res = _ref_distances(model, timelines)
    return _report(pr, timelines[0].t, margin, res, w0, c0)


def _ref_distances(
    model: CollisionModel, timelines: list[ArmTimeline]
) -> tuple[_Pairs, tuple[np.ndarray, ...]]:
    """Per-sample least distance and pair of every class at every sample (see check_timelines_ref)."""
    t = timelines[0].t
    riding = [tl.local_points is not None for tl in timelines]
    pr = _pairs(model, [tl.bodies for tl in timelines], riding)
    N, T = len(timelines), len(t)

    def least(d: np.ndarray, k: np.ndarray, dd: np.ndarray, q: int) -> None:
        better = dd < d  # pairs in index order: the lowest index keeps a tie
        d[better], k[better] = dd[better], q

    ds, de = np.full((N, T), np.inf), np.full((N, T), np.inf)
    ks, ke = np.full((N, T), -1, np.int64), np.full((N, T), -1, np.int64)
    C, R, H, _, _, ride, bdock, dockish = pr.box_arrays
    for i, tl in enumerate(timelines):
        b = tl.bodies
        for q in range(pr.nsp[i]):
            pair = pr.spairs[i, q : q + 1]
            dd = _kernels.pairs_min_noprune(tl.points, b.radius, tl.inflation, tl.points, b.radius,
                                            tl.inflation, pair)[0]
            least(ds[i], ks[i], dd, q)
        for q in range(pr.nep[i]):
            a, m = pr.epairs[i, q]
            P = tl.local_points if ride[m] else tl.points
            dd = _kernels.boxes_min(P, b.radius, tl.inflation, C, R, H,
                                    np.array([[a, m]], np.int64))[0]
            if b.capsules[a].tool and dockish[m]:
                dd = np.where(tl.context == bdock[m], np.inf, dd)  # allowed at its own tool change
            least(de[i], ke[i], dd, q)
    da = np.full((len(pr.apairs), T), np.inf)
    ka = np.full((len(pr.apairs), T), -1, np.int64)
    for p, (i, j) in enumerate(pr.apairs):
        A, B = timelines[i], timelines[j]
        nb = len(B.bodies.capsules)
        for q in range(len(A.bodies.capsules) * nb):
            dd = _kernels.pairs_min_noprune(A.points, A.bodies.radius, A.inflation, B.points,
                                            B.bodies.radius, B.inflation,
                                            np.array([[q // nb, q % nb]], np.int64))[0]
            least(da[p], ka[p], dd, q)
    return pr, (ds, ks, de, ke, da, ka)


def plan_timelines(
    plan: Any, cell: Any, robots: dict[str, Any], model: CollisionModel, *, dt: float = DEFAULT_DT
) -> list[ArmTimeline]:
    """Every arm of ``plan`` on one time grid of step ``dt`` (s)."""
    t = _grid(plan, dt)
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

    w0, c0 = time.perf_counter(), time.process_time()
    model = model or collision_model(cell, robots)
    margin = _margin(model, None if margin_mm is None else margin_mm * 1e-3)
    t = _grid(plan, dt)
    names = list(plan.arms)
    # one thread per arm: its resampling and FK are numpy and nogil kernels
    samples = map_threads(lambda a: arm_samples(plan.arms[a], robots[a], model.arms[a], model, list(cell.docks), t,
                                                gripper=cell.tool.gripper, base_world=model.bases[a]), names)
    return check_samples(model, [robots[a] for a in names], [model.arms[a] for a in names], samples, t,
                         margin, w0=w0, c0=c0)


def check_samples(
    model: CollisionModel,
    robots: list[Any],
    bodies: list[ArmBodies],
    samples: list[ArmSamples],
    t: np.ndarray,
    margin: float,
    *,
    w0: float | None = None,
    c0: float | None = None,
) -> CollisionReport:
    """The streamed check from joint samples: capsules, motion bounds and distances block by block,
    never the whole timeline's end points (what :func:`check_plan` runs)."""
    w0 = time.perf_counter() if w0 is None else w0
    c0 = time.process_time() if c0 is None else c0
    pr, res = _joint_distances(model, robots, bodies, samples, len(t), margin)
    return _report(pr, t, margin, res, w0, c0)


def _joint_distances(
    model: CollisionModel,
    robots: list[Any],
    bodies: list[ArmBodies],
    samples: list[ArmSamples],
    T: int,
    margin: float,
) -> tuple[_Pairs, tuple[np.ndarray, ...]]:
    """Per-sample distances of :func:`check_samples`."""
    pr = _pairs(model, bodies, [s.riding for s in samples])
    N = len(samples)
    L = pr.rad.shape[1]
    D = max(int(r.dof) for r in robots)
    q = np.zeros((N, T, D))
    pre = np.zeros((N, D, 4, 4))
    axes = np.zeros((N, D, 3))
    tip = np.zeros((N, 4, 4))
    nb = max(len(s.bases) for s in samples)
    bases = np.zeros((N, nb, 4, 4))
    frames = np.zeros((N, L), np.int64)
    local = np.zeros((N, L, 2, 3))
    nj = np.zeros((N, L), np.int64)
    lever = np.zeros((N, L))
    cushion = np.zeros((N, L))
    capstate = np.zeros((N, L), np.int8)
    codes = {"open": 1, "closed": 2, "pen": 3}
    for i, (rob, b, s) in enumerate(zip(robots, bodies, samples, strict=True)):
        n, dof = len(b.capsules), int(rob.dof)
        q[i, :, :dof] = s.q
        p_, a_, t_ = chain_arrays(rob)
        pre[i, :dof], axes[i, :dof], tip[i] = p_, a_, t_
        bases[i, : len(s.bases)] = s.bases
        frames[i, :n] = b.frames
        local[i, :n] = b.local
        nj[i, :n] = np.where(b.frames >= 0, np.minimum(b.frames, dof), dof)
        lever[i, :n] = b.lever.max(axis=0)
        cushion[i, :n] = s.cushion
        capstate[i, :n] = [codes.get(st, 0) for st in b.states]
    res = _stream.check_joints(
        q, np.array([int(r.dof) for r in robots], np.int64), pre, axes, tip, bases,
        np.stack([s.base_idx for s in samples]).astype(np.int64),
        np.stack([s.fingers for s in samples]).astype(np.int8),
        np.stack([s.pen for s in samples]).astype(bool),
        np.array([s.riding for s in samples], bool), frames, local, nj, lever, cushion, capstate,
        pr.ncap, pr.rad, pr.tool, np.stack([np.asarray(s.context, np.int64) for s in samples]),
        pr.spairs, pr.nsp, pr.epairs, pr.nep, *pr.box_arrays, pr.apairs, float(margin))
    return pr, res


def _grid(plan: Any, dt: float) -> np.ndarray:
    n = max(int(np.ceil(plan.duration / dt)), 1)
    return np.arange(n + 1) * dt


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
