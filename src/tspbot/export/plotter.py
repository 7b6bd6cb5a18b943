"""One place that turns an art directory's drawing into what a plotter gets: the page layout, the
machine's travel, pen wear and resuming part-way, shared by the SVG and G-code exports (and the
CLI and web app on top of them)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tspbot.drawing import Drawing
from tspbot.errors import InputError, ParameterError
from tspbot.export._gcode_profile import GcodeProfile, load_profile
from tspbot.export.gcode import resume_position
from tspbot.export.layout import Layout, check_travel, layout_drawing
from tspbot.path.split import DrawPosition, drawing_from

__all__ = ["PlotterJob", "pen_lengths", "plotter_job", "read_resume_index"]


@dataclass
class PlotterJob:
    """What to write: ``page`` (the drawing laid out, and cut where it resumes), how it was laid
    out, where it resumes (``None``: from the start) and the export options for the resume index."""

    page: Drawing
    layout: Layout | None
    resumed_at: DrawPosition | None
    options: dict[str, Any] = field(default_factory=dict)


def pen_lengths(drawing: Drawing, global_m: float | None) -> dict[str, float] | None:
    """Metres of ink per pen: the palette's ``max_length_m`` (kept in the drawing's metadata), and
    ``global_m`` for every pen that has none. ``None`` when no pen has a limit."""
    per_pen = dict(drawing.metadata.get("pen_max_length_m") or {})
    out = {}
    for layer in drawing.layers:
        v = per_pen.get(layer.pen.name, global_m)
        if v is not None:
            out[layer.pen.name] = float(v)
    return out or None


def read_resume_index(spec: str) -> dict[str, Any]:
    """The ``.resume.json`` beside the G-code file of ``FILE:LINE``."""
    import json

    name, sep, _ = str(spec).rpartition(":")
    path = Path(name)
    if not sep or path.suffix.lower() not in (".gcode", ".nc", ".ngc"):
        raise ParameterError(f"--from {spec!r}: give FILE:LINE of a G-code file tspbot wrote")
    cands = sorted(path.parent.glob("*.resume.json"))
    for c in cands:
        try:
            doc = json.loads(c.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"resume index {c} cannot be read ({exc}); export again without "
                             "--from FILE:LINE and resume from a stroke or share") from None
        if path.name in doc.get("files", {}):
            return doc
    raise InputError(f"no resume index (*.resume.json) beside {path} lists {path.name}; resume "
                     "from a stroke (--from 120), a share (--from 40%) or a time (--from 12:30)")


def plotter_job(
    drawing: Drawing,
    *,
    paper_mm: tuple[float, float] | None = None,
    margin_mm: float = 10.0,
    fit: bool = False,
    rotate: str = "auto",
    profile: str | Path | GcodeProfile | None = None,
    start: str | None = None,
) -> PlotterJob:
    """Lay ``drawing`` out for a plotter and cut it where a plot resumes.

    Parameters
    ----------
    drawing : Drawing
        The art directory's drawing (canvas mm).
    paper_mm : pair of float, optional
        The page; without it the page is the drawing's canvas (or, with ``fit`` and a profile that
        states its travel, the travel).
    margin_mm, fit, rotate
        See :func:`~tspbot.export.layout.layout_drawing`.
    profile : G-code profile, optional
        Its ``travel_mm`` bounds the page, and its time model resolves a ``start`` given as a time.
    start : str, optional
        ``--from``: a stroke, share, time or ``FILE:LINE`` (:func:`~tspbot.export.gcode.resume_position`);
        with ``FILE:LINE`` the layout options are those the file was written with.

    Raises
    ------
    ParameterError
        A page that does not fit the machine, or a drawing that does not fit the page.
    """
    prof = None if profile is None else load_profile(profile)
    index = None
    if start is not None and ":" in start and Path(start.rpartition(":")[0]).suffix:
        index = read_resume_index(start)
        opts = index.get("options") or {}
        paper_mm = tuple(opts["paper_mm"]) if opts.get("paper_mm") else None  # type: ignore[assignment]
        margin_mm = float(opts.get("margin_mm", margin_mm))
        fit = bool(opts.get("fit", fit))
        rotate = str(opts.get("rotate", rotate))
    travel = None if prof is None else prof.travel_mm
    if paper_mm is None and fit and travel is not None:
        paper_mm = travel
    options: dict[str, Any] = {"paper_mm": None if paper_mm is None else list(paper_mm),
                               "margin_mm": margin_mm, "fit": fit, "rotate": rotate}
    if paper_mm is not None:
        page, lay = layout_drawing(drawing, paper_mm, margin_mm=margin_mm, fit=fit, rotate=rotate)
    else:
        page, lay = drawing, None
    if prof is not None:
        check_travel(page, travel, what=f"profile {prof.name}")
    pos = None
    if start is not None:
        pos = resume_position(drawing, start, profile=prof or "generic-z", page=page, index=index)
        rest = drawing_from(drawing, pos)
        if not any(layer.strokes for layer in rest.layers):
            raise ParameterError(f"--from {start} is at the end of the drawing: nothing is left to draw")
        page = layout_drawing(rest, paper_mm, margin_mm=margin_mm, fit=fit, rotate=rotate)[0] \
            if paper_mm is not None else rest
    return PlotterJob(page, lay, pos, options)
