"""Pen palettes: the TOML file format, its validation, and the presets shipped with TSP-Bot.

A palette file lists the pens one owns, one ``[[pen]]`` table each::

    # my pens
    paper = "#ffffff"            # optional, the paper colour (default white)

    [[pen]]
    name = "cyan"
    color = "#00a0e0"            # "#rrggbb", or [r, g, b] as 0-255 integers or 0-1 floats
    width_mm = 0.3               # optional, default 0.3
    points = 12000               # optional: this pen's point count, instead of its share of --points
    max_length_m = 150           # optional: metres of ink the pen lasts; longer paths get fresh pens

Presets live in ``tspbot/data/palettes/<name>.toml``; :func:`preset_names` lists them.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from tspbot.colour._inkmodel import pen_densities
from tspbot.drawing import MAX_PEN_WIDTH_MM, Pen
from tspbot.errors import InputError, ParameterError
from tspbot.names import check_name

__all__ = ["Palette", "list_palettes", "load_palette", "palette_to_toml", "parse_palette", "preset_names",
           "preset_path"]

#: Most pens in one palette.
MAX_PENS = 64
_PEN_KEYS = {"name", "color", "colour", "width_mm", "points", "max_length_m"}
_TOP_KEYS = {"pen", "paper", "name", "description"}
#: A pen whose strongest optical density (natural log) is below this leaves no visible mark on white
#: paper (linear transmittance above ~0.9 in every channel, e.g. #f4f4f4).
MIN_PEN_DENSITY = 0.1


@dataclass(frozen=True)
class Palette:
    """A validated list of pens.

    Attributes
    ----------
    pens : list of Pen
        In file order (the drawing order).
    overrides : dict of str to int
        Per-pen point counts given in the file (``points = ...``).
    pen_lengths : dict of str to float
        Metres of ink a pen lasts (``max_length_m = ...``): plotter and robot outputs cut its path
        into runs no longer, with a fresh pen between them.
    paper : str
        Paper colour ``"#rrggbb"``.
    source : str
        Where it came from (file path, preset name), for messages.
    """

    pens: list[Pen]
    overrides: dict[str, int] = field(default_factory=dict)
    paper: str = "#ffffff"
    source: str = "<palette>"
    pen_lengths: dict[str, float] = field(default_factory=dict)


def preset_names() -> list[str]:
    """Names of the palettes shipped with TSP-Bot (``cmyk``, ``cmy+k``, ...)."""
    root = resources.files("tspbot") / "data" / "palettes"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def list_palettes() -> list[str]:
    """The palettes ``separate`` accepts by name: ``cmyk`` (with GCR), the presets, and ``kmeans:K``."""
    return [*sorted(set(preset_names()) | {"cmyk"}), "kmeans:K"]


def preset_path(name: str) -> Path:
    """Path of the shipped preset ``name``; raises :class:`ParameterError` listing them if unknown."""
    if name not in preset_names():
        raise ParameterError(f"unknown palette preset {name!r}; presets: {', '.join(preset_names())}, "
                             "or give 'cmyk', 'kmeans:K' or a palette .toml file")
    return Path(str(resources.files("tspbot") / "data" / "palettes" / f"{name}.toml"))


def _color_to_hex(value: Any, where: str) -> str:
    if isinstance(value, str):
        s = value.strip().lower()
        if not s.startswith("#"):
            s = "#" + s
        if len(s) == 4:  # #rgb shorthand
            s = "#" + "".join(ch * 2 for ch in s[1:])
        if len(s) == 7 and all(ch in "0123456789abcdef" for ch in s[1:]):
            return s
        raise InputError(f"{where}: colour {value!r} is not a hex colour like \"#00a0e0\"")
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        if all(isinstance(v, int) for v in value) and all(0 <= v <= 255 for v in value):
            return "#" + "".join(f"{int(v):02x}" for v in value)
        if all(isinstance(v, float) and math.isfinite(v) and 0.0 <= v <= 1.0 for v in value):
            return "#" + "".join(f"{round(v * 255):02x}" for v in value)
    raise InputError(f"{where}: colour {value!r} must be \"#rrggbb\" or [r, g, b] (0-255 integers or "
                     "0-1 floats)")


def parse_palette(data: Mapping[str, Any], *, source: str = "<palette>") -> Palette:
    """Validate a parsed palette table (as from ``tomllib``) into a :class:`Palette`.

    Raises
    ------
    InputError
        Naming ``source`` and the pen: no pens, unknown key, bad colour, duplicate name, a pen as light
        as the paper, a bad width or point count.
    """
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise InputError(f"palette {source}: unknown key(s) {', '.join(sorted(unknown))}; expected "
                         "[[pen]] tables and optionally paper = \"#rrggbb\"")
    paper = _color_to_hex(data.get("paper", "#ffffff"), f"palette {source}, paper")
    entries = data.get("pen")
    if not entries:
        raise InputError(f"palette {source} has no pens: add at least one [[pen]] table with a name and "
                         "a color")
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise InputError(f"palette {source}: 'pen' must be a list of [[pen]] tables")
    if len(entries) > MAX_PENS:
        raise InputError(f"palette {source} has {len(entries)} pens; a drawing takes at most {MAX_PENS} "
                         "(each pen is a separate tour and a pen change); merge similar colours")
    pens: list[Pen] = []
    overrides: dict[str, int] = {}
    lengths: dict[str, float] = {}
    seen: set[str] = set()
    paper_d = pen_densities(np.array([[int(paper[i:i + 2], 16) / 255 for i in (1, 3, 5)]]))[:, 0]
    for n, e in enumerate(entries, 1):
        name = e.get("name")
        where = f"palette {source}, pen {name!r}" if isinstance(name, str) else f"palette {source}, pen #{n}"
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{where}: needs a non-empty name = \"...\"")
        try:
            check_name(name, "pen")
        except ParameterError as exc:
            raise InputError(f"palette {source}, pen #{n}: {exc}") from None
        bad = set(e) - _PEN_KEYS
        if bad:
            raise InputError(f"{where}: unknown key(s) {', '.join(sorted(bad))}; allowed: name, color, "
                             "width_mm, points, max_length_m")
        if name in seen:
            raise InputError(f"palette {source}: duplicate pen name {name!r}; pen names must be unique")
        seen.add(name)
        if "color" not in e and "colour" not in e:
            raise InputError(f"{where}: needs a color = \"#rrggbb\"")
        color = _color_to_hex(e.get("color", e.get("colour")), where)
        width = e.get("width_mm", 0.3)
        if isinstance(width, bool) or not isinstance(width, (int, float)) or not math.isfinite(width) \
                or not 0 < width <= MAX_PEN_WIDTH_MM:
            raise InputError(f"{where}: width_mm must be a number of mm in (0, {MAX_PEN_WIDTH_MM:g}], "
                             f"got {width!r}")
        rgb = np.array([[int(color[i:i + 2], 16) / 255 for i in (1, 3, 5)]])
        dens = pen_densities(rgb)[:, 0] - paper_d
        if dens.max() < MIN_PEN_DENSITY:
            raise InputError(f"{where}: colour {color} is as light as the paper ({paper}) and would leave "
                             "no mark; the paper is the background, remove this pen")
        if "points" in e:
            pts = e["points"]
            if isinstance(pts, bool) or not isinstance(pts, int) or pts < 0:
                raise InputError(f"{where}: points must be a non-negative integer, got {pts!r}")
            overrides[name] = int(pts)
        if "max_length_m" in e:
            ml = e["max_length_m"]
            if isinstance(ml, bool) or not isinstance(ml, (int, float)) or not math.isfinite(ml) \
                    or not ml > 0:
                raise InputError(f"{where}: max_length_m must be a positive number of metres (the ink "
                                 f"a pen lasts), got {ml!r}")
            lengths[name] = float(ml)
        pens.append(Pen(name=name, color=color, width_mm=float(width)))
    return Palette(pens=pens, overrides=overrides, paper=paper, source=source, pen_lengths=lengths)


def load_palette(source: str | Path) -> Palette:
    """Read a palette file, or a shipped preset by name (see :func:`preset_names`).

    Parameters
    ----------
    source : str or Path
        A ``.toml`` path, or a preset name such as ``"cmy+k"``.

    Raises
    ------
    InputError
        The file is missing or is not valid TOML, or a pen in it is invalid (see :func:`parse_palette`).
    ParameterError
        ``source`` is neither an existing file nor a preset name.
    """
    p = Path(source)
    if not p.is_file():
        if isinstance(source, str) and not source.endswith(".toml") and "/" not in source:
            p = preset_path(source)
        elif p.is_dir():
            raise InputError(f"palette {p} is a directory; give a .toml file")
        else:
            raise InputError(f"palette file {p} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read palette {p}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"palette {p} is not valid TOML: {exc}") from None
    return parse_palette(data, source=str(p))


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False)  # a JSON string literal is a valid TOML basic string


def palette_to_toml(pens: Sequence[Pen], *, overrides: Mapping[str, int] | None = None,
                    paper: str = "#ffffff", comments: Sequence[str] = (),
                    pen_comments: Mapping[str, str] | None = None,
                    pen_lengths: Mapping[str, float] | None = None) -> str:
    """The TOML text of a palette, in the format :func:`load_palette` reads.

    Parameters
    ----------
    pens : sequence of Pen
    overrides : mapping of pen name to point count, optional
    paper : str
        Paper colour ``"#rrggbb"``.
    comments : sequence of str
        Lines written as ``#`` comments at the top.
    pen_comments : mapping of pen name to str, optional
        A comment written above each pen's table.
    pen_lengths : mapping of pen name to metres, optional
        ``max_length_m`` of each pen.
    """
    lines = [f"# {c}" for c in comments]
    lines.append(f"paper = {_toml_str(paper)}")
    for pen in pens:
        lines.append("")
        if pen_comments and pen.name in pen_comments:
            lines.append(f"# {pen_comments[pen.name]}")
        lines += ["[[pen]]", f"name = {_toml_str(pen.name)}", f"color = {_toml_str(pen.color)}",
                  f"width_mm = {float(pen.width_mm)!r}"]
        if overrides and pen.name in overrides:
            lines.append(f"points = {int(overrides[pen.name])}")
        if pen_lengths and pen.name in pen_lengths:
            lines.append(f"max_length_m = {float(pen_lengths[pen.name])!r}")
    return "\n".join(lines) + "\n"
