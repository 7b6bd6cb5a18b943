"""One arm's samples on the plan clock as the job planner builds them: :class:`Timeline` (timed pieces
appended end to end, with their segments, events and per-layer time) and the planner's :class:`Options`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tspbot.errors import IKError

from .timing import TimedPath
from .trajectory import Event, GripperEvent, Segment, SyncPoint, pen_and_regions

__all__ = ["Options", "Timeline"]


@dataclass(frozen=True)
class Options:
    speed_scale: float
    accel_scale: float
    grid_factor: int
    lift_m: float
    travel_m: float
    hop_m: float
    step_m: float
    gripper_s: float
    pause_s: float
    base_speed_m_s: float
    base_settle_s: float
    dt: float
    heights: dict[str, float]
    path_tol_m: float = 5e-5


class Timeline:
    """Appends timed pieces to one arm's samples on the plan clock."""

    def __init__(self, q0: np.ndarray, region: int = 0) -> None:
        self.t = [np.zeros(1)]
        self.q = [np.asarray(q0, float)[None, :].copy()]
        self.qd = [np.zeros((1, len(q0)))]
        self.n = 1
        self.t_end = 0.0
        self.q_end = np.asarray(q0, float).copy()
        self.region = region
        self.dock = -1  # the cell dock a tool change works at (recorded on its segments)
        self.segments: list[Segment] = []
        self.gripper: list[GripperEvent] = []
        self.events: list[Event] = []
        self.layer_s: dict[str, float] = {}
        self.other_s = 0.0
        self.syncs: list[SyncPoint] = []

    def sync(self, other: str, wait_for: int, reason: str) -> int:
        """Add an interlock at the current end (the arm is at rest here); returns its index (from 1)."""
        index = len(self.syncs) + 1
        self.syncs.append(SyncPoint(self.t_end, self.n - 1, index, other, int(wait_for), reason))
        return index

    def _account(self, layer: str | None, dur: float) -> None:
        if layer is None:
            self.other_s += dur
        else:
            self.layer_s[layer] = self.layer_s.get(layer, 0.0) + dur

    def add(self, tp: TimedPath, kind: str, *, pen: int = 0, stroke: int = -1, layer: str | None = None) -> None:
        """Append a timed piece that starts where the timeline ends."""
        if np.max(np.abs(tp.q[0] - self.q_end)) > 1e-6:
            raise IKError(f"internal: {kind} piece starts {np.max(np.abs(tp.q[0] - self.q_end)):.2e} rad "
                          f"away from where the arm is")
        if tp.duration <= 0.0:
            return
        i0 = self.n - 1
        t0 = self.t_end
        self.t.append(tp.t[1:] + t0)
        self.q.append(tp.q[1:])
        self.qd.append(tp.qd[1:])
        self.n += len(tp.t) - 1
        self.t_end = t0 + tp.duration
        self.q_end = tp.q[-1].copy()
        self.segments.append(Segment(kind, t0, self.t_end, pen, stroke, i0, self.n - 1, layer, self.region,
                                     self.dock if kind == "toolchange" else -1))
        self._account(layer, tp.duration)

    def hold(self, duration: float, kind: str, *, layer: str | None = None, account: bool = True) -> None:
        """Stay still for ``duration`` s (one more sample at the end).

        ``account=False`` for waiting while another arm works: that time is already the other arm's.
        """
        if duration <= 0.0:
            return
        i0 = self.n - 1
        t0 = self.t_end
        self.t.append(np.array([t0 + duration]))
        self.q.append(self.q_end[None, :].copy())
        self.qd.append(np.zeros((1, len(self.q_end))))
        self.n += 1
        self.t_end = t0 + duration
        self.segments.append(Segment(kind, t0, self.t_end, 0, -1, i0, self.n - 1, layer, self.region,
                                     self.dock if kind == "toolchange" else -1))
        if account:
            self._account(layer, duration)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.concatenate(self.t)
        q = np.concatenate(self.q)
        qd = np.concatenate(self.qd)
        pen, base = pen_and_regions(self.segments, len(t))
        return t, q, qd, pen, base
