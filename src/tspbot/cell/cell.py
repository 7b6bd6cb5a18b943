"""Work-cell description: robots, canvas plane, pen docks, tool, speeds, and the TOML loader.

A cell file is TOML; the presets ship in ``tspbot/data/cells/``. World frame: metres, z up. Poses are
given as ``xyz`` (m) and ``rpy_deg`` (roll, pitch, yaw in degrees, fixed axes x-y-z as in URDF).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tspbot.cell._geom import pose_from_xyz_rpy
from tspbot.errors import InputError, ParameterError
from tspbot.geometry import inv_pose
from tspbot.drawing import MAX_CANVAS_MM
from tspbot.names import check_name

__all__ = [
    "GRIPPERS",
    "MODELS",
    "CanvasPlane",
    "Cell",
    "DockGeometry",
    "MobileBase",
    "Obstacle",
    "PenDock",
    "RobotSpec",
    "Tool",
    "list_presets",
    "load_cell",
]

MODELS = ("ur5e", "iiwa7")
GRIPPERS = ("robotiq-3f", "fixed")
BASE_TYPES = ("clearpath-ridgeback",)
_PRESET_PACKAGE = "tspbot.data"


@dataclass(frozen=True)
class RobotSpec:
    """One arm of the cell.

    Attributes
    ----------
    name : str
        Unique arm name (``"left"``, ``"right"``, ``"arm"``).
    model : str
        Robot model for :func:`tspbot.robot.load` (``"ur5e"`` or ``"iiwa7"``).
    base : ndarray, shape (4, 4)
        Pose of the arm's URDF base frame in the world (m). For a mobile arm, its nominal pose (the base
        pose of each region is this pose translated, see :func:`tspbot.cell.plan_regions`).
    tcp_m : float
        Pen-tip distance from the flange along the tool z axis (m).
    mobile : bool
        Whether the arm rides on the cell's mobile base.
    """

    name: str
    model: str
    base: np.ndarray
    tcp_m: float
    mobile: bool = False


@dataclass(frozen=True)
class CanvasPlane:
    """The drawing surface.

    Attributes
    ----------
    pose : ndarray, shape (4, 4)
        Canvas frame in the world (m), a proper rotation: x along canvas x, y along canvas y, z the
        surface normal pointing out of the surface towards the pen. Seen from the pen's side (z
        towards the eye), x to the right means y up: a drawing (x right, y down) cannot go onto it as
        ``origin + scale · (x, y)`` without becoming its mirror image, so
        :meth:`tspbot.cell.Placement.to_canvas` mirrors it along :attr:`mirror_axis`.
    max_w_mm, max_h_mm : float
        Largest usable surface (paper, wall) from the origin, in mm.
    margin_mm : float
        Distance kept from the edge of the reachable set when sizing a canvas (mm).
    """

    pose: np.ndarray
    max_w_mm: float
    max_h_mm: float
    margin_mm: float = 10.0

    @property
    def normal(self) -> np.ndarray:
        """Unit surface normal in the world, shape (3,)."""
        return self.pose[:3, 2].copy()

    @property
    def mirror_axis(self) -> str:
        """The canvas axis along which the drawing is mirrored onto this frame so that it reads
        right, and upright, from the pen's side: ``"x"`` when canvas y runs down a wall (drawing y
        stays down; a viewer facing the wall has canvas x to the left), ``"y"`` otherwise (a table:
        drawing x along canvas x, the drawing's top towards canvas +y, upright for someone standing
        on the canvas's y = 0 side, where the arms of the shipped table cell stand)."""
        return "x" if float(self.pose[2, 1]) < -0.7 else "y"

    def to_world(self, pts_mm: np.ndarray) -> np.ndarray:
        """World positions (m), shape (N, 3), of canvas points ``pts_mm`` (N, 2) on the surface."""
        p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2) * 1e-3
        return self.pose[:3, 3] + p[:, :1] * self.pose[:3, 0] + p[:, 1:2] * self.pose[:3, 1]


@dataclass(frozen=True)
class PenDock:
    """Where a pen waits when it is not in the gripper.

    Attributes
    ----------
    pen : str or int
        Pen name (as in the drawing) or slot index (the drawing's layer index).
    arm : str
        Name of the arm that picks this pen.
    pose : ndarray, shape (4, 4)
        Seated pen-tip pose in the world (m); its z axis points up, out of the dock (the lift direction).
    """

    pen: str | int
    arm: str
    pose: np.ndarray


