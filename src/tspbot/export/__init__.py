"""Outputs that machines and tools read.

Pen plotters: :mod:`~tspbot.export.svg` (Inkscape layers in mm) and :mod:`~tspbot.export.gcode`
(TOML profiles). Robots: :mod:`~tspbot.export.trajectories` (CSV/JSON on a uniform grid, units in a
sidecar), :mod:`~tspbot.export.rosbag` (ROS 2 bags for the UR driver's and lbr_fri_ros2_stack's
trajectory controllers, and ``FollowJointTrajectory`` goals), :mod:`~tspbot.export.urscript` (UR
e-Series programs split under the controller's program size) and :mod:`~tspbot.export.rtde`
(streaming a plan over RTDE with ``ur_rtde``, or a dry run). Every exported stream is checked
against the plan's limits after resampling and rounding. Every writer is atomic
(:mod:`tspbot.fsutil`).
"""

from __future__ import annotations

from tspbot.export.gcode import (
    GcodeProfile,
    drawing_to_gcode,
    list_profiles,
    load_profile,
    write_gcode,
)
from tspbot.export.rosbag import read_rosbag, write_goals, write_rosbag
from tspbot.export.rtde import RunControl, RunResult, run_plan, stream_trajectory
from tspbot.export.svg import drawing_to_svg, write_svg
from tspbot.export.trajectories import (
    read_csv,
    read_parquet,
    trajectory_csv,
    trajectory_json,
    trajectory_table,
    write_trajectories,
)
from tspbot.export.urscript import trajectory_to_urscript, urscript_parts, write_urscript

__all__ = [
    "GcodeProfile",
    "RunControl",
    "RunResult",
    "drawing_to_gcode",
    "drawing_to_svg",
    "list_profiles",
    "load_profile",
    "read_csv",
    "read_parquet",
    "read_rosbag",
    "run_plan",
    "stream_trajectory",
    "trajectory_csv",
    "trajectory_json",
    "trajectory_table",
    "trajectory_to_urscript",
    "urscript_parts",
    "write_gcode",
    "write_goals",
    "write_rosbag",
    "write_svg",
    "write_trajectories",
    "write_urscript",
]
