"""Fixtures: a small real robot (a SCARA arm with exact FK/IK), a cell, and arm trajectories (the
planner's own :class:`~tspbot.motion.ArmTrajectory`, from tests/plan_samples.py) built from drawings."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from plan_samples import segment, trajectory

from tspbot.drawing import Drawing
from tspbot.geometry import stroke_polyline
from tspbot.motion.trajectory import ArmTrajectory


class Scara:
    """Two revolute joints about world z and a prismatic pen axis; tool z points down (-z)."""

    name = "scara"
    dof = 3
    joint_names = ("shoulder", "elbow", "pen_z")

    def __init__(self, l1: float = 0.35, l2: float = 0.30, h: float = 0.10) -> None:
        self.l1, self.l2, self.h = l1, l2, h
        self.lower = np.array([-np.pi, -2.8, 0.0])
        self.upper = np.array([np.pi, 2.8, 0.2])

    def _frames(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        a, b, d = q[..., 0], q[..., 1], q[..., 2]
        out = np.zeros((*q.shape[:-1], 4, 4, 4))
        out[..., :, 3, 3] = 1.0
        # frame 0: shoulder at the base, rotated by a
        for k, (ang, pos) in enumerate(
            [
                (a, np.zeros((*q.shape[:-1], 3))),
                (a + b, np.stack([self.l1 * np.cos(a), self.l1 * np.sin(a), np.zeros_like(a)], -1)),
            ]
        ):
            c, s = np.cos(ang), np.sin(ang)
            out[..., k, 0, 0], out[..., k, 0, 1] = c, -s
            out[..., k, 1, 0], out[..., k, 1, 1] = s, c
            out[..., k, 2, 2] = 1.0
            out[..., k, :3, 3] = pos
        ang = a + b
        c, s = np.cos(ang), np.sin(ang)
        wrist = out[..., 1, :3, 3] + np.stack([self.l2 * c, self.l2 * s, np.zeros_like(c)], -1)
        # pen axis: tool z = -world z (x kept along the forearm, y flipped)
        for k, z in ((2, self.h), (3, self.h - d)):
            out[..., k, 0, 0], out[..., k, 0, 1] = c, s
            out[..., k, 1, 0], out[..., k, 1, 1] = s, -c
            out[..., k, 2, 2] = -1.0
            out[..., k, :3, 3] = wrist
            out[..., k, 2, 3] = z
        return out

    def fk(self, q: np.ndarray) -> np.ndarray:
        return self._frames(q)[..., 3, :, :]

    def fk_links(self, q: np.ndarray) -> np.ndarray:
        f = self._frames(q)
        return f  # dof + 1 = 4 frames

    def ik(self, xyz: np.ndarray) -> np.ndarray:
        """Elbow-down joint values for tip positions (N, 3) in the base frame."""
        x, y, z = np.asarray(xyz, dtype=np.float64).T
        r2 = x * x + y * y
        cb = (r2 - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        b = np.arccos(np.clip(cb, -1, 1))
        a = np.arctan2(y, x) - np.arctan2(self.l2 * np.sin(b), self.l1 + self.l2 * np.cos(b))
        return np.column_stack([a, b, self.h - z])


def make_cell(base_xyz=(0.0, 0.0, 0.0), canvas_xyz=(0.15, -0.12, 0.0), arm: str = "arm"):
    base = np.eye(4)
    base[:3, 3] = base_xyz
    canvas = np.eye(4)
    canvas[:3, 3] = canvas_xyz
    robot = SimpleNamespace(name=arm, model="scara", base=base, tcp_m=0.0)
    return SimpleNamespace(
        robots=[robot],
        canvas=SimpleNamespace(pose=canvas, max_w_mm=300, max_h_mm=300),
        robot=lambda name: robot,
    )


def plan_from_drawing(
    drawing: Drawing,
    cell,
    model: Scara,
    *,
    step_mm: float = 0.5,
    dt: float = 0.01,
    lift_mm: float = 8.0,
    arm: str = "arm",
    z_offset_mm: float = 0.0,
) -> ArmTrajectory:
    """Draw every stroke: travel lifted, lower, follow the curve at step_mm per sample, lift.

    The trajectory's ``model`` is the toy robot itself (it has no name in :mod:`tspbot.robot`); the
    replay takes its FK from it.
    """
    c = cell.canvas.pose
    base_inv = np.linalg.inv(cell.robot(arm).base)
    pts, pen, spans = [], [], []
    t = 0.0

    def emit(xy_mm: np.ndarray, z_mm: float | np.ndarray, down: int, kind: str, name: str | None):
        nonlocal t
        xy = np.atleast_2d(xy_mm) * 1e-3
        z = np.broadcast_to(np.asarray(z_mm, dtype=float) * 1e-3, (len(xy),))
        world = c[:3, 3] + xy[:, :1] * c[:3, 0] + xy[:, 1:] * c[:3, 1] + z[:, None] * c[:3, 2]
        local = world @ base_inv[:3, :3].T + base_inv[:3, 3]
        t0 = t
        pts.append(local)
        pen.extend([down] * len(xy))
        t += dt * len(xy)
        spans.append((kind, t0, t - dt, down, name))

    for layer in drawing.layers:
        for s in layer.strokes:
            p = stroke_polyline(s, 0.01)
            from tspbot.geometry import densify

            p = densify(p, step_mm)
            emit(p[:1], lift_mm, 0, "travel", layer.pen.name)
            emit(
                np.repeat(p[:1], 5, 0),
                np.linspace(lift_mm, z_offset_mm, 5),
                0,
                "lower",
                layer.pen.name,
            )
            emit(p, z_offset_mm, 1, "draw", layer.pen.name)
            emit(
                np.repeat(p[-1:], 5, 0),
                np.linspace(z_offset_mm, lift_mm, 5),
                0,
                "lift",
                layer.pen.name,
            )
    xyz = np.vstack(pts)
    q = model.ik(xyz)
    tt = np.arange(len(q)) * dt
    segs = [segment(tt, *span) for span in spans]
    return trajectory(arm, model, model.joint_names, tt, q, pen=pen, segments=segs)