@dataclass(frozen=True)
class DockGeometry:
    """Heights (m, along the dock's z axis) of the five stages of a pen pick (the paper's Fig. 6).

    Picking goes ready -> approach -> half_grasp -> vertical_lift -> full_grasp; placing reverses it.
    """

    ready_m: float = 0.12
    approach_m: float = 0.03
    half_grasp_m: float = 0.0
    vertical_lift_m: float = 0.02
    full_grasp_m: float = 0.02

    def stages(self) -> dict[str, float]:
        """Stage name -> height above the seated pose (m), in picking order."""
        return {"ready": self.ready_m, "approach": self.approach_m, "half_grasp": self.half_grasp_m,
                "vertical_lift": self.vertical_lift_m, "full_grasp": self.full_grasp_m}


@dataclass(frozen=True)
class Tool:
    """Pen tool: default pen-tip length (m), gripper kind (``"robotiq-3f"`` or ``"fixed"``), the pens.

    ``pen_length_m`` and ``pen_diameter_m`` size the pen's collision capsule (from its tip up the tool
    axis); ``holder_size_m`` is the outer size (x, y, z) of a pen dock's holder below its seated tip.
    """

    tcp_m: float = 0.20
    gripper: str = "fixed"
    pen_length_m: float = 0.14
    pen_diameter_m: float = 0.012
    holder_size_m: tuple[float, float, float] = (0.04, 0.04, 0.05)


@dataclass(frozen=True)
class Obstacle:
    """A fixed box in the cell (table, wall, fixture) for the collision check.

    Attributes
    ----------
    name : str
    pose : ndarray, shape (4, 4)
        Box centre and axes in the world (m).
    size_m : ndarray, shape (3,)
        Full extents along the box axes (m).
    """

    name: str
    pose: np.ndarray
    size_m: np.ndarray


@dataclass(frozen=True)
class MobileBase:
    """An omnidirectional mobile base carrying the arm(s) marked ``mobile``.

    Attributes
    ----------
    type : str
        Base model (``"clearpath-ridgeback"``).
    omnidirectional : bool
        Whether it can translate sideways without turning (the planner keeps the yaw fixed).
    standoff_m : float
        Distance of the nominal arm base from the canvas plane along its normal (m).
    x_limits_m, y_limits_m : tuple of float
        Where the base may go in the world (m), for the arm base position.
    vmax_m_s : float
        Base speed used to estimate move times (m/s).
    body_size_m : ndarray, shape (3,)
        Full extents of the base's body box (m), in the frame of the arm base it carries.
    body_offset_m : ndarray, shape (3,)
        Centre of that box in the arm base frame (m).
    """

    type: str
    omnidirectional: bool
    standoff_m: float
    x_limits_m: tuple[float, float]
    y_limits_m: tuple[float, float]
    vmax_m_s: float = 0.3
    body_size_m: np.ndarray = field(default_factory=lambda: np.array([0.80, 0.96, 0.36]))
    body_offset_m: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -0.18]))


@dataclass(frozen=True)
class Cell:
    """A work cell: everything the planning stages need to know about the physical setup.

    Attributes
    ----------
    name : str
    robots : list of RobotSpec
    canvas : CanvasPlane
    docks : list of PenDock
    dock_geometry : DockGeometry
    tool : Tool
    speed_scale : float
        Fraction of the maximum joint speed used while drawing (the paper uses 0.2).
    lift_mm, travel_mm : float
        Pen-up height for short hops and travel height for long moves, above the canvas (mm).
    mobile_base : MobileBase or None
    reach_options : dict
        Margins passed to the robot model's ``reachable`` (``limit_margin``, ``singularity_margin``,
        rad), from the file's ``[reach]`` section; empty uses the model's defaults.
    source : str
        Preset name or file it came from.
    description : str
    obstacles : list of Obstacle
        Fixed boxes (table, wall, fixtures) the collision check keeps every body away from.
    safety_margin_mm : float
        Smallest distance (mm) any two bodies that may not touch keep in an exported plan.
    """

    name: str
    robots: list[RobotSpec]
    canvas: CanvasPlane
    docks: list[PenDock] = field(default_factory=list)
    dock_geometry: DockGeometry = field(default_factory=DockGeometry)
    tool: Tool = field(default_factory=Tool)
    speed_scale: float = 0.2
    lift_mm: float = 10.0
    travel_mm: float = 30.0
    mobile_base: MobileBase | None = None
    source: str = ""
    description: str = ""
    reach_options: dict[str, float] = field(default_factory=dict)
    obstacles: list[Obstacle] = field(default_factory=list)
    safety_margin_mm: float = 10.0

    def robot(self, name: str) -> RobotSpec:
        """The arm called ``name``."""
        for r in self.robots:
            if r.name == name:
                return r
        raise ParameterError(f"cell {self.name!r} has no arm {name!r}; its arms are "
                             f"{', '.join(r.name for r in self.robots)}")

    @property
    def is_mobile(self) -> bool:
        return self.mobile_base is not None and any(r.mobile for r in self.robots)

    def canvas_in_base(self, arm: str) -> np.ndarray:
        """Canvas frame expressed in the (nominal) base frame of ``arm``, shape (4, 4)."""
        return inv_pose(self.robot(arm).base) @ self.canvas.pose


