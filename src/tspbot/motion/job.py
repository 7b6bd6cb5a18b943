"""The drawing job: per-pen tool changes, strokes, travel and parking, timed, for every arm of a cell.

:func:`plan_motion` turns a :class:`tspbot.cell.Placement` into a :class:`MotionPlan`; it only converts
the placement into :class:`ArmTask` objects (in :func:`tasks_from_placement`, the one place that knows the
placement's fields) and calls :func:`plan_tasks`, which does the work:

- **Order.** Each pen is drawn by one arm; :func:`assign_pens` picks the arm where a pen is available on
  several (balancing the arms' drawing time), and orders the work as one block per arm in layer order, so
  that every pen is picked and put back exactly once and the arms hand over once per block. The arms share
  the canvas, so they work one at a time: the idle arm waits at its park pose (beside its docks, clear of
  the canvas) and the total time is the sum of the arms' work.
- **Concurrent** (``placement.mode == "concurrent"``): each arm plans all its pens as if alone, then
  :func:`tspbot.motion.coordinate.coordinate` puts both on one clock and interlocks every block boundary.
- **Per pen.** Pick it from its dock (:mod:`tspbot.motion.toolchange`), then for each stroke: move above
  its first point (travel height, or the lower lift height for a short hop), descend along the canvas
  normal to contact, follow the stroke with the pen down, lift; finally put the pen back. A pen without a
  dock (fixed tool) gets a ``pause`` event asking the operator to change it.
- **Mobile base.** Strokes are grouped by region; the arm parks while the base moves (``base_move``),
  its duration estimated from the base speed plus a settle time.
- **Timing.** Every Cartesian piece is joint-space IK (``robot.follow``) timed by
  :func:`tspbot.motion.timing.time_path`, rest to rest; joint moves are :func:`~tspbot.motion.timing.ptp`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import IKError, ParameterError
from tspbot.geometry import inv_pose

from . import toolchange as tc
from .penwear import fresh_pen_starts, pen_lives
from ._arm_planner import ArmPlanner, Clearance, follow_any, ik_near, translate_poses, wrap_centre
from ._timeline import Options, Timeline
from .trajectory import ArmTrajectory, Event, MotionPlan

__all__ = ["ArmTask", "PenTask", "assign_pens", "plan_motion", "plan_tasks", "tasks_from_placement"]


@dataclass
class PenTask:
    """What one arm draws with one pen.

    Attributes
    ----------
    pen : str
        Pen (layer) name.
    layer : int
        Layer index in the drawing (drawing order).
    strokes : list of ndarray, shape (N, 4, 4)
        Pen-tip poses at contact in the arm's base frame (m), tool z into the canvas, in drawing order.
    regions : list of int
        Base pose index of each stroke (all 0 for a fixed arm).
    dock : ndarray, shape (4, 4), or None
        Seated pen-tip pose of the pen's dock in the arm's base frame (m), z up; None for a fixed tool.
    canvas_mm : list of ndarray, shape (N, 2), optional
        Canvas points (mm) of each stroke.
    dock_index : int
        Index of the dock in the cell (its holder and pen may touch the tool during this pen's tool
        changes); -1 when unknown.
    runs : list of int, optional
        The layer's pen run of each stroke (see :mod:`tspbot.motion.penwear`); all 0 by default.
    max_length_m : float, optional
        Metres of line one pen draws before it runs dry; None: no limit.
    spares : list of (ndarray (4, 4), int)
        Further docks of the arm holding the same pen (seated pose in the base frame, cell dock index):
        fresh pens are taken from them in turn before the operator is asked to refill a dock.
    """

    pen: str
    layer: int
    strokes: list[np.ndarray]
    regions: list[int] = field(default_factory=list)
    dock: np.ndarray | None = None
    canvas_mm: list[np.ndarray] | None = None
    dock_index: int = -1
    runs: list[int] = field(default_factory=list)
    max_length_m: float | None = None
    spares: list[tuple[np.ndarray, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        keep = [k for k, s in enumerate(self.strokes) if len(s)]
        if self.regions and len(self.regions) == len(self.strokes):
            self.regions = [self.regions[k] for k in keep]
        if self.runs and len(self.runs) == len(self.strokes):
            self.runs = [int(self.runs[k]) for k in keep]
        self.strokes = [np.asarray(self.strokes[k], float) for k in keep]
        if not self.regions:
            self.regions = [0] * len(self.strokes)
        if not self.runs:
            self.runs = [0] * len(self.strokes)
        if len(self.regions) != len(self.strokes) or len(self.runs) != len(self.strokes):
            raise ParameterError(f"pen {self.pen!r}: {len(self.regions)} region and {len(self.runs)} run "
                                 f"indices for {len(self.strokes)} strokes")
        if self.max_length_m is not None and not (np.isfinite(self.max_length_m) and self.max_length_m > 0):
            raise ParameterError(f"pen {self.pen!r}: max_length_m must be a positive number of metres, "
                                 f"got {self.max_length_m!r}")
        for s in self.strokes:
            if s.ndim != 3 or s.shape[1:] != (4, 4) or not np.all(np.isfinite(s)):
                raise ParameterError(f"pen {self.pen!r}: strokes must be finite (N, 4, 4) pose arrays")

    @property
    def stroke_lengths_m(self) -> np.ndarray:
        """Pen-down path length of each stroke (m)."""
        return np.array([np.linalg.norm(np.diff(s[:, :3, 3], axis=0), axis=1).sum() for s in self.strokes])

    @property
    def length_m(self) -> float:
        """Total pen-down path length (m)."""
        return float(self.stroke_lengths_m.sum())


@dataclass
class ArmTask:
    """One arm, its robot model and the pens it can draw.

    Attributes
    ----------
    arm : str
    robot : RobotModel
        ``dof``, ``joint_names``, ``lower``/``upper``/``vmax``/``amax``, ``fk``, ``ik``, ``follow``.
    pens : list of PenTask
    canvas_in_base : ndarray, shape (R, 4, 4)
        Canvas frame in the arm's base frame per region (m), z out of the surface.
    base_poses : ndarray, shape (R, 4, 4), optional
        Base pose in the world per region (mobile arms); identity otherwise.
    park_q : ndarray, shape (dof,), optional
        Where the arm waits; default the ready pose above its first dock, or 0.15 m above the middle of
        its first stroke when it has no dock.
    rest_docks : list of ndarray, shape (4, 4)
        The arm's docks in its base frame, where it waits when it has no pen to draw (e.g. a one-pen
        drawing in a two-arm cell): above the first of them.
    """

    arm: str
    robot: Any
    pens: list[PenTask]
    canvas_in_base: np.ndarray
    base_poses: np.ndarray | None = None
    park_q: np.ndarray | None = None
    rest_docks: list[np.ndarray] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.canvas_in_base = np.asarray(self.canvas_in_base, float).reshape(-1, 4, 4)
        if self.base_poses is None:
            self.base_poses = np.repeat(np.eye(4)[None], len(self.canvas_in_base), axis=0)
        self.base_poses = np.asarray(self.base_poses, float).reshape(-1, 4, 4)


def assign_pens(
    costs: Mapping[str, Mapping[str, float]],
    layer_order: Sequence[str],
    arms: Sequence[str],
    *,
    keep_layer_order: bool = False,
) -> list[tuple[str, str]]:
    """Choose an arm for every pen and the order of the work.

    Parameters
    ----------
    costs : mapping pen -> (mapping arm -> estimated seconds)
        The arms that can draw each pen (those with its strokes and, for a gripper cell, its dock) and
        an estimate of how long it takes there.
    layer_order : sequence of str
        Pens in drawing order.
    arms : sequence of str
        Arm names, in the cell's order.
    keep_layer_order : bool
        Draw the pens strictly in layer order (inks overlap in that order), at the cost of more
        hand-overs between the arms when their pens alternate; the arm choice is the same.

    Returns
    -------
    list of (arm, pen)
        One block of consecutive pens per arm (every pen picked once: the fewest tool changes and one
        hand-over per block), arms ordered by their first layer. Among contiguous splits of the layer
        order the one with the smallest largest block wins (balance); when no contiguous split respects
        the arms' availability, each pen goes to the least-loaded arm that can draw it.
    """
    pens = [p for p in layer_order if p in costs]
    for p in pens:
        if not costs[p]:
            raise ParameterError(f"pen {p!r} cannot be drawn by any arm")
    if not pens:
        return []
    arms = list(arms)
    best: tuple[float, list[str]] | None = None
    if len(arms) == 2:
        for a, b in ((arms[0], arms[1]), (arms[1], arms[0])):
            for k in range(len(pens) + 1):
                blocks = [a] * k + [b] * (len(pens) - k)
                if all(blocks[i] in costs[p] for i, p in enumerate(pens)):
                    load = {a: 0.0, b: 0.0}
                    for arm, p in zip(blocks, pens, strict=True):
                        load[arm] += costs[p][arm]
                    score = max(load.values())
                    if best is None or score < best[0] - 1e-9:
                        best = (score, blocks)
    if best is not None:
        chosen = dict(zip(pens, best[1], strict=True))
    else:
        load = {a: 0.0 for a in arms}
        chosen = {}
        for p in sorted(pens, key=lambda p: -max(costs[p].values())):  # longest first
            arm = min(costs[p], key=lambda a: (load.get(a, 0.0) + costs[p][a], arms.index(a) if a in arms else 0))
            chosen[p] = arm
            load[arm] = load.get(arm, 0.0) + costs[p][arm]
    if keep_layer_order:
        return [(chosen[p], p) for p in pens]
    first = {a: min((i for i, p in enumerate(pens) if chosen[p] == a), default=len(pens)) for a in set(chosen.values())}
    out = []
    for a in sorted(first, key=first.get):
        out += [(a, p) for p in pens if chosen[p] == a]
    return out


def _options(speed_scale, accel_scale, grid_factor, lift_mm, travel_mm, hop_mm, step_mm, gripper_s, pause_s,
             base_speed_m_s, base_settle_s, dt, heights, path_tol_mm) -> Options:
    for name, v in (("lift_mm", lift_mm), ("travel_mm", travel_mm), ("step_mm", step_mm), ("dt", dt),
                    ("base_speed_m_s", base_speed_m_s), ("path_tol_mm", path_tol_mm)):
        if not (np.isfinite(v) and v > 0):
            raise ParameterError(f"{name} must be a positive number, got {v!r}")
    for name, v in (("hop_mm", hop_mm), ("gripper_s", gripper_s), ("pause_s", pause_s),
                    ("base_settle_s", base_settle_s)):
        if not (np.isfinite(v) and v >= 0):
            raise ParameterError(f"{name} must be >= 0, got {v!r}")
    if travel_mm < lift_mm:
        raise ParameterError(f"travel_mm ({travel_mm}) must be at least lift_mm ({lift_mm})")
    if not (0 < speed_scale <= 1):
        raise ParameterError(f"speed_scale must be in (0, 1], got {speed_scale!r}")
    return Options(float(speed_scale), float(accel_scale), int(grid_factor), lift_mm * 1e-3, travel_mm * 1e-3,
                   hop_mm * 1e-3, step_mm * 1e-3, float(gripper_s), float(pause_s), float(base_speed_m_s),
                   float(base_settle_s), float(dt), tc.check_heights(heights), float(path_tol_mm) * 1e-3)


def _joined_head(strokes: list[np.ndarray], n: int) -> np.ndarray:
    """The first ``n`` poses of the line that starts with ``strokes[0]``, through the strokes that
    go on where the last one ended (the runs of a cut stroke are one line for choosing a branch)."""
    head = [np.asarray(strokes[0])]
    total = len(head[0])
    for s in strokes[1:]:
        s = np.asarray(s)
        if total >= n or np.linalg.norm(s[0, :3, 3] - head[-1][-1, :3, 3]) > 1e-9:
            break
        head.append(s[1:])
        total += len(s) - 1
    return np.concatenate(head)[:n]


def _park_q(task: ArmTask, opts: Options, clear: Clearance | None = None) -> np.ndarray:
    if task.park_q is not None:
        q = np.asarray(task.park_q, float)
        if q.shape != (int(task.robot.dof),):
            raise ParameterError(f"arm {task.arm}: park_q must have {task.robot.dof} joint values")
        return q
    lo, hi = np.asarray(task.robot.lower, float), np.asarray(task.robot.upper, float)
    docks = [p.dock for p in task.pens if p.dock is not None] or list(task.rest_docks)
    if docks:
        # on the IK branch the drawing will use, so that no move between dock and canvas has to
        # reconfigure the arm (a branch change sweeps the pen far and low)
        seed = None
        first = next((_joined_head(p.strokes, 2000) for p in task.pens if p.strokes), None)
        if first is not None:
            head = first
            try:
                if clear is not None:
                    # the branch that keeps the most clearance (elbow up over a table), not the one
                    # with the widest singularity margins
                    seed = np.asarray(follow_any(task.robot, head, None, what="", clear=clear)[0])
                else:
                    seed = np.asarray(task.robot.follow(head, None, free_yaw=True).q[0])
                seed = wrap_centre(seed, lo, hi)
            except IKError:
                seed = None
        q = ik_near(task.robot, tc.stage_pose(docks[0], opts.heights["ready"]), seed,
                     f"arm {task.arm}: park pose above its first dock", clear)
        return q if seed is not None else wrap_centre(q, lo, hi)
    for p in task.pens:
        if p.strokes:
            # Above the first stroke, as high as the arm reaches there (a region at the edge of the
            # reach, e.g. on a wall, may not allow the full clearance).
            s = p.strokes[0]
            n_up = task.canvas_in_base[p.regions[0], :3, 2]
            last: IKError | None = None
            for extra in (0.12, 0.08, 0.04, 0.0):
                for T in (s[len(s) // 2], s[0], s[-1]):
                    try:
                        q = ik_near(task.robot, translate_poses(T.copy(), (opts.travel_m + extra) * n_up), None,
                                     f"arm {task.arm}: park pose above the canvas", clear)
                    except IKError as exc:
                        last = exc
                        continue
                    return wrap_centre(q, lo, hi)
            assert last is not None
            raise last
    return np.clip(np.zeros(int(task.robot.dof)), task.robot.lower, task.robot.upper)


def _region_order(regions: set[int], current: int) -> list[int]:
    order = sorted(regions)
    if order and abs(current - order[-1]) < abs(current - order[0]):
        order.reverse()
    return order


def _work_order(tasks: list[ArmTask], layer_order: Sequence[str] | None, concurrent: bool,
                keep_layer_order: bool) -> tuple[list[str], dict[tuple[str, str], PenTask], list[tuple[str, str]]]:
    """The layer order, each (arm, pen)'s task and the (arm, pen) blocks in the order they are drawn."""
    names = [t.arm for t in tasks]
    pen_of = {(t.arm, p.pen): p for t in tasks for p in t.pens if p.strokes}
    if layer_order is None:
        layer_order = [p.pen for _, p in sorted(((p.layer, p.pen), p) for t in tasks for p in t.pens)]
        layer_order = list(dict.fromkeys(layer_order))
    # seconds estimate per pen and arm: pen-down length at a nominal 30 mm/s (only the balance uses it)
    costs: dict[str, dict[str, float]] = {}
    for (arm, pen), p in pen_of.items():
        costs.setdefault(pen, {})[arm] = p.length_m / 0.03 + 1.0
    if concurrent:
        order = [(t.arm, pen) for t in tasks for pen in layer_order if (t.arm, pen) in pen_of]
    else:
        order = assign_pens(costs, layer_order, names, keep_layer_order=keep_layer_order)
    # A pen whose strokes are split between arms (placement mode "split") is drawn by every arm that
    # holds some of them: the other arms follow right after the chosen one, with their own pen.
    for arm_pen in pen_of:
        if arm_pen not in order:
            last = max(i for i, (_a, p) in enumerate(order) if p == arm_pen[1])
            order.insert(last + 1, arm_pen)
    return list(layer_order), pen_of, order


