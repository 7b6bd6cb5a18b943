"""The result types of motion planning: :class:`Segment`, :class:`ArmTrajectory`, :class:`MotionPlan`.

Times are seconds on one clock shared by all arms of a plan (an arm that waits holds its pose), joint
values radians, poses metres in the arm's base frame, canvas lengths millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tspbot.errors import ParameterError
from tspbot.motion.interpolate import interpolate_joints

__all__ = ["SEGMENT_KINDS", "ArmTrajectory", "Event", "GripperEvent", "MotionPlan", "Segment", "SyncPoint",
           "pen_and_regions"]

#: Kinds of trajectory segment.
SEGMENT_KINDS = ("draw", "travel", "approach", "lift", "toolchange", "park", "base_move", "pause", "wait")


@dataclass(frozen=True)
class Segment:
    """A contiguous piece of an arm's trajectory.

    Attributes
    ----------
    kind : str
        One of :data:`SEGMENT_KINDS`.
    t0, t1 : float
        Time span (s).
    pen : int
        1 when the pen touches the canvas during the whole segment (``draw``), else 0.
    stroke : int
        Index of the stroke (into :attr:`ArmTrajectory.planned`) for ``draw``/``approach``/``lift``; -1
        otherwise.
    i0, i1 : int
        First and last sample index (inclusive; neighbouring segments share their boundary sample).
    layer : str or None
        Pen (layer) name the segment works for; None for work that belongs to no layer (parking, waiting).
    region : int
        Base pose index (mobile cells), 0 otherwise.
    dock : int
        For a ``toolchange``: the index of the cell dock it works at (its holder and pen may touch
        the tool); -1 otherwise or when unknown (the pen's dock is then assumed).
    """

    kind: str
    t0: float
    t1: float
    pen: int
    stroke: int
    i0: int
    i1: int
    layer: str | None = None
    region: int = 0
    dock: int = -1

    @property
    def duration(self) -> float:
        return self.t1 - self.t0


@dataclass(frozen=True)
class GripperEvent:
    """Gripper command ``"open"``, ``"half"`` or ``"closed"`` issued at time ``t`` (s)."""

    t: float
    command: str
    pen: str | None = None
    stage: str = ""


@dataclass(frozen=True)
class Event:
    """Something that is not a joint motion: ``"pause"`` (manual pen change) or ``"base_move"``."""

    t0: float
    t1: float
    kind: str
    message: str
    region: int = 0


@dataclass(frozen=True)
class SyncPoint:
    """An interlock between two arms at a rest point of this arm's trajectory.

    Before going on at time ``t`` (s, nominal) from sample ``i``, the arm waits until ``other`` has
    passed ``wait_for`` of its own sync points, then counts this one (``index``, from 1) as passed and
    says so to ``other``. ``t`` is when the nominal plan gets there; a late arm simply waits longer.
    """

    t: float
    i: int
    index: int
    other: str
    wait_for: int
    reason: str = ""


def pen_and_regions(segments: list[Segment], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per sample of a trajectory of ``n`` samples: ``pen`` (1 within a pen-down segment, its end
    samples included) and the base region of the segment it lies in, (n,) int8 and (n,) int32."""
    pen = np.zeros(n, np.int8)
    base = np.zeros(n, np.int32)
    for s in segments:  # a sample shared by two segments takes the later one's region
        base[s.i0 : s.i1 + 1] = s.region
        if s.pen:  # and is down if either segment is
            pen[s.i0 : s.i1 + 1] = 1
    return pen, base


@dataclass(eq=False)
class ArmTrajectory:
    """Everything one arm does, sampled.

    Attributes
    ----------
    arm : str
        Arm name in the cell.
    model : str
        Robot model name (``"ur5e"``, ``"iiwa7"``).
    joint_names : list of str
    t : ndarray, shape (T,)
        Sample times (s), non-decreasing, on the plan's shared clock.
    q, qd : ndarray, shape (T, dof)
        Joint positions (rad) and velocities (rad/s).
    pen : ndarray, shape (T,), int8
        1 where the pen touches the canvas.
    segments : list of Segment
    gripper : list of GripperEvent
    events : list of Event
    base_pose_index : ndarray, shape (T,), int32
        Index into ``base_poses`` of the base pose at each sample (all 0 for a fixed arm).
    base_poses : ndarray, shape (R, 4, 4)
        Arm base pose in the world (m) per region.
    canvas_in_base : ndarray, shape (R, 4, 4)
        Canvas frame in the arm's base frame per region (origin top-left, z out of the surface).
    canvas_size_mm : tuple of float
        Canvas width and height (mm), for the contact check.
    planned : list of ndarray, shape (N, 3)
        Pen-tip path of each stroke as planned (m, in the base frame of its region).
    speed_scale, accel_scale : float
        Fractions of the joint velocity and acceleration limits the trajectory was planned for.
    docks : dict of str to int
        Per pen, the index of the cell dock this arm picks it from (tool-change contacts are allowed
        with that dock only).
    syncs : list of SyncPoint
        Where this arm waits for the other arm and signals it (dual-arm interlocks), in time order.
    """

    arm: str
    model: str
    joint_names: list[str]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    pen: np.ndarray
    segments: list[Segment]
    gripper: list[GripperEvent] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    base_pose_index: np.ndarray | None = None
    base_poses: np.ndarray | None = None
    canvas_in_base: np.ndarray | None = None
    canvas_size_mm: tuple[float, float] | None = None
    planned: list[np.ndarray] = field(default_factory=list)
    speed_scale: float = 0.2
    accel_scale: float = 1.0
    docks: dict[str, int] = field(default_factory=dict)
    syncs: list[SyncPoint] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.base_pose_index is None:
            self.base_pose_index = np.zeros(len(self.t), np.int32)

    @property
    def duration(self) -> float:
        """Time of the last sample (s)."""
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def _segment_at(self, t: np.ndarray) -> np.ndarray:
        t0 = np.array([s.t0 for s in self.segments])
        return np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(self.segments) - 1)

    def resample(self, dt: float) -> ArmTrajectory:
        """The same motion at a uniform time step ``dt`` (s), both ends included.

        Positions and velocities between the samples come from
        :func:`~tspbot.motion.interpolate.interpolate_joints` (the exporters' interpolant, which keeps
        the plan's acceleration limit); ``pen`` and ``base_pose_index`` follow the segment each new
        sample falls in (a draw segment's end samples keep pen 1).
        """
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt must be a positive number of seconds, got {dt!r}")
        T = self.duration
        n = max(int(np.ceil(T / dt)), 1)
        t = np.linspace(0.0, T, n + 1) if T > 0 else np.zeros(1)
        if len(self.t) == 0:
            raise ParameterError(f"arm {self.arm}: an empty trajectory cannot be resampled")
        q, qd = interpolate_joints(self.t, self.q, self.qd, t)
        if qd is None:  # a single instant: the pose held
            qd = np.zeros((len(t), self.dof))
        seg_idx = self._segment_at(t)
        segs = []
        for k, s in enumerate(self.segments):
            m = np.nonzero(seg_idx == k)[0]
            if len(m) == 0:
                continue
            i1 = min(int(m[-1]) + 1, n) if k + 1 < len(self.segments) else int(m[-1])
            segs.append(replace(s, i0=int(m[0]), i1=i1))
        pen, base = pen_and_regions(segs, len(t))
        return replace(self, t=t, q=q, qd=qd, pen=pen, segments=segs, base_pose_index=base)

    def to_table(self) -> tuple[list[str], np.ndarray]:
        """Columns ``["t", *joint_names, "pen"]`` and the (T, dof + 2) float64 array, ready for CSV."""
        cols = ["t", *self.joint_names, "pen"]
        return cols, np.column_stack([self.t, self.q, self.pen.astype(np.float64)])


@dataclass(eq=False)
class MotionPlan:
    """The complete motion of a job.

    Attributes
    ----------
    arms : dict of str to ArmTrajectory
        One per arm, all on one clock from 0 to :attr:`duration`.
    order : list of (arm, pen)
        The order in which the pens are drawn.
    drawing_min : dict of str to float
        Minutes of each layer (pen): its tool changes, approaches, strokes and travel.
    other_min : float
        Minutes belonging to no layer (parking, base moves, manual pen-change pauses).
    total_min : float
        The plan's duration in minutes: ``sum(drawing_min.values()) + other_min`` when the arms work
        one at a time; the makespan when they draw at once (``stats["concurrent"]`` then has each
        arm's busy and waiting minutes).
    speed_scale : float
    stats : dict
        ``seconds`` (CPU time to plan), ``tool_changes``, ``samples``, ``strokes``, ``pauses``,
        ``base_moves``.
    """

    arms: dict[str, ArmTrajectory]
    order: list[tuple[str, str]]
    drawing_min: dict[str, float]
    other_min: float
    total_min: float
    speed_scale: float
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Duration of the whole job (s)."""
        return max((a.duration for a in self.arms.values()), default=0.0)
