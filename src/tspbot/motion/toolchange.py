"""Pen tool changes with a gripper: the paper's five-stage pick and its reverse (Fig. 6).

Picking goes **ready -> approach -> half grasp -> vertical lift -> full grasp**: the open gripper waits
above the dock (ready), comes down to just above the pen (approach), closes halfway around the tool at the
seated height (half grasp, the fingers can still align it), lifts it vertically so the dock's upper plates
square it up (vertical lift), and closes fully (full grasp). Placing reverses the stages. All moves are
straight lines along the dock's z axis (up, out of the holder); the tool orientation is fixed by the dock
(the pen tool has flats that the fingers must meet), so there is no free yaw here.

Poses are pen-tip (TCP) poses in the arm's base frame, metres; the tool z axis points along the pen
towards its tip, i.e. opposite to the dock's z axis.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from tspbot.errors import IKError, ParameterError

__all__ = [
    "DEFAULT_HEIGHTS",
    "STAGES",
    "ToolOp",
    "pick_ops",
    "place_ops",
    "stage_pose",
    "tool_pose_at_dock",
    "toolchange_waypoints",
]

#: Stage names in picking order.
STAGES = ("ready", "approach", "half_grasp", "vertical_lift", "full_grasp")
#: Heights (m, along the dock z axis above the seated pose) of each stage; the cell file overrides them.
DEFAULT_HEIGHTS: dict[str, float] = {
    "ready": 0.12, "approach": 0.03, "half_grasp": 0.0, "vertical_lift": 0.02, "full_grasp": 0.02,
}
_RX_PI = np.diag([1.0, -1.0, -1.0, 1.0])  # rotation by pi about x: tool z = -dock z


@dataclass(frozen=True)
class ToolOp:
    """One step of a tool change.

    Attributes
    ----------
    stage : str
        One of :data:`STAGES` (the stage this step belongs to).
    kind : str
        ``"move"`` (straight line along the dock axis from ``h0`` to ``h1``) or ``"grip"``.
    h0, h1 : float
        Heights above the seated pose (m) for a move; both equal the current height for a grip.
    command : str
        Gripper command for a grip: ``"open"``, ``"half"`` or ``"closed"``; empty for a move.
    """

    stage: str
    kind: str
    h0: float
    h1: float
    command: str = ""


def check_heights(heights: Mapping[str, float] | None) -> dict[str, float]:
    """Validated stage heights (m), defaults filled in."""
    h = dict(DEFAULT_HEIGHTS)
    if heights:
        unknown = set(heights) - set(STAGES)
        if unknown:
            raise ParameterError(f"unknown tool-change stage(s) {sorted(unknown)}; stages are {STAGES}")
        h.update({k: float(v) for k, v in heights.items()})
    if any(not np.isfinite(v) or v < 0 for v in h.values()):
        raise ParameterError(f"tool-change heights must be finite and >= 0 m, got {h}")
    if not (h["ready"] >= h["approach"] >= h["half_grasp"]):
        raise ParameterError("tool-change heights must satisfy ready >= approach >= half_grasp")
    if not (h["vertical_lift"] >= h["half_grasp"] and h["ready"] >= max(h["vertical_lift"], h["full_grasp"])):
        raise ParameterError("the vertical lift and full grasp must lie between the seated pose and ready")
    return h


def tool_pose_at_dock(dock_pose: np.ndarray) -> np.ndarray:
    """The pen-tip (TCP) pose that grasps the seated pen, shape (4, 4), from the dock pose (z up)."""
    d = np.asarray(dock_pose, float)
    if d.shape != (4, 4) or not np.all(np.isfinite(d)):
        raise ParameterError(f"a dock pose must be a finite (4, 4) matrix, got shape {d.shape}")
    return d @ _RX_PI


def stage_pose(dock_pose: np.ndarray, height_m: float) -> np.ndarray:
    """TCP pose ``height_m`` above the seated pen along the dock z axis, shape (4, 4)."""
    T = tool_pose_at_dock(dock_pose)
    T[:3, 3] = np.asarray(dock_pose, float)[:3, 3] + height_m * np.asarray(dock_pose, float)[:3, 2]
    return T


def pick_ops(heights: Mapping[str, float] | None = None) -> list[ToolOp]:
    """Steps of a pick, starting at the ready height with the gripper open and ending there holding the pen."""
    h = check_heights(heights)
    return [
        ToolOp("ready", "grip", h["ready"], h["ready"], "open"),
        ToolOp("approach", "move", h["ready"], h["approach"]),
        ToolOp("half_grasp", "move", h["approach"], h["half_grasp"]),
        ToolOp("half_grasp", "grip", h["half_grasp"], h["half_grasp"], "half"),
        ToolOp("vertical_lift", "move", h["half_grasp"], h["vertical_lift"]),
        ToolOp("full_grasp", "move", h["vertical_lift"], h["full_grasp"]),
        ToolOp("full_grasp", "grip", h["full_grasp"], h["full_grasp"], "closed"),
        ToolOp("ready", "move", h["full_grasp"], h["ready"]),
    ]


def place_ops(heights: Mapping[str, float] | None = None) -> list[ToolOp]:
    """Steps of a place (the pick reversed), from the ready height holding the pen to ready, open."""
    h = check_heights(heights)
    return [
        ToolOp("full_grasp", "move", h["ready"], h["full_grasp"]),
        ToolOp("full_grasp", "grip", h["full_grasp"], h["full_grasp"], "half"),
        ToolOp("vertical_lift", "move", h["full_grasp"], h["vertical_lift"]),
        ToolOp("half_grasp", "move", h["vertical_lift"], h["half_grasp"]),
        ToolOp("half_grasp", "grip", h["half_grasp"], h["half_grasp"], "open"),
        ToolOp("approach", "move", h["half_grasp"], h["approach"]),
        ToolOp("ready", "move", h["approach"], h["ready"]),
    ]


def line_poses(dock_pose: np.ndarray, h0: float, h1: float, step_m: float) -> np.ndarray:
    """TCP poses from height ``h0`` to ``h1`` along the dock axis, about ``step_m`` apart, (K, 4, 4)."""
    n = max(int(np.ceil(abs(h1 - h0) / step_m)), 1)
    return np.stack([stage_pose(dock_pose, h) for h in np.linspace(h0, h1, n + 1)])


def toolchange_waypoints(
    robot, dock_pose: np.ndarray, *, heights: Mapping[str, float] | None = None, seed: np.ndarray | None = None
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """IK of every distinct stage pose of a pick (and so of its reverse), nearest-to-seed chained.

    Parameters
    ----------
    robot : RobotModel
        With ``ik(pose (4, 4), seed) -> (K, dof)`` (solutions within limits, nearest to ``seed`` first).
    dock_pose : ndarray, shape (4, 4)
        Seated pen-tip pose in the arm's base frame (m), z axis up out of the dock.
    heights : mapping, optional
        Stage heights (m); :data:`DEFAULT_HEIGHTS` otherwise.
    seed : ndarray, shape (dof,), optional
        Configuration the chain starts from.

    Returns
    -------
    list of (stage, pose (4, 4), q (dof,))

    Raises
    ------
    IKError
        Naming the stage that has no solution.
    """
    h = check_heights(heights)
    out = []
    q = seed
    for stage in STAGES:
        pose = stage_pose(dock_pose, h[stage])
        sols = np.asarray(robot.ik(pose, q), float).reshape(-1, int(robot.dof))
        if len(sols) == 0:
            raise IKError(f"tool change: stage {stage!r} ({h[stage] * 1000:.0f} mm above the dock at "
                          f"{np.round(pose[:3, 3], 3).tolist()} m) is out of reach")
        q = sols[0]
        out.append((stage, pose, q))
    return out