@dataclass
class _Tally:
    """What the job planner counts while it appends pens: tool changes, pauses, base moves, the ink
    of each pen of a colour (m, pen after pen) and the strokes done (for ``on_progress``)."""

    n_strokes: int
    on_progress: Callable[[float], None] | None
    tool_changes: int = 0
    pauses: int = 0
    base_moves: int = 0
    strokes_done: int = 0
    ink: dict[str, list[float]] = field(default_factory=dict)


def _pause(tl: Timeline, opts: Options, what: str, pen: str, tally: _Tally) -> None:
    """A manual pen change: the operator's nominal time, as an event and a hold."""
    tl.events.append(Event(tl.t_end, tl.t_end + opts.pause_s, "pause", what, tl.region))
    tl.hold(opts.pause_s, "pause", layer=pen)
    tally.pauses += 1


def _take_pen(pl: ArmPlanner, tl: Timeline, opts: Options, pen: str, docks: list, li: int, n_lives: int,
              tally: _Tally) -> None:
    """Pen life ``li`` of ``n_lives`` into the gripper: the previous one back to its dock and the next
    dock's picked (an operator refill once every dock's pen is used), or a manual change."""
    note = f", pen {li + 1} of {n_lives}" if n_lives > 1 else ""
    if not docks:
        _pause(tl, opts, f"change pen to {pen}" if li == 0 else f"change to a fresh {pen} pen{note}", pen,
               tally)
        return
    if li > 0:
        prev = docks[(li - 1) % len(docks)]
        pl.toolchange(prev[0], tc.place_ops(opts.heights), pen, first_to_ready=True, dock_index=prev[1])
    dock, dock_index = docks[li % len(docks)]
    if li >= len(docks):  # every dock's pen of this colour is used: the operator refills one
        _pause(tl, opts, f"put a fresh {pen} pen in dock {dock_index}{note}", pen, tally)
    pl.toolchange(dock, tc.pick_ops(opts.heights), pen, first_to_ready=True, dock_index=dock_index)
    tally.tool_changes += 1


