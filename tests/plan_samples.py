"""Real :mod:`tspbot.motion` plan objects built straight from synthetic joint samples.

The export and sim tests need plans for shapes the planner would take long to produce (a sine that
never rests, rest-to-rest moves at an exact acceleration, interlocked pieces), so they build the
planner's own dataclasses (:class:`~tspbot.motion.ArmTrajectory`, :class:`~tspbot.motion.Segment`,
:class:`~tspbot.motion.MotionPlan`) from those samples instead of running it: what the exporters and
the replay read is then exactly what a real plan gives them. `tests/export/test_robot_streams.py`
and `tests/sim/test_with_real_stages.py` run the same code on plans from the planner itself.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from tspbot.motion.trajectory import ArmTrajectory, MotionPlan, Segment


def segment(t: np.ndarray, kind: str, t0: float, t1: float, pen: int = 0, layer: str | None = None,
            *, stroke: int = -1, region: int = 0) -> Segment:
    """The :class:`Segment` over the samples of ``t`` within ``t0 .. t1`` (s), both ends included."""
    t = np.asarray(t, dtype=np.float64)
    i0 = int(np.searchsorted(t, t0 - 1e-9, "left"))
    i1 = int(np.searchsorted(t, t1 + 1e-9, "right")) - 1
    return Segment(kind, float(t0), float(t1), int(pen), stroke, i0, i1, layer, region)


def trajectory(arm: str, model: Any, joint_names: Iterable[str], t: Any, q: Any, *,
               pen: Any = None, qd: Any = None, segments: Iterable[Segment] = (),
               speed_scale: float = 1.0, **fields: Any) -> ArmTrajectory:
    """An :class:`ArmTrajectory` of samples ``t`` (s), ``q`` (rad).

    ``model`` is a robot name of :mod:`tspbot.robot` (what the planner stores); the sim tests give
    their toy robot object instead, which the replay uses for its FK. ``qd`` defaults to the samples'
    central differences, ``pen`` to all up; ``speed_scale`` to 1 (planned at the joints' full speed,
    so that the limit checks test the model's limits themselves).
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if qd is None:
        qd = np.gradient(q, t, axis=0) if len(t) > 1 else np.zeros_like(q)
    pen = np.zeros(len(t), np.int8) if pen is None else np.asarray(pen, dtype=np.int8)
    return ArmTrajectory(arm, model, list(joint_names), t, q, np.asarray(qd, dtype=np.float64), pen,
                         list(segments), speed_scale=speed_scale, **fields)


def motion_plan(arms: Mapping[str, ArmTrajectory]) -> MotionPlan:
    """A :class:`MotionPlan` of ``arms`` (no layer order or timing summary: the exporters read none)."""
    arms = dict(arms)
    total_s = max((a.duration for a in arms.values()), default=0.0)
    return MotionPlan(arms, order=[], drawing_min={}, other_min=total_s / 60.0, total_min=total_s / 60.0,
                      speed_scale=min((a.speed_scale for a in arms.values()), default=1.0))
