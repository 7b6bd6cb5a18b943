"""Outputs that machines and tools read.

Pen plotters: :mod:`~tspbot.export.svg` (Inkscape layers in mm) and :mod:`~tspbot.export.gcode`
(TOML profiles). Robots: :mod:`~tspbot.export.urscript` (UR e-Series programs),
:mod:`~tspbot.export.trajectories` (CSV/JSON), :mod:`~tspbot.export.rosbag` (ROS 2
``JointTrajectory`` bags) and :mod:`~tspbot.export.rtde` (live streaming with ``ur_rtde``). Every writer
is atomic (:mod:`tspbot.fsutil`).
"""

from __future__ import annotations

from tspbot.export.gcode import (
    GcodeProfile,
    drawing_to_gcode,
    list_profiles,
    load_profile,
    write_gcode,
)
from tspbot.export.rosbag import read_rosbag, write_rosbag
from tspbot.export.rtde import stream_trajectory
from tspbot.export.svg import drawing_to_svg, write_svg
from tspbot.export.trajectories import (
    trajectory_csv,
    trajectory_json,
    trajectory_table,
    write_trajectories,
)
from tspbot.export.urscript import trajectory_to_urscript, write_urscript

__all__ = [
    "GcodeProfile",
    "drawing_to_gcode",
    "drawing_to_svg",
    "list_profiles",
    "load_profile",
    "read_rosbag",
    "stream_trajectory",
    "trajectory_csv",
    "trajectory_json",
    "trajectory_table",
    "trajectory_to_urscript",
    "write_gcode",
    "write_rosbag",
    "write_svg",
    "write_trajectories",
    "write_urscript",
]
