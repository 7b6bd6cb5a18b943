"""Drawing paths and canvas frames for the robot tests (metres)."""

from __future__ import annotations

import numpy as np


def bezier_strokes(n_strokes: int, *, rng: int, width: float = 0.30, height: float = 0.25,
                   step: float = 0.001) -> np.ndarray:
    """Chained cubic Bezier strokes in a ``width x height`` m canvas, sampled every ``step`` m (N, 2)."""
    gen = np.random.default_rng(rng)
    lo, hi = np.zeros(2), np.array([width, height])
    p = gen.uniform(lo, hi)
    out = []
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    for _ in range(n_strokes):
        c = np.vstack([p, gen.uniform(lo, hi, size=(3, 2))])
        b = (1 - t) ** 3 * c[0] + 3 * (1 - t) ** 2 * t * c[1] + 3 * (1 - t) * t * t * c[2] + t**3 * c[3]
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(b, axis=0), axis=1))]
        s = np.arange(0.0, arc[-1], step)
        out.append(np.c_[np.interp(s, arc, b[:, 0]), np.interp(s, arc, b[:, 1])])
        p = c[3]
    return np.concatenate(out)


def canvas_poses(canvas: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Pen-tip poses (N, 4, 4) on a canvas frame (x, y in the surface, z out of it; pen into it)."""
    P = np.tile(np.eye(4), (len(xy), 1, 1))
    # tool z = -canvas z (into the surface), tool x = canvas x
    R = canvas[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    P[:, :3, :3] = R
    P[:, :3, 3] = canvas[:3, 3] + xy[:, :1] * canvas[:3, 0] + xy[:, 1:2] * canvas[:3, 1]
    return P


def ur_table_canvas() -> np.ndarray:
    """Table canvas at base height, centred ~0.45 m in front of the UR5e (canvas z up)."""
    C = np.eye(4)  # canvas x along base x, y along base y, z up
    C[:3, 3] = [-0.15, 0.45 - 0.125, 0.0]
    return C


def iiwa_wall_canvas() -> np.ndarray:
    """Vertical wall canvas 0.8 m in front of the iiwa, top edge 0.75 m above its base (z towards it)."""
    C = np.eye(4)
    C[:3, 0] = [0.0, 1.0, 0.0]
    C[:3, 1] = [0.0, 0.0, -1.0]
    C[:3, 2] = np.cross(C[:3, 0], C[:3, 1])  # (-1, 0, 0): towards the robot
    C[:3, 3] = [0.8, -0.15, 0.75]
    return C


def iiwa_table_canvas() -> np.ndarray:
    """Table canvas at base height 0.42-0.67 m in front of the iiwa."""
    C = np.eye(4)
    C[:3, 0] = [0.0, 1.0, 0.0]
    C[:3, 2] = [0.0, 0.0, 1.0]
    C[:3, 1] = np.cross(C[:3, 2], C[:3, 0])  # (-1, 0, 0)
    C[:3, 3] = [0.67, -0.15, 0.0]
    return C
