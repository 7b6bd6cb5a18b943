"""The per-pen motion of one arm (:class:`ArmPlanner`): strokes followed in joint space, approaches,
lifts, travel and tool changes appended to its :class:`~tspbot.motion._timeline.Timeline`, with the
inverse-kinematics helpers it uses (seeds clear of obstacles, joint wrapping). Used by
:func:`tspbot.motion.plan_tasks`.
"""

from __future__ import annotations

import itertools

import numpy as np

from tspbot._threads import map_threads
from tspbot.errors import IKError
from tspbot.geometry import ordered_distance

from . import toolchange as tc
from ._timeline import Options, Timeline
from .timing import TimedPath, path_samples, ptp, time_path
from .trajectory import GripperEvent

__all__ = ["ArmPlanner", "Clearance", "clear_seeds", "follow", "follow_any", "ik_near", "split_at_corners",
           "translate_poses", "unwrap_to", "wrap_centre"]


def translate_poses(poses: np.ndarray, offset: np.ndarray) -> np.ndarray:
    out = np.array(poses, float, copy=True)
    out[..., :3, 3] += offset
    return out


def _line(T0: np.ndarray, T1: np.ndarray, step_m: float) -> np.ndarray:
    """Poses from T0 to T1: positions on the straight line, orientation turned about the common tool z."""
    d = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
    n = max(int(np.ceil(d / step_m)), 1)
    Rrel = T0[:3, :3].T @ T1[:3, :3]
    yaw = float(np.arctan2(Rrel[1, 0], Rrel[0, 0]))
    f = np.linspace(0.0, 1.0, n + 1)
    out = np.repeat(T0[None], n + 1, axis=0)
    out[:, :3, 3] = T0[:3, 3] + f[:, None] * (T1[:3, 3] - T0[:3, 3])
    c, s = np.cos(f * yaw), np.sin(f * yaw)
    Rz = np.zeros((n + 1, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    out[:, :3, :3] = T0[:3, :3] @ Rz
    return out


_MAX_VIAS = 6  # raised via points one pen-up move may get before other detours are tried
_JOINT_STEP = 0.005  # rad between the samples at which a joint line's pen height is checked


def _joint_line(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Samples of the straight joint-space line from ``q0`` to ``q1``, at most ``_JOINT_STEP`` apart."""
    n = max(2, int(np.ceil(np.max(np.abs(q1 - q0)) / _JOINT_STEP)) + 1)
    return q0 + np.linspace(0.0, 1.0, n)[:, None] * (q1 - q0)


def follow(robot, poses: np.ndarray, q0: np.ndarray, *, free_yaw: bool, what: str) -> np.ndarray:
    """Joint path for ``poses`` starting from ``q0``; its first sample is exactly ``q0``."""
    try:
        res = robot.follow(poses, q0, free_yaw=free_yaw)
    except IKError as e:
        raise IKError(f"{what}: {e}") from None
    q = np.array(res.q, float, copy=True)
    return q


# A C2 joint spline through a polyline corner rounds it off by about 0.08 x (segment length) x (turn angle
# in rad): 0.13 mm at 90 deg with 1 mm steps. Corners where that would exceed half the 0.1 mm path
# tolerance are drawn as a stop at the corner instead (the spline then passes exactly through it).
CORNER_MM_RAD = 0.6


def split_at_corners(q: np.ndarray, poses: np.ndarray) -> list[np.ndarray]:
    """Split a stroke's joint path where the pen path turns too sharply for its sample spacing.

    A vertex is a corner when (turn angle in rad) x (shorter adjacent segment in mm) exceeds
    :data:`CORNER_MM_RAD` (about 35 deg at 1 mm spacing).
    """
    p = poses[:, :3, 3]
    d = np.diff(p, axis=0)
    L = np.linalg.norm(d, axis=1)
    ok = L > 1e-12
    d, L, idx = d[ok], L[ok], np.flatnonzero(ok)
    if len(d) < 2:
        return [q]
    u = d / L[:, None]
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0))
    short = np.minimum(L[:-1], L[1:]) * 1000.0
    corners = idx[1:][ang * short > CORNER_MM_RAD]  # vertex index where the turn happens
    cuts = [0, *corners.tolist(), len(q) - 1]
    return [q[a : b + 1] for a, b in itertools.pairwise(cuts) if b > a]


def follow_any(robot, poses: np.ndarray, q0: np.ndarray, *, what: str, clear: Clearance | None = None) -> np.ndarray:
    """Follow ``poses`` near ``q0``; if that branch cannot (or comes too close to something), start from
    the IK solutions of the first pose that keep the margin, then let the robot pick the best branch."""
    first: IKError | None = None
    try:
        q = follow(robot, poses, q0, free_yaw=True, what=what)
        if clear is None or clear.ok(q):
            return q
    except IKError as exc:
        first = exc
    for seed in clear_seeds(robot, poses[0], clear, q0)[:4] if clear is not None else []:
        try:
            q = follow(robot, poses, seed, free_yaw=True, what=what)
        except IKError:
            continue
        if clear.ok(q):
            return q
    try:
        return follow(robot, poses, None, free_yaw=True, what=what)
    except IKError:
        if first is not None:
            raise first from None
        raise


def unwrap_to(q: np.ndarray, ref: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Shift each joint of a path ``q`` (K, dof) by whole turns to start nearest ``ref``, within limits.

    The same poses, but no joint makes a needless full turn on the way from ``ref`` (revolute joints
    with +-360 deg limits have two equivalent values for every angle).
    """
    q = np.array(q, float, copy=True)
    for j in range(q.shape[1]):
        k = np.round((ref[j] - q[0, j]) / (2 * np.pi))
        for kk in (k, k - np.sign(k)):
            if kk == 0:
                break
            cand = q[:, j] + 2 * np.pi * kk
            if cand.min() >= lower[j] and cand.max() <= upper[j]:
                q[:, j] = cand
                break
    return q


def wrap_centre(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Each joint of one configuration moved by whole turns towards 0 while within the limits."""
    q = np.array(q, float, copy=True)
    w = (q + np.pi) % (2 * np.pi) - np.pi
    ok = (w >= lower) & (w <= upper)
    q[ok] = w[ok]
    return q


class Clearance:
    """Distance of one arm's bodies to itself and the cell, for planning.

    The state is what the arm carries: ``holding`` a pen, ``fingers`` open (0) or closed (1), and the
    ``dock`` whose holder and pen the tool may touch (-1: none). Planning uses it to choose IK branches
    and to accept moves; the gate checks the finished plan again (:mod:`tspbot.collision`).
    """

    def __init__(self, model, robot, arm: str, base: np.ndarray, *, gripper: str) -> None:
        self.model, self.robot, self.arm = model, robot, arm
        self.base = np.asarray(base, float)
        self.margin = float(model.margin_m)
        self.fixed = gripper == "fixed"
        self.holding = self.fixed
        self.fingers = 1 if self.fixed else 0
        self.dock = -1

    def __call__(self, q: np.ndarray, *, path: bool = True) -> np.ndarray:
        """Distances (m) at joint samples ``q (N, dof)``: a motion (``path``) or independent candidates."""
        from tspbot.collision import clearance

        q = np.asarray(q, float).reshape(-1, int(self.robot.dof))
        return clearance(self.model, self.robot, self.arm, q, base=self.base, pen=self.holding,
                         fingers=self.fingers, dock=self.dock, path=path)

    def ok(self, q: np.ndarray) -> bool:
        return bool(np.min(self(q)) >= self.margin)

    def grip(self, command: str) -> None:
        if self.fixed:
            return
        self.holding = command in ("half", "closed")
        self.fingers = 1 if command == "closed" else 0


def ik_near(robot, pose: np.ndarray, seed: np.ndarray, what: str, clear: Clearance | None = None) -> np.ndarray:
    """The IK solution nearest ``seed`` among those that keep the safety margin (if any do)."""
    sols = clear_seeds(robot, pose, clear, seed)
    if not sols:
        raise IKError(f"{what}: pose at {np.round(pose[:3, 3], 3).tolist()} m is out of reach")
    return sols[0]


def clear_seeds(robot, pose: np.ndarray, clear: Clearance | None, near: np.ndarray | None = None) -> list[np.ndarray]:
    """IK solutions of ``pose`` that keep the margin, nearest ``near`` first (then the rest by clearance);
    without a collision model all of them, nearest first."""
    sols = np.asarray(robot.ik(pose, near), float).reshape(-1, int(robot.dof))
    if clear is None or len(sols) <= 1:
        return list(sols)
    d = clear(sols, path=False)
    good = [sols[i] for i in np.flatnonzero(d >= clear.margin)]
    rest = [sols[i] for i in np.argsort(-d) if d[i] < clear.margin]
    return good + rest


class ArmPlanner:
    """Builds the motion of one arm: tool changes, strokes, travel, parking."""

    def __init__(self, robot, name: str, timeline: Timeline, opts: Options, canvas: np.ndarray,
                 canvas_size_mm: tuple[float, float] | None = None, clear: Clearance | None = None) -> None:
        self.robot = robot
        self.clear = clear
        self.name = name
        self.tl = timeline
        self.o = opts
        self.canvas = canvas  # (R, 4, 4) canvas frame in the base frame per region
        self.normals = canvas[:, :3, 2].copy()
        self.size_m = (np.inf, np.inf) if canvas_size_mm is None else (canvas_size_mm[0] * 1e-3,
                                                                      canvas_size_mm[1] * 1e-3)
        self.planned: list[np.ndarray] = []
        self.n_strokes = 0
        self.height = opts.travel_m  # current pen height above the canvas after a lift (m)

    # --- primitive moves ---------------------------------------------------------------------
    def time(self, q: np.ndarray) -> TimedPath:
        return time_path(self.robot, q, speed_scale=self.o.speed_scale, accel_scale=self.o.accel_scale,
                         grid_factor=self.o.grid_factor)

    def move_joint(self, q1: np.ndarray, kind: str, *, layer: str | None) -> None:
        tp = ptp(self.tl.q_end, q1, self.robot, self.o.speed_scale, accel_scale=self.o.accel_scale, dt=self.o.dt)
        self.tl.add(tp, kind, layer=layer)

    def move_path(self, q: np.ndarray, kind: str, *, layer: str | None, pen: int = 0, stroke: int = -1) -> None:
        q = np.asarray(q, float)
        gap = float(np.max(np.abs(q[0] - self.tl.q_end)))
        if gap > 1e-9:
            # the path solver picked a slightly different yaw at the start: turn in place first
            self.move_joint(q[0], kind if kind != "draw" else "approach", layer=layer)
            q = q.copy()
            q[0] = self.tl.q_end
        self.tl.add(self.time(q), kind, pen=pen, stroke=stroke, layer=layer)

    def fk(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self.robot.fk(np.asarray(q, float)), float)

    # --- tool changes -------------------------------------------------------------------------
    def ok(self, q: np.ndarray) -> bool:
        """Whether joint samples ``q`` keep the safety margin (always, without a collision model)."""
        return self.clear is None or self.clear.ok(q)

    def toolchange(self, dock: np.ndarray, ops: list[tc.ToolOp], pen: str, *, first_to_ready: bool,
                   dock_index: int = -1) -> None:
        h = self.o.heights
        self.tl.dock = dock_index
        moves: list[np.ndarray] | None = None  # the straight moves, where the branch choice made them
        if first_to_ready:
            ready = tc.stage_pose(dock, h["ready"])
            what = f"tool change {pen!r}, ready pose"
            q_ready = None
            for cand in clear_seeds(self.robot, ready, self.clear, self.tl.q_end):
                if self.clear is None:
                    q_ready = cand
                    break
                moves = self.toolchange_moves(cand, dock, ops, pen, dock_index)
                if moves is not None:
                    q_ready = cand
                    break
            if q_ready is None:  # no branch keeps the margin: the nearest; the gate will say where it fails
                q_ready = ik_near(self.robot, ready, self.tl.q_end, what, self.clear)
            self.clear_ptp(q_ready, self.tl.region, "toolchange", layer=pen)
        if self.clear is not None:
            self.clear.dock = dock_index
        for op in ops:
            if op.kind == "grip":
                self.tl.gripper.append(GripperEvent(self.tl.t_end, op.command, pen, op.stage))
                if self.clear is not None:
                    self.clear.grip(op.command)
                self.tl.hold(self.o.gripper_s, "toolchange", layer=pen)
                continue
            if moves:
                q = moves.pop(0)
            else:
                poses = tc.line_poses(dock, op.h0, op.h1, self.o.step_m)
                q = follow(self.robot, poses, self.tl.q_end, free_yaw=False,
                           what=f"tool change {pen!r}, {op.stage}")
            self.move_path(q, "toolchange", layer=pen)
        if self.clear is not None:
            self.clear.dock = -1
        self.tl.dock = -1

    def toolchange_moves(self, q0: np.ndarray, dock: np.ndarray, ops: list[tc.ToolOp], pen: str,
                         dock_index: int) -> list[np.ndarray] | None:
        """The tool change's straight moves from ``q0`` at the ready pose, or None where one of them
        (in the gripper state it is made in) comes within the margin or leaves the reach.

        Used to choose the ready pose's IK branch: the vertical moves follow that branch, so a branch
        that is clear at the ready height can still bring the elbow onto the fingers at the dock.
        """
        c = self.clear
        state = (c.holding, c.fingers, c.dock)
        c.dock = dock_index
        out: list[np.ndarray] = []
        q_end = np.asarray(q0, float)
        try:
            for op in ops:
                if op.kind == "grip":
                    c.grip(op.command)
                    continue
                poses = tc.line_poses(dock, op.h0, op.h1, self.o.step_m)
                try:
                    q = follow(self.robot, poses, q_end, free_yaw=False, what=f"tool change {pen!r}")
                except IKError:
                    return None
                if not c.ok(q):
                    return None
                out.append(q)
                q_end = q[-1]
            return out
        finally:
            c.holding, c.fingers, c.dock = state

    # --- drawing --------------------------------------------------------------------------------
    def verified_pieces(self, q: np.ndarray, poses: np.ndarray) -> list[TimedPath]:
        """Timed pieces of a stroke whose pen tip (FK of every sample) stays within the path tolerance.

        The stroke is cut at sharp corners first; a piece whose joint spline still strays from the
        planned polyline is cut again at the waypoint nearest to its worst sample (each piece starts and
        ends at rest, passing exactly through its end waypoints), until it complies. Where the samples
        lie does not depend on their timing (:func:`~tspbot.motion.timing.path_samples`), so the
        pieces are cut first and each final piece is timed once; the pieces of a round are checked,
        and the final ones timed, on worker threads (their kernels release the GIL), and come out in
        stroke order whatever the number of threads.
        """
        p = poses[:, :3, 3]
        todo = []
        start = 0
        for piece in split_at_corners(q, poses):
            todo.append((start, start + len(piece) - 1))
            start += len(piece) - 1
        final: list[tuple[int, int]] = []
        while todo:
            cuts = []
            for ab, parts in zip(todo, map_threads(lambda ab: self._piece_cuts(q, p, *ab), todo), strict=True):
                if parts:
                    cuts.extend(parts)
                else:
                    final.append(ab)
            todo = cuts
        final.sort()
        return map_threads(lambda ab: self.time(q[ab[0] : ab[1] + 1]), final)

    def _piece_cuts(self, q: np.ndarray, p: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
        """The pieces that piece ``a..b`` of a stroke is cut into where its pen tip strays from the
        planned polyline ``p`` by more than the path tolerance; none if it keeps it."""
        if b - a < 2:
            return []
        qs = path_samples(q[a : b + 1], grid_factor=self.o.grid_factor)
        if len(qs) <= 2:
            return []
        tip = self.fk(qs)[:, :3, 3]
        seg = np.ascontiguousarray(p[a : b + 1])
        d = ordered_distance(np.ascontiguousarray(tip), seg, 4)
        bad = np.flatnonzero(d > self.o.path_tol_m)
        if not len(bad):
            return []
        # Cut once per stretch of straying samples (at the waypoint nearest its worst sample), so a
        # long stroke is cut a few times per round, not once per violation.
        breaks = np.flatnonzero(np.diff(bad) > 1)
        cuts = set()
        for run in np.split(bad, breaks + 1):
            k = int(run[np.argmax(d[run])])
            c = a + int(np.argmin(np.linalg.norm(seg - tip[k], axis=1)))
            cuts.add(min(max(c, a + 1), b - 1))
        bounds = [a, *sorted(cuts), b]
        return [(lo, hi) for lo, hi in itertools.pairwise(bounds) if hi > lo]

    def clear_ptp(self, q1: np.ndarray, region: int, kind: str, *, layer: str | None) -> None:
        """Joint move to ``q1`` that stays clear of the canvas: via a high point when the line dips."""
        tp = ptp(self.tl.q_end, q1, self.robot, self.o.speed_scale, accel_scale=self.o.accel_scale, dt=self.o.dt)
        if self.min_height(tp.q, region) >= 0.5 * self.o.lift_m and self.ok(tp.q):
            self.tl.add(tp, kind, layer=layer)
            return
        C = self.canvas[region]
        a, b = self.fk(self.tl.q_end), self.fk(q1)
        for extra in (0.05, 0.1, 0.2, 0.35):
            lift_a = translate_poses(a, max(extra, 0.0) * C[:3, 2])
            lift_b = translate_poses(b, max(extra, 0.0) * C[:3, 2])
            try:
                qa = follow(self.robot, _line(a, lift_a, self.o.step_m), self.tl.q_end, free_yaw=True, what="")
                qb = follow(self.robot, _line(b, lift_b, self.o.step_m), q1, free_yaw=True, what="")
            except IKError:
                continue
            mid = ptp(qa[-1], qb[-1], self.robot, self.o.speed_scale, accel_scale=self.o.accel_scale, dt=self.o.dt)
            if self.min_height(mid.q, region) >= 0.5 * self.o.lift_m and self.ok(mid.q) and self.ok(qa) \
                    and self.ok(qb):
                qa[0], qb[0] = self.tl.q_end, q1
                self.move_path(qa, kind, layer=layer)
                self.tl.add(mid, kind, layer=layer)
                self.move_path(qb[::-1].copy(), kind, layer=layer)
                return
        if self.via_raised(q1, region, kind, layer=layer):
            return
        # a branch change: through a hub high above the middle of the canvas, on either end's branch
        # Hubs high above the canvas centre, then (for a canvas larger than the reach, e.g. a mobile
        # base's region) above the middle of the move, lower where the arm cannot reach as high.
        size = [v if np.isfinite(v) else 0.2 for v in self.size_m]
        mid = 0.5 * (a[:3, 3] + b[:3, 3])
        mid = mid - np.dot(mid - C[:3, 3], C[:3, 2]) * C[:3, 2]  # onto the canvas plane
        centres = [(C[:3, 3] + 0.5 * size[0] * C[:3, 0] + 0.5 * size[1] * C[:3, 1], 0.3)]
        centres += [(mid, h) for h in (0.3, 0.2, 0.12, 0.08)]
        for centre, up in centres:
            hub = b.copy()
            hub[:3, 3] = centre + up * C[:3, 2]
            for seed in (q1, self.tl.q_end):
                sols = np.asarray(self.robot.ik(hub, seed), float).reshape(-1, int(self.robot.dof))
                if not len(sols):
                    continue
                for sol in sols[:1] if self.clear is None else sols[:4]:
                    legs = [ptp(self.tl.q_end, sol, self.robot, self.o.speed_scale,
                                accel_scale=self.o.accel_scale, dt=self.o.dt)]
                    legs.append(ptp(sol, q1, self.robot, self.o.speed_scale, accel_scale=self.o.accel_scale,
                                    dt=self.o.dt))
                    if all(self.min_height(leg.q, region) >= 0.5 * self.o.lift_m and self.ok(leg.q) for leg in legs):
                        for leg in legs:
                            self.tl.add(leg, kind, layer=layer)
                        return
        if self.clear is not None:
            # nothing kept the margin: take the direct move and let the collision gate say where it fails
            self.tl.add(tp, kind, layer=layer)
            return
        raise IKError(f"arm {self.name}: no joint move between {np.round(a[:3, 3], 3).tolist()} and "
                      f"{np.round(b[:3, 3], 3).tolist()} m keeps the pen off the canvas")

    def via_raised(self, q1: np.ndarray, region: int, kind: str, *, layer: str | None) -> bool:
        """Joint moves to ``q1`` through via points raised where the straight joint line dips.

        Near the edge of the reach a joint-space line between two lifted poses can sag through the
        canvas, and neither end can be lifted further. The lowest sample of the line is raised along
        the canvas normal (IK followed up from that sample, so the via point stays on the same branch)
        and the line is split there; this repeats until every leg keeps half the lift height. Each
        leg is a rest-to-rest move, so the legs' samples are the lines that were checked.
        """
        need, target = 0.5 * self.o.lift_m, self.o.lift_m
        n_up = self.normals[region]
        way = [self.tl.q_end, np.asarray(q1, float)]
        while True:
            lines = [_joint_line(a, b) for a, b in itertools.pairwise(way)]
            lows = [self.min_height(line, region) for line in lines]
            leg = int(np.argmin(lows))
            if lows[leg] >= need:
                break
            if len(way) - 2 == _MAX_VIAS:
                return False
            line = lines[leg]
            z = self.heights(line, region)
            k = int(np.argmin(z))
            if k in (0, len(line) - 1):
                return False  # an end itself is too low: nothing to raise between them
            dip = self.fk(line[k])
            try:
                q_up = follow(self.robot, _line(dip, translate_poses(dip, (target - z[k]) * n_up), self.o.step_m),
                              line[k], free_yaw=True, what="")
            except IKError:
                return False
            way.insert(leg + 1, q_up[-1])
        legs = [ptp(a, b, self.robot, self.o.speed_scale, accel_scale=self.o.accel_scale, dt=self.o.dt)
                for a, b in itertools.pairwise(way)]
        if not all(self.min_height(leg.q, region) >= need and self.ok(leg.q) for leg in legs):
            return False
        for leg in legs:
            self.tl.add(leg, kind, layer=layer)
        return True

    def heights(self, q: np.ndarray, region: int) -> np.ndarray:
        """Pen-tip heights (m) above the canvas plane at joint samples ``q``; +inf away from the sheet."""
        C = self.canvas[region]
        rel = self.fk(q)[:, :3, 3] - C[:3, 3]
        x, y, z = rel @ C[:3, 0], rel @ C[:3, 1], rel @ C[:3, 2]
        m = 0.01  # 10 mm around the sheet
        over = (x > -m) & (x < self.size_m[0] + m) & (y > -m) & (y < self.size_m[1] + m)
        return np.where(over, z, np.inf)

    def min_height(self, q: np.ndarray, region: int) -> float:
        """Lowest pen-tip height (m) above the canvas along joint samples ``q`` (where over the canvas)."""
        return float(np.min(self.heights(q, region)))

    def draw_strokes(self, strokes: list[np.ndarray], pen: str, region: int, *, from_far: bool) -> None:
        """Draw ``strokes`` (pen-tip poses (N, 4, 4), base frame) in order; the arm ends lifted."""
        n_up = self.normals[region]
        down = False  # the pen is on the canvas where this stroke starts (the runs of a cut stroke)
        for k, poses in enumerate(strokes):
            poses = np.asarray(poses, float)
            sid = self.n_strokes
            self.n_strokes += 1
            self.planned.append(poses[:, :3, 3].copy())
            if down:
                # go on from the stop on the same branch; if it cannot, lift after all and approach
                q_s = self.continue_on(poses)
                if q_s is not None:
                    self.draw_pieces(q_s, poses, pen, sid)
                    down = self.lift_after(strokes, k, poses, pen, sid, n_up)
                    continue
                self.lift(self.o.lift_m, pen, sid - 1, n_up)
            far = k == 0 and from_far
            h = self.o.travel_m if far else self.height
            top_pose = translate_poses(poses[0], h * n_up)
            chain = None
            if not far:
                # Cartesian hop at the current height, descent, stroke: all continuous from here
                try:
                    here = self.fk(self.tl.q_end)
                    top_pose[:3, :3] = here[:3, :3]
                    q_t = follow(self.robot, _line(here, top_pose, self.o.step_m), self.tl.q_end,
                                 free_yaw=True, what="")
                    q_d = follow(self.robot, _line(self.fk(q_t[-1]), translate_poses(self.fk(q_t[-1]), -h * n_up),
                                                   self.o.step_m), q_t[-1], free_yaw=True, what="")
                    q_s = follow(self.robot, poses, q_d[-1], free_yaw=True, what="")
                    chain = (q_t, q_d, q_s)
                    if not (self.ok(q_t) and self.ok(q_s)):
                        chain = None
                except IKError:
                    chain = None
            if chain is None:
                # stroke first (any branch), descent built upwards from it, joint move to its top
                q_s = follow_any(self.robot, poses, self.tl.q_end, what=f"pen {pen!r}, stroke {sid}",
                                 clear=self.clear)
                q_s = unwrap_to(q_s, self.tl.q_end, np.asarray(self.robot.lower), np.asarray(self.robot.upper))
                contact = self.fk(q_s[0])
                try:
                    q_up = follow(self.robot, _line(contact, translate_poses(contact, h * n_up), self.o.step_m),
                                  q_s[0], free_yaw=True, what=f"pen {pen!r}, stroke {sid} approach")
                    q_up[0] = q_s[0]
                    q_d = q_up[::-1].copy()
                except IKError:
                    # that branch of the stroke does not reach up to the approach height (near the
                    # edge of the reach an arm has fewer IK branches lifted than at contact): come
                    # down on a branch of the top pose and draw on from there
                    found = self.from_above(poses, h, n_up)
                    if found is None:
                        raise
                    q_d, q_s = found
                self.clear_ptp(q_d[0], region, "travel", layer=pen)
            else:
                q_t, q_d, q_s = chain
                self.move_path(q_t, "travel", layer=pen)
            self.move_path(q_d, "approach", layer=pen, stroke=sid)
            if np.max(np.abs(q_s[0] - self.tl.q_end)) > 1e-9:
                self.move_joint(q_s[0], "approach", layer=pen)
            self.draw_pieces(q_s, poses, pen, sid)
            down = self.lift_after(strokes, k, poses, pen, sid, n_up)

    def from_above(self, poses: np.ndarray, h: float, n_up: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Descent (from ``h`` above the stroke's first pose) and stroke on one IK branch of the top
        pose, nearest the current configuration first; None when no branch gets down and through."""
        top = translate_poses(poses[0], h * n_up)
        lo, hi = np.asarray(self.robot.lower), np.asarray(self.robot.upper)
        for seed in clear_seeds(self.robot, top, self.clear, self.tl.q_end):
            try:
                q_d = follow(self.robot, _line(top, poses[0], self.o.step_m), seed, free_yaw=True, what="")
                q_s = follow(self.robot, poses, q_d[-1], free_yaw=True, what="")
            except IKError:
                continue
            if np.max(np.abs(q_s[0] - q_d[-1])) > 1e-6 or not self.ok(q_s):
                continue
            both = unwrap_to(np.vstack([q_d, q_s]), self.tl.q_end, lo, hi)  # same turns for both
            return both[: len(q_d)], both[len(q_d):]
        return None

    def draw_pieces(self, q_s: np.ndarray, poses: np.ndarray, pen: str, sid: int) -> None:
        """Draw a followed stroke from where the arm is (its first sample is the current pose)."""
        q_s = q_s.copy()
        q_s[0] = self.tl.q_end
        for tp in self.verified_pieces(q_s, poses):
            self.tl.add(tp, "draw", pen=1, stroke=sid, layer=pen)

    def continue_on(self, poses: np.ndarray) -> np.ndarray | None:
        """The stroke followed on from the current configuration with the pen down, or None."""
        try:
            q = follow(self.robot, poses, self.tl.q_end, free_yaw=True, what="")
        except IKError:
            return None
        if np.max(np.abs(q[0] - self.tl.q_end)) > 1e-6 or not self.ok(q):
            return None
        return q

    def lift_after(self, strokes: list[np.ndarray], k: int, poses: np.ndarray, pen: str, sid: int,
                   n_up: np.ndarray) -> bool:
        """After stroke ``k``: stay down (True) when the next stroke starts where it ends (the runs of
        a cut stroke: the arm stops there, then draws on), else lift, low for a short hop."""
        nxt = strokes[k + 1][0, :3, 3] if k + 1 < len(strokes) else None
        gap = np.inf if nxt is None else float(np.linalg.norm(nxt - poses[-1, :3, 3]))
        if gap <= 1e-6:
            return True
        self.lift(self.o.lift_m if gap <= self.o.hop_m else self.o.travel_m, pen, sid, n_up)
        return False

    def lift(self, h: float, pen: str, sid: int, n_up: np.ndarray) -> None:
        """Lift the pen by ``h`` (m) along the canvas normal."""
        here = self.fk(self.tl.q_end)
        q = follow(self.robot, _line(here, translate_poses(here, h * n_up), self.o.step_m), self.tl.q_end,
                   free_yaw=True, what=f"pen {pen!r}, stroke {sid} lift")
        self.move_path(q, "lift", layer=pen, stroke=sid)
        self.height = h
