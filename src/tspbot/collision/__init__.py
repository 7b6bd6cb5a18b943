"""Collision geometry and distance checks: what keeps a robot plan from crashing.

Every arm's links, gripper and pen are capsules sized from the vendors' published dimensions; the
table, walls, floor, dock holders, dock pens and a mobile base's body are boxes; distances come from
compiled kernels run over whole timelines with a bound on the motion between samples, so nothing slips
through between two samples.

>>> from tspbot.cell import load_cell
>>> from tspbot.collision import collision_model
>>> model = collision_model(load_cell("dual-ur5e"))
>>> sorted(model.arms), model.margin_m
(['left', 'right'], 0.01)

Public API
----------
collision_model(cell, robots=None) -> CollisionModel
check_plan(plan, cell, robots, *, model=None, dt=0.01, margin_mm=None) -> CollisionReport (streamed)
clearance(model, robot, arm, q, ...) -> ndarray: self + environment distance per configuration
capsule_points(robot, bodies, q, base) -> (T, L, 2, 3) capsule end points in the world
"""

from __future__ import annotations

from .check import (
    PAIR_CLASSES,
    ArmTimeline,
    CollisionReport,
    arm_timeline,
    capsule_points,
    check_plan,
    check_timelines,
    clearance,
    plan_timelines,
)
from .geometry import (
    PEN_TIP_M,
    ArmBodies,
    Box,
    Capsule,
    CollisionModel,
    collision_model,
    load_arm_bodies,
)

__all__ = [
    "PAIR_CLASSES",
    "PEN_TIP_M",
    "ArmBodies",
    "ArmTimeline",
    "Box",
    "Capsule",
    "CollisionModel",
    "CollisionReport",
    "arm_timeline",
    "capsule_points",
    "check_plan",
    "check_timelines",
    "clearance",
    "collision_model",
    "load_arm_bodies",
    "plan_timelines",
]
