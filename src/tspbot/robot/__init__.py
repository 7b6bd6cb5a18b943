"""Robot models and kinematics: UR5e and KUKA LBR iiwa 7 R800 with a pen tool.

Metres and radians. Poses are (4, 4) pen-tip transforms in the URDF base frame (UR5e ``base_link``,
iiwa ``lbr_link_0``), tool z along the pen towards its tip.

>>> from tspbot import robot
>>> ur = robot.load("ur5e", tcp=0.20)
>>> pose = ur.fk([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
>>> sols = ur.ik(pose, seed=[0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
>>> bool(abs(sols[0] - [0.0, -1.2, 1.5, -1.9, -1.57, 0.0]).max() < 1e-9)
True

Public API
----------
load(name, *, tcp=0.20, accel_limits=None, singularity_margin=0.05) -> RobotModel
RobotModel: name, dof, joint_names, lower, upper, vmax, amax, tcp, fk, fk_flange, fk_links, ik,
    follow, reachable, margins, controller_base_T_base_link
FollowResult: q, yaw, branch, arm_angle, stats
"""

from __future__ import annotations

from ._follow import FollowResult
from ._model import DEFAULT_TCP_M, ROBOT_NAMES, RobotModel, load

__all__ = ["DEFAULT_TCP_M", "ROBOT_NAMES", "FollowResult", "RobotModel", "load"]