def _draw_life(pl: ArmPlanner, tl: Timeline, opts: Options, task: ArmTask, p: PenTask, life: range,
               park: np.ndarray, tally: _Tally) -> None:
    """The strokes one pen life draws, region by region (a mobile base moves between them)."""
    groups: dict[int, list[np.ndarray]] = {}
    for j in life:
        groups.setdefault(int(p.regions[j]), []).append(p.strokes[j])
    far = True
    for r in _region_order(set(groups), tl.region):
        if r != tl.region:
            pl.clear_ptp(park, tl.region, "park", layer=None)
            d = float(np.linalg.norm(task.base_poses[r][:3, 3] - task.base_poses[tl.region][:3, 3]))
            dur = d / opts.base_speed_m_s + opts.base_settle_s
            tl.events.append(Event(tl.t_end, tl.t_end + dur, "base_move", f"move base to region {r}", r))
            tl.hold(dur, "base_move", layer=None)
            tl.region = r
            tally.base_moves += 1
            far = True
        pl.draw_strokes(groups[r], p.pen, r, from_far=far)
        far = False
        tally.strokes_done += len(groups[r])
        if tally.on_progress is not None:
            tally.on_progress(tally.strokes_done / tally.n_strokes)


def _draw_pen(pl: ArmPlanner, tl: Timeline, opts: Options, task: ArmTask, p: PenTask, park: np.ndarray,
              tally: _Tally) -> None:
    """One (arm, pen) block: every life of the pen (pens that run dry; the docks' pens used in turn)
    picked and drawn, the last one put back."""
    pen = p.pen
    lengths = p.stroke_lengths_m
    lives = pen_lives(len(p.strokes), fresh_pen_starts(lengths, p.runs, p.max_length_m))
    docks = [] if p.dock is None else [(p.dock, p.dock_index), *p.spares]
    for li, life in enumerate(lives):
        _take_pen(pl, tl, opts, pen, docks, li, len(lives), tally)
        tally.ink.setdefault(pen, []).append(float(lengths[life.start:life.stop].sum()))
        _draw_life(pl, tl, opts, task, p, life, park, tally)
    if docks:
        last = docks[(len(lives) - 1) % len(docks)]
        pl.toolchange(last[0], tc.place_ops(opts.heights), pen, first_to_ready=True, dock_index=last[1])


