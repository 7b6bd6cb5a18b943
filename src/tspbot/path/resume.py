"""Where to start a drawing part-way: ``--from`` specifications turned into a :class:`DrawPosition`.

A plot that stopped (a jam, a dry pen, a power cut) is continued from a stroke index, a share of the
pen-down length, a time into the program, or a G-code line number (through the ``.resume.json``
index written beside the G-code). The drawing is then cut there with
:func:`~tspbot.path.split.drawing_from`, and every output of what is left starts with the pen up,
travels, and lowers the pen: the same approach as any other stroke.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from tspbot.drawing import Drawing
from tspbot.errors import ParameterError
from tspbot.path.split import DrawPosition, stroke_pieces

__all__ = ["FromSpec", "parse_from", "position_at_length", "position_at_stroke", "total_length"]

_TIME = re.compile(r"^(?:(\d+):)?(\d+):(\d{1,2}(?:\.\d*)?)$")


@dataclass(frozen=True)
class FromSpec:
    """A parsed ``--from``: ``kind`` is ``"stroke"`` (``value`` a stroke index counted from 0 over
    all pens in drawing order), ``"share"`` (of the pen-down length, 0..1), ``"time"`` (seconds
    into the program) or ``"line"`` (a G-code line number, from 1)."""

    kind: str
    value: float


def parse_from(text: str) -> FromSpec:
    """Parse ``STROKE`` / ``stroke:N``, ``PCT%``, ``Ns`` / ``[h:]mm:ss`` / ``t:SECONDS`` and
    ``line:N``; a clear :class:`ParameterError` otherwise."""
    t = str(text).strip().lower()
    hint = ("use a stroke index (120 or stroke:120), a share of the pen-down length (35%), a time "
            "into the program (830s, 13:50 or 1:02:03) or a G-code line (line:5120)")
    try:
        if t.endswith("%"):
            v = float(t[:-1])
            if not 0 <= v <= 100:
                raise ParameterError(f"--from {text}: a share must be from 0% to 100%")
            return FromSpec("share", v / 100.0)
        if t.startswith("line:"):
            n = int(t[5:])
            if n < 1:
                raise ParameterError(f"--from {text}: G-code lines count from 1")
            return FromSpec("line", float(n))
        if t.startswith("stroke:") or t.isdigit():
            n = int(t.split(":", 1)[-1])
            if n < 0:
                raise ParameterError(f"--from {text}: strokes count from 0")
            return FromSpec("stroke", float(n))
        m = _TIME.match(t)
        if m:
            h, mi, se = m.groups()
            return FromSpec("time", (int(h) if h else 0) * 3600 + int(mi) * 60 + float(se))
        if t.startswith("t:") or t.endswith("s"):
            v = float(t[2:] if t.startswith("t:") else t[:-1])
            if not (np.isfinite(v) and v >= 0):
                raise ParameterError(f"--from {text}: a time must be >= 0 seconds")
            return FromSpec("time", v)
    except ValueError:
        pass
    raise ParameterError(f"--from {text!r} is not understood; {hint}")


def _strokes(drawing: Drawing) -> list[tuple[int, int]]:
    return [(li, si) for li, layer in enumerate(drawing.layers) for si in range(len(layer.strokes))]


def position_at_stroke(drawing: Drawing, index: int) -> DrawPosition:
    """The start of stroke ``index`` (from 0, over all pens in drawing order)."""
    order = _strokes(drawing)
    if not 0 <= index < len(order):
        raise ParameterError(f"--from stroke {index}: the drawing has {len(order)} strokes "
                             f"(0..{len(order) - 1})")
    li, si = order[index]
    return DrawPosition(li, si, 0.0)


def _stroke_length(drawing: Drawing, li: int, si: int) -> float:
    return float(stroke_pieces(drawing.layers[li].strokes[si])[0].sum())


def total_length(drawing: Drawing) -> float:
    """Pen-down length of the whole drawing, mm (as :func:`position_at_length` measures it)."""
    return float(sum(_stroke_length(drawing, li, si) for li, si in _strokes(drawing)))


def position_at_length(drawing: Drawing, length_mm: float) -> DrawPosition:
    """The place ``length_mm`` of pen-down path into the drawing (the end for more than all)."""
    left = max(0.0, float(length_mm))
    order = _strokes(drawing)
    for li, si in order:
        ln = _stroke_length(drawing, li, si)
        if left < ln:
            return DrawPosition(li, si, left)
        left -= ln
    if not order:
        raise ParameterError("the drawing has no strokes to resume")
    li, si = order[-1]
    return DrawPosition(li, si, _stroke_length(drawing, li, si))
