"""Plotter SVG: millimetre units, one Inkscape layer per pen.

The document is ``width_mm`` × ``height_mm`` with a viewBox in millimetres (one user unit = 1 mm), so
plotter tools (vpype, AxiDraw, Inkscape) read it at true size. Each pen is a layer directly under the
root, labelled ``"N name"`` (``"!N name"`` asks AxiDraw-style tools to pause for a pen change), and
each stroke is one ``<path>``: cubic ``C`` segments when the stroke has a Bézier chain, else ``L``.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from tspbot import fsutil
from tspbot.drawing import Drawing, Layer, Stroke
from tspbot.errors import ParameterError
from tspbot.export._numfmt import number, pairs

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


def _layer_svg(layer: Layer, index: int, pause: bool, decimals: int) -> str:
    pen = layer.pen
    label = layer_label(index, pen.name, pause=pause and index > 1)
    paths = "\n".join(
        f'    <path d="{d}"/>' for d in (_path_data(s, decimals) for s in layer.strokes) if d
    )
    return (
        f'  <g inkscape:groupmode="layer" inkscape:label={quoteattr(label)} id="layer{index}" '
        f'fill="none" stroke="{pen.color}" stroke-width="{number(pen.width_mm, 4)}" '
        f'stroke-linecap="round" stroke-linejoin="round">\n'
        + (paths + "\n" if paths else "")
        + "  </g>"
    )


def drawing_to_svg(drawing: Drawing, *, pause_between_pens: bool = False, decimals: int = 3) -> str:
    """The drawing as a plotter SVG document.

    Parameters
    ----------
    drawing : Drawing
        Canvas size and strokes in mm.
    pause_between_pens : bool
        Label every layer after the first ``"!N name"`` so that the plotter pauses for a pen change.
    decimals : int
        Digits after the decimal point of coordinates (mm); 3 is a micrometre.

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
    parts += [
        _layer_svg(layer, i, pause_between_pens, int(decimals))
        for i, layer in enumerate(drawing.layers, start=1)
    ]
    parts.append("</svg>\n")
    return "\n".join(parts)


def write_svg(
    drawing: Drawing, path: str | Path, *, pause_between_pens: bool = False, decimals: int = 3
) -> Path:
    """Write :func:`drawing_to_svg` to ``path`` atomically and return the path."""
    return fsutil.write_text(
        path, drawing_to_svg(drawing, pause_between_pens=pause_between_pens, decimals=decimals)
    )