def _trajectories(tasks: list[ArmTask], tls: dict[str, Timeline], planners: dict[str, ArmPlanner],
                  opts: Options, canvas_size_mm: tuple[float, float] | None, clock: float, concurrent: bool
                  ) -> tuple[dict[str, ArmTrajectory], dict[str, float], float, int]:
    """Each arm's timeline as its :class:`ArmTrajectory` (held at park to ``clock`` unless the arms are
    coordinated later), with the seconds per layer, the seconds of no layer and the sample count."""
    arms: dict[str, ArmTrajectory] = {}
    drawing_s: dict[str, float] = {}
    other_s = 0.0
    n_samples = 0
    for t in tasks:
        tl = tls[t.arm]
        if not concurrent:
            tl.hold(clock - tl.t_end, "park", layer=None, account=False)
        tt, q, qd, pen_arr, base = tl.arrays()
        n_samples += len(tt)
        for name, s in tl.layer_s.items():
            drawing_s[name] = drawing_s.get(name, 0.0) + s
        other_s += tl.other_s
        arms[t.arm] = ArmTrajectory(
            arm=t.arm, model=str(getattr(t.robot, "name", "")), joint_names=list(t.robot.joint_names),
            t=tt, q=q, qd=qd, pen=pen_arr, segments=tl.segments, gripper=tl.gripper, events=tl.events,
            base_pose_index=base, base_poses=t.base_poses, canvas_in_base=t.canvas_in_base,
            canvas_size_mm=None if canvas_size_mm is None else (float(canvas_size_mm[0]), float(canvas_size_mm[1])),
            planned=planners[t.arm].planned, speed_scale=opts.speed_scale,
            accel_scale=opts.accel_scale, docks={p.pen: p.dock_index for p in t.pens if p.dock_index >= 0},
            syncs=list(tl.syncs))
    return arms, drawing_s, other_s, n_samples


