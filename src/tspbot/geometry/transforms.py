"""Rigid transforms: homogeneous (4, 4) poses (any length unit), batched over leading axes where noted.

Every module that inverts a pose or turns about z calls these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["inv_pose", "rot_z"]


def inv_pose(t: np.ndarray) -> np.ndarray:
    """Inverse of homogeneous transform(s), shape (..., 4, 4)."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rot_z(angle: float) -> np.ndarray:
    """Homogeneous rotation (4, 4) about z by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out
