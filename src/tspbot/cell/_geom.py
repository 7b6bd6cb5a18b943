"""Rigid transforms used by the cell stage (metres and radians unless said otherwise)."""

from __future__ import annotations

import numpy as np

__all__ = ["pose_from_xyz_rpy", "rot_x", "rpy_from_matrix"]


def pose_from_xyz_rpy(xyz, rpy_deg) -> np.ndarray:
    """Homogeneous transform (4, 4) from a position (m) and roll-pitch-yaw in degrees.

    The rotation is ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (fixed axes x, y, z: the URDF/ROS convention).
    """
    r, p, y = np.radians(np.asarray(rpy_deg, dtype=np.float64))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rot = np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = np.asarray(xyz, dtype=np.float64)
    # Snap round-off of multiples of 90 degrees so presets print clean matrices.
    t[np.abs(t) < 1e-15] = 0.0
    return t


def rpy_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (degrees) of a rotation matrix, the inverse of :func:`pose_from_xyz_rpy`."""
    rot = np.asarray(rot)[:3, :3]
    pitch = np.arcsin(-np.clip(rot[2, 0], -1.0, 1.0))
    if abs(rot[2, 0]) < 1 - 1e-9:
        roll = np.arctan2(rot[2, 1], rot[2, 2])
        yaw = np.arctan2(rot[1, 0], rot[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = np.arctan2(-rot[0, 1], rot[1, 1])
    return np.degrees([roll, pitch, yaw]) + 0.0  # no negative zeros


def rot_x(angle: float) -> np.ndarray:
    """Rotation (3, 3) about x by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
