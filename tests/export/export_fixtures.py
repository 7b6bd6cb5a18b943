"""Fixtures for the exporters: drawings and UR-shaped joint trajectories (no robot package needed)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from fake_motion import ArmTraj, Seg

UR = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]


@dataclass
class Model:
    name: str = "ur5e"
    joint_names: list = field(default_factory=lambda: list(UR))
    lower: np.ndarray = field(default_factory=lambda: np.full(6, -2 * np.pi))
    upper: np.ndarray = field(default_factory=lambda: np.full(6, 2 * np.pi))
    vmax: np.ndarray = field(default_factory=lambda: np.full(6, np.pi))


@dataclass
class Event:
    """Shaped like tspbot.motion.GripperEvent."""

    t: float
    command: str
    pen: str | None = None


@dataclass
class Plan:
    arms: dict


def ur_traj(
    arm: str = "left", n: int = 400, dt: float = 0.008, seed: int = 0, prefix: str = ""
) -> ArmTraj:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    phase = rng.uniform(0, 2 * np.pi, 6)
    q = 0.6 * np.sin(0.8 * t[:, None] + phase) + np.array([0.0, -1.2, 1.4, -1.7, -1.57, 0.0])
    i0, i1 = max(1, min(int(0.5 / dt), n - 2)), min(int(2.0 / dt), n - 1)
    pen = np.zeros(n, np.int8)
    pen[i0:i1] = 1
    segs = [
        Seg("travel", 0.0, t[i0 - 1], 0, "cyan"),
        Seg("draw", t[i0], t[i1 - 1], 1, "cyan"),
        Seg("toolchange", t[i1], t[-1], 0, "magenta"),
    ]
    events = [Event(2.4, "open", "cyan"), Event(2.8, "close", "magenta")]
    names = [prefix + j for j in UR]
    return ArmTraj(arm, Model(joint_names=names), names, t, q, pen, segs, events)