def plan_tasks(
    tasks: Sequence[ArmTask],
    *,
    layer_order: Sequence[str] | None = None,
    canvas_size_mm: tuple[float, float] | None = None,
    speed_scale: float = 0.2,
    accel_scale: float = 1.0,
    grid_factor: int = 4,
    lift_mm: float = 10.0,
    travel_mm: float = 30.0,
    hop_mm: float = 50.0,
    step_mm: float = 1.0,
    heights: Mapping[str, float] | None = None,
    gripper_s: float = 1.0,
    pause_s: float = 30.0,
    base_speed_m_s: float = 0.3,
    base_settle_s: float = 2.0,
    dt: float = 0.01,
    keep_layer_order: bool = False,
    path_tol_mm: float = 0.05,
    collision: Any = None,
    gripper: str = "robotiq-3f",
    concurrent: bool = False,
    cell: Any = None,
    on_progress: Callable[[float], None] | None = None,
) -> MotionPlan:
    """Plan and time the complete job of one or more arms.

    Parameters
    ----------
    tasks : sequence of ArmTask
    layer_order : sequence of str, optional
        Pens in drawing order (default: by ``PenTask.layer``).
    canvas_size_mm : (float, float), optional
        Canvas extent from its origin (mm), used by the validator's contact check.
    speed_scale, accel_scale : float
        Fractions of the joint velocity / acceleration limits (0.2 as the paper), for every motion.
    grid_factor : int
        TOPP grid points per waypoint interval (see :func:`tspbot.motion.timing.time_path`).
    lift_mm, travel_mm, hop_mm : float
        Pen-up height for hops of at most ``hop_mm`` between strokes, travel height otherwise (mm).
    step_mm : float
        Waypoint spacing of generated Cartesian moves (approach, lift, travel, tool changes), mm.
    heights : mapping, optional
        Tool-change stage heights (m), see :data:`tspbot.motion.toolchange.DEFAULT_HEIGHTS`.
    gripper_s : float
        Time each gripper command takes (s).
    pause_s : float
        Nominal time of a manual pen change (s), counted in the estimate.
    base_speed_m_s, base_settle_s : float
        Mobile base speed (m/s) and settle time after each move (s).
    dt : float
        Sample step of joint-space moves (s).
    keep_layer_order : bool
        See :func:`assign_pens`.
    path_tol_mm : float
        How far (mm) the pen tip may stray from the planned polyline between waypoints while drawing;
        pieces that stray further are cut at a waypoint (a stop) and timed again. Half the validator's
        default tolerance.
    collision : tspbot.collision.CollisionModel, optional
        With it, IK branches, park poses and joint moves are chosen to keep the cell's safety margin
        from the arm itself and the environment (the collision gate still checks the whole plan).
    gripper : str
        The cell's gripper (``"fixed"``: the pen is always held), for the collision bodies.
    concurrent : bool
        Two arms drawing at once: each arm plans all its pens (layer order) as if alone, then
        :func:`tspbot.motion.coordinate.coordinate` puts them on one clock, the second arm waiting
        wherever their swept volumes would come within the margin, with interlocks at every block
        boundary. Needs ``collision`` and ``cell``.
    on_progress : callable, optional
        Called with the share of the strokes planned (0..1) after each pen's strokes in a region.

    Returns
    -------
    MotionPlan

    Raises
    ------
    IKError
        Naming the pen, stroke or tool-change stage that has no continuous IK.
    ParameterError
        On impossible options.
    """
    start = time.process_time()
    opts = _options(speed_scale, accel_scale, grid_factor, lift_mm, travel_mm, hop_mm, step_mm, gripper_s,
                    pause_s, base_speed_m_s, base_settle_s, dt, heights, path_tol_mm)
    tasks = list(tasks)
    names = [t.arm for t in tasks]
    if len(set(names)) != len(names):
        raise ParameterError(f"duplicate arm names: {names}")
    if concurrent and (len(tasks) != 2 or collision is None or cell is None):
        raise ParameterError("concurrent planning needs two arms, the collision model and the cell")
    by_arm = {t.arm: t for t in tasks}
    layer_order, pen_of, order = _work_order(tasks, layer_order, concurrent, keep_layer_order)

    tls: dict[str, Timeline] = {}
    planners: dict[str, ArmPlanner] = {}
    parks: dict[str, np.ndarray] = {}
    for t in tasks:
        clear = None
        if collision is not None and t.arm in collision.arms:
            clear = Clearance(collision, t.robot, t.arm, t.base_poses[0], gripper=gripper)
        parks[t.arm] = _park_q(t, opts, clear)
        tls[t.arm] = Timeline(parks[t.arm], 0)
        planners[t.arm] = ArmPlanner(t.robot, t.arm, tls[t.arm], opts, t.canvas_in_base, canvas_size_mm, clear)
    clock = 0.0
    tally = _Tally(max(1, sum(len(p.strokes) for p in pen_of.values())), on_progress)
    # Interlocks (two arms): an arm leaves its park pose only after the other has signalled that it is
    # back at its own; the hold before that is a "wait" (the programs wait on the signal, not the clock).
    passed: dict[str, int] = {a: 0 for a in names}
    for k, (arm, pen) in enumerate(order):
        tl, pl = tls[arm], planners[arm]
        # concurrent: each arm on its own clock (coordinate() adds the waits and the interlocks)
        other = next((a for a in names if a != arm), None) if len(names) == 2 and not concurrent else None
        if other is not None and k > 0 and order[k - 1][0] != arm:
            tl.hold(clock - tl.t_end, "wait", layer=None, account=False)
            passed[arm] = tl.sync(other, passed[other], f"{other} back at its park pose; start {pen}")
        elif not concurrent:
            tl.hold(clock - tl.t_end, "park", layer=None, account=False)
        _draw_pen(pl, tl, opts, by_arm[arm], pen_of[(arm, pen)], parks[arm], tally)
        last_of_arm = k + 1 == len(order) or order[k + 1][0] != arm
        if last_of_arm:
            pl.clear_ptp(parks[arm], tl.region, "park", layer=None)
            if other is not None:
                passed[arm] = tl.sync(other, 0, f"at the park pose after {pen}: {other} may go")
        clock = tl.t_end
    arms, drawing_s, other_s, n_samples = _trajectories(tasks, tls, planners, opts, canvas_size_mm, clock,
                                                        concurrent)
    coord = None
    if concurrent:
        from .coordinate import coordinate

        arms, coord = coordinate(arms, {t.arm: t.robot for t in tasks}, collision, cell, dt=0.01)
        clock = max(a.duration for a in arms.values())
        other_s = 0.0
    drawing_min = {p: drawing_s.get(p, 0.0) / 60.0 for p in layer_order if p in drawing_s}
    stats = {"seconds": time.process_time() - start, "tool_changes": tally.tool_changes,
             "pauses": tally.pauses, "sync_points": int(sum(len(tl.syncs) for tl in tls.values())),
             "base_moves": tally.base_moves, "samples": n_samples,
             "strokes": int(sum(pl.n_strokes for pl in planners.values())),
             "pens": {pen: {"ink_m": round(sum(v), 3), "pens_used": len(v),
                            "ink_per_pen_m": [round(x, 3) for x in v]} for pen, v in tally.ink.items()}}
    if coord is not None:
        stats["concurrent"] = coord.to_dict()
        stats["sync_points"] = int(sum(len(a.syncs) for a in arms.values()))
    return MotionPlan(arms=arms, order=order, drawing_min=drawing_min, other_min=other_s / 60.0,
                      total_min=clock / 60.0, speed_scale=opts.speed_scale, stats=stats)


