"""G-code profiles: TOML files describing how a plotter lifts its pen, how fast it moves, and so on."""

from __future__ import annotations

import string
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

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
    "vars",
}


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
    vars : dict
        Free values used by the templates (Z heights, servo angles, ...).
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
    vars: dict[str, Any] = field(default_factory=dict)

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
