"""Motion: the drawing job as timed joint trajectories, and the validator that gates their export.

Public API
----------
- :func:`plan_motion` (a :class:`tspbot.cell.Placement` -> :class:`MotionPlan`), :func:`plan_tasks`
  (the same from :class:`ArmTask` objects), :func:`assign_pens`.
- :func:`time_path` (time-optimal timing of a joint path under joint limits), :func:`ptp`,
  :class:`TimedPath`.
- :func:`validate` -> :class:`ValidationReport`, raising :class:`tspbot.errors.ValidationError`.
- Result types :class:`MotionPlan`, :class:`ArmTrajectory`, :class:`Segment`, :class:`GripperEvent`,
  :class:`Event`; tool changes in :mod:`tspbot.motion.toolchange`.
"""

from __future__ import annotations

from .job import ArmTask, PenTask, assign_pens, plan_motion, plan_tasks, tasks_from_placement
from .timing import TimedPath, ptp, time_path
from .trajectory import SEGMENT_KINDS, ArmTrajectory, Event, GripperEvent, MotionPlan, Segment
from .validate import ValidationReport, validate

__all__ = [
    "SEGMENT_KINDS",
    "ArmTask",
    "ArmTrajectory",
    "Event",
    "GripperEvent",
    "MotionPlan",
    "PenTask",
    "Segment",
    "TimedPath",
    "ValidationReport",
    "assign_pens",
    "plan_motion",
    "plan_tasks",
    "ptp",
    "tasks_from_placement",
    "time_path",
    "validate",
]
