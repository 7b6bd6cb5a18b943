"""Collision geometry of a cell: every arm's links, tool and pen as capsules, the fixed world as boxes.

Metres throughout. Robot links come from ``tspbot/data/robots/collision.toml`` (capsules in the URDF link
frames, with their sources); the tool (gripper open and closed, or a fixed holder) from the same file;
the pen from the cell's ``[tool]`` (tcp, pen length and diameter); the table, walls, floor and fixtures
from the cell's ``[[obstacles]]``; every pen dock adds its holder and the pen standing in it; a mobile
base adds its body, which rides with the arm.

Allowed contacts are explicit and few:

- the last :data:`PEN_TIP_M` of the pen is not part of its capsule: the tip touches the canvas while
  drawing and sits in its dock's holder (the validator's contact and deviation checks cover the tip);
- an arm's base link stands on the table / mobile base it is mounted on;
- during a tool change at a dock, the gripper and the pen it handles may touch that dock's holder and pen.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from tspbot.errors import InputError, ParameterError
from tspbot.geometry import inv_pose

__all__ = [
    "PEN_TIP_M",
    "ArmBodies",
    "Box",
    "Capsule",
    "CollisionModel",
    "collision_model",
    "load_arm_bodies",
]

PEN_TIP_M = (
    0.02  # the pen tip (this much from the tcp) is in allowed contact; the rest is a capsule
)

#: Tool states of a gripper along a trajectory.
OPEN, CLOSED = 0, 1


@dataclass(frozen=True)
class Capsule:
    """A segment ``p0``-``p1`` (m, in the frame of ``frame``) swept by a sphere of ``radius`` (m).

    ``frame`` indexes :attr:`tspbot.robot.RobotModel.link_names`, or is -1 for the flange (tool) frame.
    ``state`` says when the capsule exists: ``"always"``, ``"open"`` (gripper open), ``"closed"`` (gripper
    closed), ``"pen"`` (a pen is held). ``joint`` is the number of joints between the base and the link.
    """

    name: str
    frame: int
    p0: np.ndarray
    p1: np.ndarray
    radius: float
    state: str = "always"
    joint: int = 0
    tool: bool = False


@dataclass(frozen=True)
class Box:
    """A fixed box: centre and axes ``pose (4, 4)`` in the world (m), ``half (3,)`` half extents (m).

    ``kind``: ``"obstacle"`` (table, wall, fixture), ``"holder"`` or ``"dock_pen"`` (of dock ``dock``),
    ``"mobile_base"`` (rides with arm ``arm``; ``pose`` is then in that arm's base frame).
    """

    name: str
    pose: np.ndarray
    half: np.ndarray
    kind: str = "obstacle"
    dock: int = -1
    arm: str | None = None


@dataclass(frozen=True)
class ArmBodies:
    """The capsules of one arm with its tool, and which pairs of them are checked against each other.

    Attributes
    ----------
    arm, model : str
    capsules : tuple of Capsule
        Links first (in link order), then the tool's and the pen's.
    radius : ndarray, shape (L,)
    self_pairs : ndarray, shape (P, 2), int64
        Capsule index pairs checked for self-collision (far enough apart along the chain).
    lever : ndarray, shape (dof, L)
        Upper bound (m) of the distance of any point of capsule l from the axis of joint j (0 where
        joint j does not move it): a joint step ``dq`` moves the capsule by at most ``|dq| @ lever``.
    """

    arm: str
    model: str
    capsules: tuple[Capsule, ...]
    radius: np.ndarray
    self_pairs: np.ndarray
    lever: np.ndarray
    frames: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    local: np.ndarray = field(repr=False, default=None)  # type: ignore[assignment]
    states: tuple[str, ...] = ()


@cache
def _collision_data() -> dict[str, Any]:
    path = resources.files("tspbot") / "data" / "robots" / "collision.toml"
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:  # pragma: no cover - broken installation
        raise InputError(
            f"robot collision data {path} is missing or broken: reinstall tspbot ({exc})"
        ) from None


def load_arm_bodies(
    robot: Any, arm: str, *, gripper: str, tcp_m: float, pen_length_m: float, pen_diameter_m: float
) -> ArmBodies:
    """Capsules of ``robot`` (a :class:`tspbot.robot.RobotModel`) with the named gripper and a pen.

    Parameters
    ----------
    robot : RobotModel
    arm : str
        Arm name in the cell.
    gripper : {"robotiq-3f", "fixed"}
    tcp_m : float
        Flange to pen tip (m).
    pen_length_m, pen_diameter_m : float
        The pen's collision capsule: from ``PEN_TIP_M`` above its tip up to ``pen_length_m`` (m).
    """
    data = _collision_data()
    if robot.name not in data:
        raise ParameterError(f"no collision geometry for robot model {robot.name!r}")
    rd = data[robot.name]
    tools = data.get("tools", {})
    if gripper not in tools:
        raise ParameterError(
            f"no collision geometry for gripper {gripper!r}; known: {', '.join(tools)}"
        )
    links = list(robot.link_names)
    caps: list[Capsule] = []
    for c, j in zip(rd["capsules"], rd["joints"], strict=True):
        caps.append(
            Capsule(
                c["name"],
                links.index(c["link"]),
                np.array(c["p0"], float),
                np.array(c["p1"], float),
                float(c["radius"]),
                "always",
                int(j),
            )
        )
    for c in tools[gripper]["capsules"]:
        caps.append(
            Capsule(
                c["name"],
                -1,
                np.array(c["p0"], float),
                np.array(c["p1"], float),
                float(c["radius"]),
                c.get("state", "always"),
                robot.dof,
                True,
            )
        )
    r_pen = 0.5 * float(pen_diameter_m)
    top = max(float(tcp_m) - float(pen_length_m), 0.0) + r_pen
    bottom = float(tcp_m) - PEN_TIP_M - r_pen
    if bottom > top:
        caps.append(
            Capsule(
                "pen",
                -1,
                np.array([0.0, 0.0, top]),
                np.array([0.0, 0.0, bottom]),
                r_pen,
                "pen",
                robot.dof,
                True,
            )
        )
    n = len(caps)
    gap = int(rd.get("self_pairs_min_gap", 3))
    tgap = int(rd.get("tool_min_gap", 3))
    pairs = []
    for a in range(n):
        for b in range(a + 1, n):
            ca, cb = caps[a], caps[b]
            if ca.tool and cb.tool:
                continue
            need = tgap if (ca.tool or cb.tool) else gap
            if abs(ca.joint - cb.joint) >= need:
                pairs.append((a, b))
    # lever arms: a point on the link of joint k is at most (sum of the chain lengths from joint j to
    # joint k) + |point in its link frame| from joint j's origin, hence from its axis
    q0 = np.zeros(robot.dof)
    origins = robot.fk_links(q0)[:, :3, 3]
    seg = np.linalg.norm(np.diff(origins, axis=0), axis=1)  # seg[i]: link frame i -> i + 1
    tip_len = float(np.linalg.norm(robot.fk_flange(q0)[:3, 3] - origins[-1]))  # last link -> flange
    frames = np.array([c.frame for c in caps], np.int64)  # -1: the flange
    lever = np.zeros((robot.dof, n))
    for li, c in enumerate(caps):
        k = frames[li] if frames[li] >= 0 else len(links) - 1  # frame k moves with joints 1..k
        local = max(np.linalg.norm(c.p0), np.linalg.norm(c.p1)) + c.radius
        if c.frame < 0:
            local += tip_len
        for j in range(min(k, robot.dof)):
            lever[j, li] = seg[j + 1 : k].sum() + local
    local = np.stack([np.stack([c.p0, c.p1]) for c in caps])
    return ArmBodies(
        arm=arm,
        model=robot.name,
        capsules=tuple(caps),
        radius=np.array([c.radius for c in caps]),
        self_pairs=np.array(pairs, np.int64).reshape(-1, 2),
        lever=lever,
        frames=frames,
        local=local,
        states=tuple(c.state for c in caps),
    )


def _box(name: str, pose: np.ndarray, size: Any, **kw: Any) -> Box:
    return Box(name, np.asarray(pose, float), 0.5 * np.asarray(size, float), **kw)


@dataclass(frozen=True)
class CollisionModel:
    """Everything the collision check needs about a cell.

    Attributes
    ----------
    arms : dict of str to ArmBodies
    bases : dict of str to ndarray (4, 4)
        Nominal base pose of each arm in the world (a mobile arm's per-region poses come with its
        trajectory).
    boxes : list of Box
        Fixed boxes in the world, dock holders and dock pens; ``mobile_base`` boxes ride with their arm.
    margin_m : float
        The cell's safety margin (m).
    mounted : dict of str to set of str
        Per arm, the boxes its base link stands on (allowed contact of the base link only).
    """

    arms: dict[str, ArmBodies]
    bases: dict[str, np.ndarray]
    boxes: list[Box]
    margin_m: float
    mounted: dict[str, set[str]] = field(default_factory=dict)

    def describe(self) -> list[str]:
        """One line per body and box (for ``tspbot cell show``)."""
        out = [f"collision model: safety margin {self.margin_m * 1000:g} mm"]
        for a in self.arms.values():
            caps = ", ".join(f"{c.name} r{c.radius * 1000:.0f}" for c in a.capsules)
            out.append(
                f"  arm {a.arm} ({a.model}): capsules (radius mm) {caps}; "
                f"{len(a.self_pairs)} self pairs"
            )
        for b in self.boxes:
            c = b.pose[:3, 3]
            size = " x ".join(f"{2 * v * 1000:.0f}" for v in b.half)
            where = f"on arm {b.arm}'s base" if b.arm else "in the world"
            out.append(
                f"  {b.kind} {b.name}: box {size} mm at ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m {where}"
            )
        return out


def collision_model(cell: Any, robots: dict[str, Any] | None = None) -> CollisionModel:
    """The collision model of a :class:`tspbot.cell.Cell`.

    Parameters
    ----------
    cell : Cell
    robots : mapping arm -> RobotModel, optional
        Loaded robot models (default: loaded from the cell's robot specs).
    """
    from tspbot import robot as robot_mod

    t = cell.tool
    arms: dict[str, ArmBodies] = {}
    bases: dict[str, np.ndarray] = {}
    for spec in cell.robots:
        rob = (robots or {}).get(spec.name) or robot_mod.load(spec.model, tcp=spec.tcp_m)
        arms[spec.name] = load_arm_bodies(
            rob,
            spec.name,
            gripper=t.gripper,
            tcp_m=spec.tcp_m,
            pen_length_m=t.pen_length_m,
            pen_diameter_m=t.pen_diameter_m,
        )
        bases[spec.name] = np.asarray(spec.base, float)
    boxes = [_box(o.name, o.pose, o.size_m) for o in cell.obstacles]
    hx, hy, hz = t.holder_size_m
    for k, d in enumerate(cell.docks):
        # the holder below the seated tip (its top PEN_TIP_M above the tip: the tip sits inside)
        P = np.asarray(d.pose, float)
        hp = P.copy()
        hp[:3, 3] = P[:3, 3] + P[:3, :3] @ [0.0, 0.0, PEN_TIP_M - 0.5 * hz]
        boxes.append(_box(f"dock {d.pen} holder", hp, (hx, hy, hz), kind="holder", dock=k))
        pp = P.copy()
        pp[:3, 3] = P[:3, 3] + P[:3, :3] @ [0.0, 0.0, 0.5 * t.pen_length_m]
        boxes.append(
            _box(
                f"dock {d.pen} pen",
                pp,
                (t.pen_diameter_m, t.pen_diameter_m, t.pen_length_m),
                kind="dock_pen",
                dock=k,
            )
        )
    mounted: dict[str, set[str]] = {a: set() for a in arms}
    mb = cell.mobile_base
    for spec in cell.robots:
        if spec.mobile and mb is not None:
            pose = np.eye(4)
            pose[:3, 3] = mb.body_offset_m
            boxes.append(
                _box(f"{mb.type} body", pose, mb.body_size_m, kind="mobile_base", arm=spec.name)
            )
            mounted[spec.name].add(f"{mb.type} body")
        # a fixed arm stands on whatever box its base origin lies on
        for b in boxes:
            if b.kind == "obstacle":
                rel = inv_pose(b.pose) @ np.append(spec.base[:3, 3], 1.0)
                if np.all(np.abs(rel[:3]) <= b.half + 1e-6):
                    mounted[spec.name].add(b.name)
    return CollisionModel(
        arms=arms,
        bases=bases,
        boxes=boxes,
        margin_m=float(cell.safety_margin_mm) * 1e-3,
        mounted=mounted,
    )