def tasks_from_placement(placement, cell) -> tuple[list[ArmTask], list[str], tuple[float, float]]:
    """The :class:`ArmTask` list of a :class:`tspbot.cell.Placement` (the only coupling to its fields).

    Returns
    -------
    tasks : list of ArmTask
    layer_order : list of str
        Pen names in layer order.
    canvas_size_mm : (float, float)
        Extent of the canvas surface from its origin (mm): the cell's surface or the drawing's rectangle,
        whichever reaches further.
    """
    from tspbot.robot import load

    tasks = []
    layer_of: dict[str, int] = {}
    for aw in placement.arms:
        robot = load(aw.model, tcp=aw.tcp_m)
        pens = []
        for pw in aw.pens:
            layer_of[pw.pen.name] = pw.layer
            dock_index = -1 if pw.dock_pose is None else _cell_dock_index(cell, aw, pw.dock_pose)
            docked = pw.dock_pose is not None and cell.tool.gripper != "fixed"
            pens.append(PenTask(
                pen=pw.pen.name, layer=pw.layer, strokes=[s.poses for s in pw.strokes],
                regions=[int(s.region) for s in pw.strokes],
                dock=np.asarray(pw.dock_pose) if docked else None,
                canvas_mm=[s.canvas_mm for s in pw.strokes], dock_index=dock_index,
                runs=[int(s.run) for s in pw.strokes], max_length_m=pw.max_length_m,
                spares=[(np.asarray(pose), _cell_dock_index(cell, aw, pose)) for _d, pose in pw.spares]
                if docked else []))
        rest = [] if pens or cell.tool.gripper == "fixed" else [
            inv_pose(aw.base) @ np.asarray(d.pose) for d in cell.docks if d.arm == aw.name]
        tasks.append(ArmTask(arm=aw.name, robot=robot, pens=pens, canvas_in_base=np.stack(aw.canvas_in_base),
                             base_poses=np.stack(aw.region_bases), rest_docks=rest))
    order = sorted(layer_of, key=layer_of.get)
    r = placement.canvas
    surface = getattr(cell, "canvas", None)
    w = max(float(r.x + r.w), float(getattr(surface, "max_w_mm", 0.0)))
    h = max(float(r.y + r.h), float(getattr(surface, "max_h_mm", 0.0)))
    return tasks, order, (w, h)


