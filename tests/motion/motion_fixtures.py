"""Helpers for the motion tests: a small exact kinematic model and job builders.

The gantry is a real 6-DoF kinematic chain (three prismatic axes carrying a Z-Y-X wrist) with closed-form
FK and IK, so the job planner and the validator can be tested quickly and independently of the arm
models; the UR5e/iiwa tests use :mod:`tspbot.robot` when it is importable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tspbot.errors import IKError
from tspbot.motion import ArmTask, PenTask


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


@dataclass
class _Follow:
    q: np.ndarray
    yaw: np.ndarray


class Gantry:
    """XYZ gantry (m) with a Z-Y-X wrist (rad) and a pen of length ``tcp`` (m) along the tool z axis."""

    name = "gantry"
    dof = 6
    joint_names = ("x", "y", "z", "yaw", "pitch", "roll")

    def __init__(self, tcp: float = 0.2):
        self.tcp = tcp
        self.lower = np.array([-1.0, -1.0, -0.5, -2 * np.pi, -1.2, -2 * np.pi])
        self.upper = np.array([1.5, 1.5, 1.0, 2 * np.pi, 1.2, 2 * np.pi])
        self.vmax = np.array([0.5, 0.5, 0.5, np.pi, np.pi, np.pi])
        self.amax = np.array([2.0, 2.0, 2.0, 5.0, 5.0, 5.0])

    def fk(self, q):
        q = np.asarray(q, float)
        flat = q.reshape(-1, 6)
        out = np.repeat(np.eye(4)[None], len(flat), 0)
        for i, v in enumerate(flat):
            R = _rz(v[3]) @ _ry(v[4]) @ _rx(v[5])
            out[i, :3, :3] = R
            out[i, :3, 3] = v[:3] + R @ np.array([0, 0, self.tcp])
        return out.reshape((*q.shape[:-1], 4, 4))

    def ik(self, pose, seed=None):
        T = np.asarray(pose, float)
        R = T[:3, :3]
        sols = []
        b0 = np.arcsin(np.clip(-R[2, 0], -1, 1))
        for b in (b0, np.pi - b0):
            cb = np.cos(b)
            if abs(cb) < 1e-9:
                continue
            a = np.arctan2(R[1, 0] / cb, R[0, 0] / cb)
            c = np.arctan2(R[2, 1] / cb, R[2, 2] / cb)
            p = T[:3, 3] - R @ np.array([0, 0, self.tcp])
            q = np.array([*p, a, np.arctan2(np.sin(b), np.cos(b)), c])
            if seed is not None:
                for j in (3, 5):
                    q[j] += 2 * np.pi * np.round((seed[j] - q[j]) / (2 * np.pi))
            if np.all(q >= self.lower) and np.all(q <= self.upper):
                sols.append(q)
        if not sols:
            return np.empty((0, 6))
        Q = np.array(sols)
        if seed is not None:
            Q = Q[np.argsort(np.linalg.norm(Q - seed, axis=1))]
        return Q

    def follow(self, poses, q0=None, *, free_yaw=True):
        out = []
        q = None if q0 is None else np.asarray(q0, float)
        for i, P in enumerate(np.asarray(poses, float)):
            s = self.ik(P, q)
            if len(s) == 0:
                raise IKError(f"gantry: pose {i} unreachable")
            q = s[0]
            out.append(q)
        return _Follow(np.array(out), np.zeros(len(out)))


DOWN = np.diag([1.0, -1.0, -1.0])  # tool z into a canvas lying on the table (canvas z up)


def canvas_frame(x=0.3, y=0.2, z=0.0):
    C = np.eye(4)
    C[:3, 3] = (x, y, z)
    return C


def stroke_poses(C, pts_mm):
    pts = np.asarray(pts_mm, float)
    P = np.repeat(np.eye(4)[None], len(pts), 0)
    P[:, :3, :3] = C[:3, :3] @ DOWN
    P[:, :3, 3] = C[:3, 3] + pts[:, :1] * 1e-3 * C[:3, 0] + pts[:, 1:2] * 1e-3 * C[:3, 1]
    return P


def circle(cx, cy, r, n=120):
    a = np.linspace(0, 2 * np.pi, n)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def dock_pose(x, y, z=0.05):
    D = np.eye(4)
    D[:3, 3] = (x, y, z)
    return D


def two_arm_tasks():
    """Two gantries sharing one canvas, three pens with docks."""
    C = canvas_frame()
    left = ArmTask("left", Gantry(), [
        PenTask("cyan", 0, [stroke_poses(C, circle(40, 40, 15)), stroke_poses(C, circle(70, 45, 10))],
                dock=dock_pose(0.1, 0.1)),
        PenTask("black", 2, [stroke_poses(C, [[10, 10], [60, 10], [60, 60]])], dock=dock_pose(0.1, 0.2)),
    ], canvas_in_base=C)
    right = ArmTask("right", Gantry(), [
        PenTask("magenta", 1, [stroke_poses(C, circle(120, 60, 25))], dock=dock_pose(0.6, 0.1)),
    ], canvas_in_base=C)
    return [left, right]


def mobile_task():
    """One gantry on a base that stands at two places along a long canvas; two pens, no docks."""
    Cw = canvas_frame(0.3, 0.2)
    bases = []
    canv = []
    for dx in (0.0, 0.25):
        B = np.eye(4)
        B[0, 3] = dx
        bases.append(B)
        canv.append(np.linalg.inv(B) @ Cw)
    pens = []
    for li, name in enumerate(("black", "red")):
        strokes, regions = [], []
        for r, cx in ((0, 60.0), (1, 320.0), (0, 100.0)):
            strokes.append(stroke_poses(canv[r], circle(cx + 10 * li, 50, 12, 60)))
            regions.append(r)
        pens.append(PenTask(name, li, strokes, regions=regions))
    return ArmTask("arm", Gantry(), pens, canvas_in_base=np.stack(canv), base_poses=np.stack(bases))
