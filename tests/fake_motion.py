"""Minimal stand-ins for tspbot.motion's trajectory types, shared by the export and sim tests.

The exporters and the simulation read only these attributes of a trajectory, so their tests can build
plans for toy robots (a SCARA arm, a UR-shaped joint set) without the planner. `tests/sim/
test_with_real_stages.py` checks the same code on real plans.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Seg:
    """Shaped like tspbot.motion.Segment: ``pen`` the contact flag, ``layer`` the pen name."""

    kind: str
    t0: float
    t1: float
    pen: int
    layer: str | int | None = None


@dataclass
class ArmTraj:
    """Shaped like tspbot.motion.ArmTrajectory (``model`` a robot object or a model name)."""

    arm: str
    model: object
    joint_names: list
    t: np.ndarray
    q: np.ndarray
    pen: np.ndarray
    segments: list = field(default_factory=list)
    gripper: list = field(default_factory=list)
    syncs: list = field(default_factory=list)  # SyncPoint-shaped (t, index, other, wait_for, ...)
