"""Plotter SVG: millimetre units, one Inkscape layer per pen.

The document is ``width_mm`` × ``height_mm`` with a viewBox in millimetres (one user unit = 1 mm), so
plotter tools (vpype, AxiDraw, Inkscape) read it at true size. Each pen is a layer directly under the
root, labelled ``"N name"`` (``"!N name"`` asks AxiDraw-style tools to pause for a pen change), and
each stroke is one ``<path>``: cubic ``C`` segments when the stroke has a Bézier chain, else ``L``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from tspbot import fsutil
from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ParameterError
from tspbot.export._numfmt import number, pairs
from tspbot.path.split import pen_runs

__all__ = ["drawing_to_svg", "layer_label", "write_svg"]

SVG_NS = "http://www.w3.org/2000/svg"
INKSCAPE_NS = "http://www.inkscape.org/namespaces/inkscape"


def layer_label(index: int, name: str, *, pause: bool = False) -> str:
    """Inkscape layer label for pen ``index`` (1-based): ``"1 cyan"`` or ``"!1 cyan"`` to pause."""
    return f"{'!' if pause else ''}{index} {name}"


def _path_data(stroke: Stroke, decimals: int) -> str:
    bz = stroke.beziers
    if bz is not None and len(bz):
        head = "M" + pairs(bz[0, 0], decimals)
        body = "C" + pairs(bz[:, 1:].reshape(-1, 2), decimals)
        return head + body + ("Z" if stroke.closed else "")
    p = stroke.points
    if len(p) == 0:
        return ""
    if len(p) == 1:  # a dot: a zero-length segment, drawn by the round cap
        return "M" + pairs(p, decimals) + "L" + pairs(p, decimals)
    return (
        "M" + pairs(p[:1], decimals) + "L" + pairs(p[1:], decimals) + ("Z" if stroke.closed else "")
    )


def _layer_svg(layer: Layer, index: int, pause: bool, decimals: int,
               max_mm: float | None = None) -> str:
    if max_mm is None:
        return _one_layer(layer.pen, layer.strokes, index, pause and index > 1, decimals, "")
    runs = pen_runs(layer.strokes, max_mm)
    # a fresh pen of the same colour: the same layer number, with a pause before it
    return "\n".join(
        _one_layer(layer.pen, run, index, (pause and index > 1) or r > 1, decimals,
                   "" if r == 1 else f"-{r}", note="" if r == 1 else f" (fresh pen {r} of {len(runs)})")
        for r, run in enumerate(runs, start=1)
    )


def _one_layer(pen: Pen, strokes: list[Stroke], index: int, pause: bool, decimals: int, suffix: str,
               note: str = "") -> str:
    label = layer_label(index, pen.name, pause=pause) + note
    paths = "\n".join(
        f'    <path d="{d}"/>' for d in (_path_data(s, decimals) for s in strokes) if d
    )
    return (
        f'  <g inkscape:groupmode="layer" inkscape:label={quoteattr(label)} id="layer{index}{suffix}" '
        f'fill="none" stroke="{pen.color}" stroke-width="{number(pen.width_mm, 4)}" '
        f'stroke-linecap="round" stroke-linejoin="round">\n'
        + (paths + "\n" if paths else "")
        + "  </g>"
    )


def drawing_to_svg(drawing: Drawing, *, pause_between_pens: bool = False, decimals: int = 3,
                   max_length_m: float | Mapping[str, float] | None = None) -> str:
    """The drawing as a plotter SVG document.

    Parameters
    ----------
    drawing : Drawing
        Canvas size and strokes in mm.
    pause_between_pens : bool
        Label every layer after the first ``"!N name"`` so that the plotter pauses for a pen change.
    decimals : int
        Digits after the decimal point of coordinates (mm); 3 is a micrometre.
    max_length_m : float or mapping, optional
        Metres of ink a pen lasts (one value or by pen name): a pen's path is cut into runs no
        longer (:func:`tspbot.path.split.pen_runs`), each after the first a layer of its own with
        the same number, labelled to pause (``"!N name (fresh pen 2 of 3)"``).

    Returns
    -------
    str
        The SVG text (UTF-8, with an XML declaration).
    """
    if not isinstance(decimals, (int, np.integer)) or not 0 <= decimals <= 9:
        raise ParameterError(f"decimals must be an integer in 0..9, got {decimals!r}")
    w, h = number(drawing.width_mm, 4), number(drawing.height_mm, 4)
    title = escape(str(drawing.metadata.get("title", "tspbot drawing")))
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="{SVG_NS}" xmlns:inkscape="{INKSCAPE_NS}" version="1.1" '
            f'width="{w}mm" height="{h}mm" viewBox="0 0 {w} {h}">'
        ),
        f"  <title>{title}</title>",
    ]
    limits = _limits(drawing, max_length_m)
    parts += [
        _layer_svg(layer, i, pause_between_pens, int(decimals),
                   None if limits is None else limits.get(layer.pen.name))
        for i, layer in enumerate(drawing.layers, start=1)
    ]
    parts.append("</svg>\n")
    return "\n".join(parts)


def _limits(drawing: Drawing, max_length_m: float | Mapping[str, float] | None
            ) -> dict[str, float] | None:
    if max_length_m is None:
        return None
    from tspbot.export.gcode import pen_limits

    return pen_limits(drawing, max_length_m)


def write_svg(
    drawing: Drawing, path: str | Path, *, pause_between_pens: bool = False, decimals: int = 3,
    max_length_m: float | Mapping[str, float] | None = None,
) -> Path:
    """Write :func:`drawing_to_svg` to ``path`` atomically and return the path."""
    return fsutil.write_text(
        path, drawing_to_svg(drawing, pause_between_pens=pause_between_pens, decimals=decimals,
                             max_length_m=max_length_m)
    )
