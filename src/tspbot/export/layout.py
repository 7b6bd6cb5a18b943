"""Page layout for plotter exports: a drawing placed on a sheet of paper, like vpype's ``layout``.

The drawing (its canvas, ``width_mm`` × ``height_mm``) is centred on the paper inside the margins,
optionally turned a quarter turn so that its long side follows the paper's, and scaled only when
asked (``fit``): a drawing larger than the space inside the margins is refused otherwise, because
shrinking a TSP drawing changes its tone (its lines get denser). The result is a new
:class:`~tspbot.drawing.Drawing` the size of the paper, so every writer (SVG, G-code) and the time
estimate see the page as the plotter does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tspbot.drawing import Drawing, Layer, Stroke
from tspbot.errors import ParameterError

__all__ = ["Layout", "check_travel", "layout_drawing"]

@dataclass(frozen=True)
class Layout:
    """Where the drawing went: ``scale`` (1 unless fitted), ``rotated`` (a quarter turn, clockwise
    on the page) and ``offset_mm`` (the drawing canvas's top-left corner on the page)."""

    paper_mm: tuple[float, float]
    scale: float
    rotated: bool
    offset_mm: tuple[float, float]

    def as_dict(self) -> dict[str, object]:
        """Plain values for reports and the resume index."""
        return {"paper_mm": list(self.paper_mm), "scale": self.scale, "rotated": self.rotated,
                "offset_mm": list(self.offset_mm)}


def _transform(p: np.ndarray, size: tuple[float, float], rotated: bool, s: float,
               off: tuple[float, float]) -> np.ndarray:
    q = np.asarray(p, dtype=np.float64)
    if rotated:  # quarter turn clockwise on a y-down page: (x, y) -> (H - y, x)
        q = np.stack([size[1] - q[..., 1], q[..., 0]], axis=-1)
    return q * s + np.asarray(off)


def layout_drawing(
    drawing: Drawing,
    paper_mm: tuple[float, float],
    *,
    margin_mm: float = 10.0,
    fit: bool = False,
    rotate: str = "auto",
) -> tuple[Drawing, Layout]:
    """Place ``drawing`` on a page of ``paper_mm`` (width, height).

    Parameters
    ----------
    drawing : Drawing
        Strokes in canvas mm.
    paper_mm : pair of float
        The page, mm (see :func:`tspbot.units.parse_size`: ``a4``, ``a3-landscape``, ``300x200mm``).
    margin_mm : float
        Blank border on every side.
    fit : bool
        Scale the drawing (up or down) to fill the space inside the margins; otherwise it keeps its
        size and a drawing that does not fit is refused.
    rotate : {"auto", "no", "yes"}
        A quarter turn: when it fits better (the drawing's long side along the paper's), never, or
        always.

    Returns
    -------
    Drawing, Layout
        The page as a drawing (canvas = paper) and how it was placed.

    Raises
    ------
    ParameterError
        A margin that leaves no room, or a drawing too large for the page without ``fit``.
    """
    pw, ph = float(paper_mm[0]), float(paper_mm[1])
    m = float(margin_mm)
    if not (np.isfinite(m) and m >= 0):
        raise ParameterError(f"--margin must be a length >= 0, got {margin_mm!r}")
    aw, ah = pw - 2 * m, ph - 2 * m
    if aw <= 0 or ah <= 0:
        raise ParameterError(f"a margin of {m:g} mm leaves no room on a {pw:g} x {ph:g} mm page")
    if rotate not in ("auto", "no", "yes"):
        raise ParameterError(f"rotate must be auto, no or yes, got {rotate!r}")
    w, h = drawing.width_mm, drawing.height_mm

    def room(rot: bool) -> float:  # the largest scale that fits
        dw, dh = (h, w) if rot else (w, h)
        return min(aw / dw, ah / dh)

    rotated = rotate == "yes" or (rotate == "auto" and room(True) > room(False) * (1 + 1e-9))
    dw, dh = (h, w) if rotated else (w, h)
    best = room(rotated)
    if fit:
        s = best
    elif best < 1 - 1e-9:
        raise ParameterError(
            f"the drawing ({w:g} x {h:g} mm) does not fit a {pw:g} x {ph:g} mm page inside "
            f"{m:g} mm margins{' even turned' if rotate != 'no' else ''}; use --fit to scale it "
            f"to {best:.0%}, a larger --paper, or a smaller --margin"
        )
    else:
        s = 1.0
    off = ((pw - dw * s) / 2, (ph - dh * s) / 2)
    size = (w, h)
    layers = []
    for layer in drawing.layers:
        strokes = []
        for st in layer.strokes:
            bz = st.beziers
            strokes.append(Stroke(
                _transform(st.points, size, rotated, s, off),
                None if bz is None else _transform(bz, size, rotated, s, off),
                closed=st.closed,
            ))
        layers.append(Layer(layer.pen, strokes))
    lay = Layout((pw, ph), float(s), bool(rotated), (float(off[0]), float(off[1])))
    meta = dict(drawing.metadata, layout=lay.as_dict())
    return Drawing(pw, ph, layers, meta), lay


def check_travel(drawing: Drawing, travel_mm: tuple[float, float] | None, *, what: str) -> None:
    """Refuse a page larger than the machine's ``travel_mm`` (X, Y), naming ``what`` (the profile)."""
    if travel_mm is None:
        return
    tw, th = travel_mm
    if drawing.width_mm > tw + 1e-9 or drawing.height_mm > th + 1e-9:
        raise ParameterError(
            f"the page ({drawing.width_mm:g} x {drawing.height_mm:g} mm) is larger than the travel "
            f"of {what} ({tw:g} x {th:g} mm); use --paper with a page that fits, and --fit to "
            "scale the drawing onto it"
        )
