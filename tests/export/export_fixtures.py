"""Fixtures for the exporters: UR5e joint trajectories as real plan objects (tests/plan_samples.py)."""

from __future__ import annotations

import numpy as np
from plan_samples import segment, trajectory

from tspbot.motion.trajectory import GripperEvent

UR = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]
HOME = np.array([0.0, -1.2, 1.4, -1.7, -1.57, 0.0])


def ur_traj(arm: str = "left", n: int = 400, dt: float = 0.008, seed: int = 0, prefix: str = ""):
    """A UR5e sine that never rests (peaks 0.48 rad/s, 0.38 rad/s^2) sampled at ``dt``: travel, draw
    (pen down) and a tool change, with two gripper commands."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    phase = rng.uniform(0, 2 * np.pi, 6)
    q = 0.6 * np.sin(0.8 * t[:, None] + phase) + HOME
    qd = 0.48 * np.cos(0.8 * t[:, None] + phase)
    i0, i1 = max(1, min(int(0.5 / dt), n - 2)), min(int(2.0 / dt), n - 1)
    pen = np.zeros(n, np.int8)
    pen[i0:i1] = 1
    segs = [
        segment(t, "travel", 0.0, t[i0 - 1], 0, "cyan"),
        segment(t, "draw", t[i0], t[i1 - 1], 1, "cyan"),
        segment(t, "toolchange", t[i1], t[-1], 0, "magenta"),
    ]
    events = [GripperEvent(2.4, "open", "cyan"), GripperEvent(2.8, "closed", "magenta")]
    return trajectory(arm, "ur5e", [prefix + j for j in UR], t, q, qd=qd, pen=pen, segments=segs,
                      gripper=events)
