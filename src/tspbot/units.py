"""Unit-aware lengths and page sizes, as plotter users write them (``0.3mm``, ``315x250mm``, ``a4``).

Everything is converted to millimetres.
"""

from __future__ import annotations

import re

from tspbot.errors import ParameterError

__all__ = ["PAGE_SIZES_MM", "UNITS_MM", "parse_length", "parse_size"]

UNITS_MM: dict[str, float] = {
    "mm": 1.0,
    "cm": 10.0,
    "m": 1000.0,
    "in": 25.4,
    "inch": 25.4,
    "pt": 25.4 / 72.0,
    "px": 25.4 / 96.0,  # CSS pixel, as SVG and vpype use
}

# ISO 216 and US sizes, portrait (width x height) in mm.
PAGE_SIZES_MM: dict[str, tuple[float, float]] = {
    "a0": (841.0, 1189.0),
    "a1": (594.0, 841.0),
    "a2": (420.0, 594.0),
    "a3": (297.0, 420.0),
    "a4": (210.0, 297.0),
    "a5": (148.0, 210.0),
    "a6": (105.0, 148.0),
    "letter": (215.9, 279.4),
    "legal": (215.9, 355.6),
    "tabloid": (279.4, 431.8),
}

_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_LENGTH = re.compile(rf"^\s*({_NUM})\s*([a-zA-Z]*)\s*$")
_SIZE = re.compile(rf"^\s*({_NUM})\s*([a-zA-Z]*)\s*[xX×]\s*({_NUM})\s*([a-zA-Z]*)\s*$")


def parse_length(text: str | float | int, *, default_unit: str = "mm") -> float:
    """Parse a length such as ``"0.3mm"``, ``"2cm"``, ``"1in"`` or a bare number into mm.

    Raises
    ------
    ParameterError
        If the text is not a length or the unit is unknown.
    """
    if isinstance(text, (int, float)):
        return float(text) * UNITS_MM[default_unit]
    m = _LENGTH.match(str(text))
    if not m:
        raise ParameterError(f"{text!r} is not a length; write it like 0.3mm, 2cm or 1in")
    value, unit = float(m.group(1)), (m.group(2).lower() or default_unit)
    if unit not in UNITS_MM:
        raise ParameterError(f"unknown unit {unit!r} in {text!r}; use one of {', '.join(UNITS_MM)}")
    return value * UNITS_MM[unit]


def parse_size(text: str) -> tuple[float, float]:
    """Parse a canvas size (``"315x250mm"``, ``"30x25cm"``, ``"a4"``, ``"a4-landscape"``) into mm.

    Returns
    -------
    (width_mm, height_mm) : tuple of float
        Both strictly positive.

    Raises
    ------
    ParameterError
        If the size cannot be parsed or is not positive.
    """
    s = str(text).strip().lower()
    landscape = False
    for suffix in ("-landscape", "_landscape", "-l"):
        if s.endswith(suffix):
            s, landscape = s[: -len(suffix)], True
            break
    if s in PAGE_SIZES_MM:
        w, h = PAGE_SIZES_MM[s]
        w, h = (h, w) if landscape else (w, h)
    else:
        m = _SIZE.match(s)
        if not m:
            raise ParameterError(
                f"{text!r} is not a canvas size; write it like 315x250mm, 30x25cm or a4 "
                f"(known pages: {', '.join(PAGE_SIZES_MM)})"
            )
        u2 = m.group(4) or "mm"
        u1 = m.group(2) or u2
        w = parse_length(m.group(1) + u1)
        h = parse_length(m.group(3) + u2)
    if not (w > 0 and h > 0) or w == float("inf") or h == float("inf"):
        raise ParameterError(f"canvas size {text!r} must be positive in both directions")
    return (float(w), float(h))
