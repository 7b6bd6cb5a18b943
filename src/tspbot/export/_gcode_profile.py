"""G-code profiles: TOML files describing how a plotter lifts its pen, how fast it moves, and so on."""

from __future__ import annotations

import string
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tspbot.errors import InputError, ParameterError

_KNOWN = {
    "name",
    "description",
    "units",
    "flip_y",
    "origin_mm",
    "feed_draw",
    "feed_travel",
    "travel_rapid",
    "decimals",
    "tolerance_mm",
    "curves",
    "pen_up",
    "pen_down",
    "dwell",
    "dwell_s",
    "header",
    "footer",
    "pen_change",
    "layer_start",
    "pen_refresh",
    "vars",
    "firmware",
    "lift",
    "requires",
    "travel_mm",
    "rapid_mm_min",
    "max_rate_mm_min",
    "accel_mm_s2",
    "junction_deviation_mm",
    "planner_blocks",
    "pen_move_s",
}

FIRMWARES = ("generic", "grbl", "marlin", "linuxcnc")
LIFTS = ("z", "servo")


@dataclass(frozen=True)
class GcodeProfile:
    """How one kind of plotter wants its G-code.

    Attributes
    ----------
    name, description : str
        Identification.
    units : {"mm", "inch"}
        Output units; coordinates (mm in the drawing) and feeds (mm/min) are converted.
    flip_y : bool
        Machine y points up: ``y_machine = height - y``.
    origin_mm : tuple of float
        Machine position (mm) of the drawing's reference corner (bottom-left with ``flip_y``).
    feed_draw, feed_travel : float
        Feed rates in mm/min for pen-down moves and for travel (when ``travel_rapid`` is false).
    travel_rapid : bool
        Travel with ``G0`` (machine maximum speed) rather than ``G1`` at ``feed_travel``.
    decimals : int
        Digits after the decimal point of coordinates.
    tolerance_mm : float
        Chord tolerance when Bézier segments are flattened to lines.
    curves : {"lines", "g5"}
        Bézier segments as flattened ``G1`` lines or as ``G5`` cubic splines.
    pen_up, pen_down, dwell, header, footer, pen_change, layer_start : str
        Templates (``str.format`` fields: ``{pen}``, ``{index}``, ``{color}``, ``{pen_width_mm}``,
        ``{name}``,
        ``{width_mm}``, ``{height_mm}`` (canvas), ``{n_pens}``, ``{dwell_s}``, ``{dwell_ms}``, ``{pen_up}``, ``{pen_down}``,
        ``{units_code}``, ``{origin_x}``, ``{origin_y}`` and every key of ``vars``).
    dwell_s : float
        Pause after each pen move, seconds (0: none).
    pen_refresh : str
        Template of the pause where a worn pen is swapped for a fresh one of the same colour (see
        ``max_length_m``; fields as ``pen_change`` plus ``{run}``, ``{runs}`` and ``{ink_m}``).
    vars : dict
        Free values used by the templates (Z heights, servo angles, ...).
    firmware : {"generic", "grbl", "marlin", "linuxcnc"}
        The firmware the header, footer and pauses are written for (stated in the file header).
    lift : {"z", "servo"}
        How the pen moves: a Z axis, or a servo (stated in the file header).
    requires : str
        What the machine needs beyond stock firmware (e.g. a servo-enabled GRBL build).
    travel_mm : tuple of float, optional
        The machine's X and Y travel; a drawing that does not fit is refused (see
        :func:`tspbot.export.layout.layout_drawing`).
    rapid_mm_min, max_rate_mm_min : float
        ``G0`` speed, and the per-axis speed limit (one value or ``[x, y]``), mm/min.
    accel_mm_s2 : float or pair of float
        Per-axis acceleration (GRBL ``$120``/``$121``, Marlin ``M201``), mm/s².
    junction_deviation_mm : float
        Corner rule of the planner (GRBL ``$11``, Marlin ``M205 J``), mm.
    planner_blocks : int
        Look-ahead of the firmware's planner in blocks (GRBL 16, Marlin 16; 0: unlimited).
    pen_move_s : float
        Time of one pen move, up or down, before the dwell (for the time estimate), seconds.
    """

    name: str
    pen_up: str
    pen_down: str
    description: str = ""
    units: str = "mm"
    flip_y: bool = True
    origin_mm: tuple[float, float] = (0.0, 0.0)
    feed_draw: float = 1500.0
    feed_travel: float = 4000.0
    travel_rapid: bool = True
    decimals: int = 3
    tolerance_mm: float = 0.02
    curves: str = "lines"
    dwell: str = ""
    dwell_s: float = 0.0
    header: str = ""
    footer: str = ""
    pen_change: str = "M0 ; change to pen {index} {pen}"
    layer_start: str = ""
    pen_refresh: str = "M0 ; fit a fresh {pen} pen ({ink_m} m drawn), then resume"
    vars: dict[str, Any] = field(default_factory=dict)
    firmware: str = "generic"
    lift: str = "z"
    requires: str = ""
    travel_mm: tuple[float, float] | None = None
    rapid_mm_min: float = 5000.0
    max_rate_mm_min: float | tuple[float, float] = 10000.0
    accel_mm_s2: float | tuple[float, float] = 1000.0
    junction_deviation_mm: float = 0.01
    planner_blocks: int = 16
    pen_move_s: float = 0.1

    def __post_init__(self) -> None:
        if self.units not in ("mm", "inch"):
            raise ParameterError(
                f"G-code profile {self.name!r}: units must be 'mm' or 'inch', got {self.units!r}"
            )
        if self.curves not in ("lines", "g5"):
            raise ParameterError(
                f"G-code profile {self.name!r}: curves must be 'lines' or 'g5', got {self.curves!r}"
            )
        for key in ("feed_draw", "feed_travel", "tolerance_mm"):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or not v > 0:
                raise ParameterError(
                    f"G-code profile {self.name!r}: {key} must be a positive number, got {v!r}"
                )
        if self.firmware not in FIRMWARES:
            raise ParameterError(
                f"G-code profile {self.name!r}: firmware must be one of {', '.join(FIRMWARES)}, "
                f"got {self.firmware!r}"
            )
        if self.lift not in LIFTS:
            raise ParameterError(
                f"G-code profile {self.name!r}: lift must be 'z' or 'servo', got {self.lift!r}"
            )
        for key in ("rapid_mm_min", "max_rate_mm_min", "accel_mm_s2"):
            v = getattr(self, key)
            vals = list(v) if isinstance(v, (list, tuple)) else [v]
            if len(vals) not in (1, 2) or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) and x > 0
                for x in vals
            ):
                raise ParameterError(
                    f"G-code profile {self.name!r}: {key} must be a positive number or [x, y], "
                    f"got {v!r}"
                )
            if isinstance(v, list):
                object.__setattr__(self, key, tuple(float(x) for x in v))
        for key in ("junction_deviation_mm", "pen_move_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0:
                raise ParameterError(
                    f"G-code profile {self.name!r}: {key} must be a number >= 0, got {v!r}"
                )
        if isinstance(self.planner_blocks, bool) or not isinstance(self.planner_blocks, int) \
                or self.planner_blocks < 0:
            raise ParameterError(
                f"G-code profile {self.name!r}: planner_blocks must be an integer >= 0"
            )
        if self.travel_mm is not None:
            t = self.travel_mm
            if not isinstance(t, (list, tuple)) or len(t) != 2 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0 for x in t
            ):
                raise ParameterError(
                    f"G-code profile {self.name!r}: travel_mm must be [x, y] in mm, got {t!r}"
                )
            object.__setattr__(self, "travel_mm", (float(t[0]), float(t[1])))
        if not isinstance(self.dwell_s, (int, float)) or self.dwell_s < 0:
            raise ParameterError(f"G-code profile {self.name!r}: dwell_s must be >= 0 seconds")
        if self.dwell_s > 0 and not self.dwell.strip():
            raise ParameterError(
                f"G-code profile {self.name!r}: dwell_s > 0 needs a dwell template "
                "(e.g. 'G4 P{dwell_s}')"
            )
        if not isinstance(self.decimals, int) or not 0 <= self.decimals <= 6:
            raise ParameterError(f"G-code profile {self.name!r}: decimals must be an integer 0..6")
        if len(self.origin_mm) != 2:
            raise ParameterError(f"G-code profile {self.name!r}: origin_mm must be [x, y]")
        object.__setattr__(self, "origin_mm", (float(self.origin_mm[0]), float(self.origin_mm[1])))
        if not self.pen_up.strip() or not self.pen_down.strip():
            raise ParameterError(
                f"G-code profile {self.name!r}: pen_up and pen_down must be commands"
            )
        fields = {
            f
            for t in (
                self.pen_up,
                self.pen_down,
                self.dwell,
                self.header,
                self.footer,
                self.pen_change,
                self.layer_start,
                self.pen_refresh,
            )
            for _, f, _, _ in string.Formatter().parse(t)
            if f
        }
        known = set(self.vars) | {
            "pen",
            "index",
            "color",
            "width_mm",
            "pen_width_mm",
            "name",
            "height_mm",
            "n_pens",
            "dwell_s",
            "dwell_ms",
            "pen_up",
            "pen_down",
            "units_code",
            "origin_x",
            "origin_y",
            "run",
            "runs",
            "ink_m",
        }
        unknown = sorted(
            f for f in fields if f.split(".")[0].split("[")[0].split(":")[0] not in known
        )
        if unknown:
            raise ParameterError(
                f"G-code profile {self.name!r}: unknown template field(s) "
                f"{', '.join(unknown)}; define them under [vars]"
            )

    @property
    def scale(self) -> float:
        """Output units per mm."""
        return 1.0 if self.units == "mm" else 1.0 / 25.4

    @classmethod
    def from_toml(cls, text: str, *, source: str = "<string>") -> GcodeProfile:
        """Parse a profile from TOML text."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"G-code profile {source} is not valid TOML: {exc}") from None
        unknown = sorted(set(data) - _KNOWN)
        if unknown:
            raise InputError(f"G-code profile {source}: unknown key(s) {', '.join(unknown)}")
        for key in ("name", "pen_up", "pen_down"):
            if key not in data:
                raise InputError(f"G-code profile {source} lacks {key!r}")
        if "origin_mm" in data:
            data["origin_mm"] = tuple(data["origin_mm"])
        try:
            return cls(**data)
        except TypeError as exc:
            raise InputError(f"G-code profile {source}: {exc}") from None


def list_profiles() -> list[str]:
    """Names of the shipped profiles (``src/tspbot/data/gcode/*.toml``)."""
    root = resources.files("tspbot") / "data" / "gcode"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_profile(profile: str | Path | GcodeProfile) -> GcodeProfile:
    """A shipped profile by name, a profile TOML file by path, or ``profile`` itself."""
    if isinstance(profile, GcodeProfile):
        return profile
    p = Path(profile)
    if p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            raise InputError(f"G-code profile file {p} does not exist")
        return GcodeProfile.from_toml(p.read_text(encoding="utf-8"), source=str(p))
    name = str(profile)
    res = resources.files("tspbot") / "data" / "gcode" / f"{name}.toml"
    if not res.is_file():
        raise ParameterError(
            f"unknown G-code profile {name!r}; shipped: {', '.join(list_profiles())} "
            "(or give the path of a .toml profile)"
        )
    return GcodeProfile.from_toml(res.read_text(encoding="utf-8"), source=name)