def _cell_dock_index(cell, aw, dock_pose: np.ndarray) -> int:
    """Index in ``cell.docks`` of the dock of arm ``aw`` seated at ``dock_pose`` (its base frame); -1."""
    world = np.asarray(aw.base) @ np.asarray(dock_pose)
    return next((k for k, d in enumerate(cell.docks)
                 if d.arm == aw.name and np.allclose(np.asarray(d.pose), world, atol=1e-6)), -1)


def plan_motion(placement, cell, *, speed_scale: float | None = None, **options: Any) -> MotionPlan:
    """Plan the complete motion of a placed drawing.

    Parameters
    ----------
    placement : tspbot.cell.Placement
    cell : tspbot.cell.Cell
        Gives the tool (gripper or fixed pen), the dock geometry, lift/travel heights, the base speed.
    speed_scale : float, optional
        Fraction of the maximum joint speed; default the cell's (0.2 in the presets, as the paper).
    **options
        Passed on to :func:`plan_tasks` (``grid_factor``, ``gripper_s``, ``pause_s``, ...).

    Returns
    -------
    MotionPlan
    """
    from tspbot.collision import collision_model

    tasks, order, size = tasks_from_placement(placement, cell)
    g = cell.dock_geometry
    kw: dict[str, Any] = {
        "lift_mm": float(placement.lift_mm), "travel_mm": float(placement.travel_mm),
        "heights": {"ready": g.ready_m, "approach": g.approach_m, "half_grasp": g.half_grasp_m,
                    "vertical_lift": g.vertical_lift_m, "full_grasp": g.full_grasp_m},
    }
    if cell.mobile_base is not None:
        kw["base_speed_m_s"] = float(cell.mobile_base.vmax_m_s)
    kw["collision"] = collision_model(cell, {t.arm: t.robot for t in tasks})
    kw["gripper"] = cell.tool.gripper
    kw["concurrent"] = getattr(placement, "mode", "shared") == "concurrent"
    kw["cell"] = cell
    kw.update(options)
    s = float(cell.speed_scale) if speed_scale is None else float(speed_scale)
    return plan_tasks(tasks, layer_order=order, canvas_size_mm=size, speed_scale=s, **kw)