# --------------------------------------------------------------------------------------------------
# loading and validation


def list_presets() -> list[str]:
    """Names of the cell presets shipped with tspbot."""
    d = resources.files(_PRESET_PACKAGE) / "cells"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def load_cell(name_or_path: str | Path) -> Cell:
    """Load a work cell from a preset name (see :func:`list_presets`) or a TOML file.

    Raises
    ------
    InputError
        The file is missing, unreadable, not TOML, or lacks a required section.
    ParameterError
        A value is impossible (unknown robot model, non-positive size, malformed pose, ...); the
        message names the file and the key.
    """
    s = str(name_or_path)
    if s in list_presets():
        res = resources.files(_PRESET_PACKAGE) / "cells" / f"{s}.toml"
        return parse_cell(res.read_text(encoding="utf-8"), source=f"preset {s}")
    path = Path(s)
    if not path.is_file():
        raise InputError(f"no cell {s!r}: not a preset ({', '.join(list_presets())}) and no such file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read cell file {path}: {exc}") from None
    return parse_cell(text, source=str(path))


def parse_cell(text: str, *, source: str = "<string>") -> Cell:
    """Parse and validate cell TOML ``text``; ``source`` names it in error messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not valid TOML ({exc})") from None
    return _Parser(doc, source).cell()


class _Parser:
    def __init__(self, doc: dict[str, Any], source: str) -> None:
        self.doc, self.src = doc, source

    # -- small typed getters; every error says file and key
    def err(self, key: str, msg: str) -> ParameterError:
        return ParameterError(f"{self.src}: {key}: {msg}")

    def section(self, key: str, *, required: bool) -> dict[str, Any] | None:
        v = self.doc.get(key)
        if v is None:
            if required:
                raise InputError(f"{self.src}: missing section [{key}]")
            return None
        if not isinstance(v, dict):
            raise InputError(f"{self.src}: [{key}] must be a table")
        return v

    def name(self, d: dict, key: str, where: str, what: str, default: str | None = None) -> str:
        """A name (of the cell, an arm, an obstacle): data, never a path or code (see tspbot.names)."""
        v = self.string(d, key, where, default)
        try:
            return check_name(v, what)
        except ParameterError as exc:
            raise self.err(f"{where}.{key}", str(exc)) from None

    def number(self, d: dict, key: str, where: str, default: float | None = None, *,
               positive: bool = False, nonneg: bool = False, lo: float | None = None,
               hi: float | None = None) -> float:
        if key not in d:
            if default is None:
                raise InputError(f"{self.src}: missing key {where}.{key}")
            return float(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise self.err(f"{where}.{key}", f"expected a number, got {v!r}")
        if positive and v <= 0:
            raise self.err(f"{where}.{key}", f"must be positive, got {v!r}")
        if nonneg and v < 0:
            raise self.err(f"{where}.{key}", f"must not be negative, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.err(f"{where}.{key}", f"must lie in [{lo}, {hi}], got {v!r}")
        return float(v)

    def vec(self, d: dict, key: str, where: str, n: int, default=None) -> np.ndarray:
        if key not in d:
            if default is None:
                raise InputError(f"{self.src}: missing key {where}.{key}")
            return np.asarray(default, dtype=np.float64)
        v = d[key]
        if (not isinstance(v, list) or len(v) != n
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
                or not np.all(np.isfinite(v))):
            raise self.err(f"{where}.{key}", f"expected a list of {n} numbers, got {v!r}")
        return np.asarray(v, dtype=np.float64)

    def pose(self, d: dict, where: str) -> np.ndarray:
        return pose_from_xyz_rpy(self.vec(d, "xyz", where, 3), self.vec(d, "rpy_deg", where, 3))

    def string(self, d: dict, key: str, where: str, default: str | None = None,
               choices: tuple[str, ...] | None = None) -> str:
        if key not in d:
            if default is None:
                raise InputError(f"{self.src}: missing key {where}.{key}")
            return default
        v = d[key]
        if not isinstance(v, str) or not v.strip():
            raise self.err(f"{where}.{key}", f"expected a non-empty string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(f"{where}.{key}", f"unknown value {v!r}; expected one of {', '.join(choices)}")
        return v

    def cell(self) -> Cell:
        doc = self.doc
        known = {"name", "description", "speed_scale", "tool", "heights", "canvas", "robots", "docks",
                 "dock_geometry", "mobile_base", "reach", "obstacles", "safety_margin_mm"}
        extra = sorted(set(doc) - known)
        if extra:
            raise InputError(f"{self.src}: unknown key(s) {', '.join(extra)}; expected "
                             f"{', '.join(sorted(known))}")
        name = self.name(doc, "name", "cell", "cell")
        speed = self.number(doc, "speed_scale", "cell", 0.2, positive=True, hi=1.0)
        tsec = self.section("tool", required=False) or {}
        holder = self.vec(tsec, "holder_size_mm", "tool", 3, [40.0, 40.0, 50.0])
        if np.any(holder <= 0):
            raise self.err("tool.holder_size_mm", f"sizes must be positive, got {holder.tolist()}")
        tool = Tool(tcp_m=self.number(tsec, "tcp", "tool", 0.20, positive=True, hi=1.0),
                    gripper=self.string(tsec, "gripper", "tool", "fixed", GRIPPERS),
                    pen_length_m=self.number(tsec, "pen_length_mm", "tool", 140.0, positive=True,
                                             hi=500.0) * 1e-3,
                    pen_diameter_m=self.number(tsec, "pen_diameter_mm", "tool", 12.0, positive=True,
                                               hi=100.0) * 1e-3,
                    holder_size_m=tuple(float(v) * 1e-3 for v in holder))
        margin = self.number(doc, "safety_margin_mm", "cell", 10.0, nonneg=True, hi=500.0)
        hsec = self.section("heights", required=False) or {}
        lift = self.number(hsec, "lift_mm", "heights", 10.0, positive=True)
        travel = self.number(hsec, "travel_mm", "heights", 30.0, positive=True)
        if travel < lift:
            raise self.err("heights.travel_mm", f"travel height {travel} mm is below the lift height "
                           f"{lift} mm")
        csec = self.section("canvas", required=True)
        assert csec is not None
        size = self.vec(csec, "max_size_mm", "canvas", 2)
        if np.any(size <= 0):
            raise self.err("canvas.max_size_mm", f"sizes must be positive, got {size.tolist()}")
        if np.any(size > MAX_CANVAS_MM):
            raise self.err("canvas.max_size_mm", f"sizes must be at most {MAX_CANVAS_MM:,.0f} mm (100 m), "
                           f"got {size.tolist()}")
        canvas = CanvasPlane(self.pose(csec, "canvas"), float(size[0]), float(size[1]),
                             self.number(csec, "margin_mm", "canvas", 10.0, nonneg=True))
        rlist = doc.get("robots")
        if rlist is None:
            raise InputError(f"{self.src}: missing section [[robots]] (at least one arm)")
        if not isinstance(rlist, list) or not rlist:
            raise InputError(f"{self.src}: [[robots]] must list at least one arm")
        robots = []
        for i, rd in enumerate(rlist):
            w = f"robots[{i}]"
            if not isinstance(rd, dict):
                raise InputError(f"{self.src}: {w} must be a table")
            robots.append(RobotSpec(
                name=self.name(rd, "name", w, "arm"),
                model=self.string(rd, "model", w, choices=MODELS),
                base=self.pose(rd, w),
                tcp_m=self.number(rd, "tcp", w, tool.tcp_m, positive=True, hi=1.0),
                mobile=bool(rd.get("mobile", False)),
            ))
        names = [r.name for r in robots]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise self.err("robots.name", f"duplicate arm name(s) {', '.join(dup)}")
        docks = []
        for i, dd in enumerate(doc.get("docks", []) or []):
            w = f"docks[{i}]"
            if not isinstance(dd, dict):
                raise InputError(f"{self.src}: {w} must be a table")
            pen = dd.get("pen")
            if isinstance(pen, bool) or not isinstance(pen, int | str) or (isinstance(pen, int) and pen < 0):
                raise self.err(f"{w}.pen", f"expected a pen name or a slot index >= 0, got {pen!r}")
            if isinstance(pen, str):
                pen = self.name(dd, "pen", w, "pen")
            arm = self.string(dd, "arm", w)
            if arm not in names:
                raise self.err(f"{w}.arm", f"no arm {arm!r} in this cell (arms: {', '.join(names)})")
            docks.append(PenDock(pen, arm, self.pose(dd, w)))
        gsec = self.section("dock_geometry", required=False) or {}
        g = DockGeometry(*(self.number(gsec, k, "dock_geometry", dflt, lo=-0.5, hi=0.5)
                           for k, dflt in (("ready_m", 0.12), ("approach_m", 0.03), ("half_grasp_m", 0.0),
                                           ("vertical_lift_m", 0.02), ("full_grasp_m", 0.02))))
        msec = self.section("mobile_base", required=False)
        mobile = None
        if msec is not None:
            xl = self.vec(msec, "x_limits_m", "mobile_base", 2)
            yl = self.vec(msec, "y_limits_m", "mobile_base", 2)
            for key, lim in (("x_limits_m", xl), ("y_limits_m", yl)):
                if lim[0] > lim[1]:
                    raise self.err(f"mobile_base.{key}", f"lower limit above upper: {lim.tolist()}")
            body = self.vec(msec, "body_size_m", "mobile_base", 3, [0.80, 0.96, 0.36])
            if np.any(body <= 0):
                raise self.err("mobile_base.body_size_m", f"sizes must be positive, got {body.tolist()}")
            mobile = MobileBase(
                body_size_m=body,
                body_offset_m=self.vec(msec, "body_offset_m", "mobile_base", 3, [0.0, 0.0, -0.18]),
                type=self.string(msec, "type", "mobile_base", choices=BASE_TYPES),
                omnidirectional=bool(msec.get("omnidirectional", True)),
                standoff_m=self.number(msec, "standoff_m", "mobile_base", positive=True),
                x_limits_m=(float(xl[0]), float(xl[1])), y_limits_m=(float(yl[0]), float(yl[1])),
                vmax_m_s=self.number(msec, "vmax_m_s", "mobile_base", 0.3, positive=True))
            if not mobile.omnidirectional:
                raise self.err("mobile_base.omnidirectional", "only omnidirectional bases are supported "
                               "(the base translates between regions without turning)")
            for i, r in enumerate(robots):
                if r.mobile:
                    dist = float(np.dot(r.base[:3, 3] - canvas.pose[:3, 3], canvas.normal))
                    if abs(dist - mobile.standoff_m) > 0.005:
                        raise self.err(f"robots[{i}].xyz", f"the mobile arm base is {dist:.3f} m from the "
                                       f"canvas plane but mobile_base.standoff_m is {mobile.standoff_m:.3f}"
                                       "; make them agree")
        elif any(r.mobile for r in robots):
            raise InputError(f"{self.src}: an arm is marked mobile but there is no [mobile_base] section")
        rsec = self.section("reach", required=False) or {}
        extra = sorted(set(rsec) - {"limit_margin_rad", "singularity_margin_rad"})
        if extra:
            raise InputError(f"{self.src}: [reach] has unknown key(s) {', '.join(extra)}; expected "
                             "limit_margin_rad, singularity_margin_rad")
        reach_opts = {}
        if "limit_margin_rad" in rsec:
            reach_opts["limit_margin"] = self.number(rsec, "limit_margin_rad", "reach", nonneg=True, hi=1.0)
        if "singularity_margin_rad" in rsec:
            reach_opts["singularity_margin"] = self.number(rsec, "singularity_margin_rad", "reach",
                                                           nonneg=True, hi=1.0)
        obstacles = []
        olist = doc.get("obstacles", []) or []
        if not isinstance(olist, list):
            raise InputError(f"{self.src}: [[obstacles]] must be a list of tables")
        for i, od in enumerate(olist):
            w = f"obstacles[{i}]"
            if not isinstance(od, dict):
                raise InputError(f"{self.src}: {w} must be a table")
            extra = sorted(set(od) - {"name", "xyz", "rpy_deg", "size_m"})
            if extra:
                raise InputError(f"{self.src}: {w} has unknown key(s) {', '.join(extra)}; expected name, "
                                 "xyz, rpy_deg, size_m")
            size_o = self.vec(od, "size_m", w, 3)
            if np.any(size_o <= 0):
                raise self.err(f"{w}.size_m", f"sizes must be positive, got {size_o.tolist()}")
            obstacles.append(Obstacle(self.name(od, "name", w, "obstacle"), self.pose(od, w), size_o))
        onames = [o.name for o in obstacles]
        dup = sorted({n for n in onames if onames.count(n) > 1})
        if dup:
            raise self.err("obstacles.name", f"duplicate obstacle name(s) {', '.join(dup)}")
        return Cell(name=name, robots=robots, canvas=canvas, docks=docks, dock_geometry=g, tool=tool,
                    speed_scale=speed, lift_mm=lift, travel_mm=travel, mobile_base=mobile,
                    source=self.src, description=str(doc.get("description", "")),
                    reach_options=reach_opts, obstacles=obstacles, safety_margin_mm=margin)
