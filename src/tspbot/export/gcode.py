"""G-code for pen plotters, driven by TOML profiles.

A profile (see :class:`GcodeProfile`; shipped presets under ``tspbot/data/gcode/``, listed by
:func:`list_profiles`) says which firmware it is for, how the pen goes up and down (a Z move, a
servo command), how long to wait after it, the feeds and the machine's acceleration (for the time
estimate), the header and footer, and what to emit at a pen change or a fresh pen. Drawing
coordinates (mm, y down from the top-left) become machine coordinates with an optional y flip
(plotters have y up) and an origin offset. Every program opens with a comment block stating the
profile, firmware, pen lift, coordinate convention and estimated time; :func:`write_gcode` also
writes a resume index (the line where each stroke starts) that :func:`resume_position` reads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import __version__, fsutil
from tspbot.drawing import Drawing, Layer, Stroke
from tspbot.errors import ParameterError
from tspbot.geometry import pieces_per_segment, stroke_polyline
from tspbot.export._gcode_profile import GcodeProfile, list_profiles, load_profile
from tspbot.export._numfmt import compact, number
from tspbot.export.plotter_time import PlotTime, format_duration, plot_time, stroke_times
from tspbot.names import comment_text, slug
from tspbot.path.resume import parse_from, position_at_length, position_at_stroke, total_length
from tspbot.path.split import DrawPosition, pen_run_pieces, stroke_pieces

__all__ = [
    "GcodeProfile",
    "drawing_to_gcode",
    "list_profiles",
    "load_profile",
    "pen_limits",
    "render_template",
    "resume_position",
    "vertex_offsets",
    "write_gcode",
]


class _Fields(dict):  # type: ignore[type-arg]
    def __missing__(self, key: str) -> Any:
        raise ParameterError(f"G-code template field {{{key}}} is not defined; add it under [vars]")


def render_template(template: str, fields: dict[str, Any]) -> str:
    """Fill a profile template; raises :class:`ParameterError` naming an undefined field."""
    return template.format_map(_Fields(fields)) if template else ""


class _Lines:
    """Program text in chunks, counting lines (for the resume index)."""

    def __init__(self) -> None:
        self.chunks: list[str] = []
        self.n = 0  # lines so far

    def add(self, text: str) -> int:
        """Append ``text`` (no trailing newline); returns the number of its first line (from 1)."""
        if not text:
            return self.n + 1
        self.chunks.append(text)
        first = self.n + 1
        self.n += text.count("\n") + 1
        return first

    def text(self) -> str:
        return "\n".join(self.chunks) + "\n"


class _Writer:
    def __init__(self, drawing: Drawing, profile: GcodeProfile, n_pens: int) -> None:
        self.d, self.p = drawing, profile
        s = profile.scale
        ox, oy = profile.origin_mm
        self.fields: dict[str, Any] = dict(profile.vars)
        # Names go into the profile's comments: never as text that could end a comment or a line.
        self.fields.update(
            name=comment_text(profile.name),
            width_mm=number(drawing.width_mm),
            height_mm=number(drawing.height_mm),
            n_pens=n_pens,
            dwell_s=number(profile.dwell_s, 3),
            dwell_ms=round(float(profile.dwell_s) * 1e3),
            units_code="G21" if profile.units == "mm" else "G20",
            origin_x=number(ox * s, profile.decimals),
            origin_y=number(oy * s, profile.decimals),
        )
        self.fields["pen_up"] = render_template(profile.pen_up, self.fields)
        self.fields["pen_down"] = render_template(profile.pen_down, self.fields)
        dwell = render_template(profile.dwell, self.fields) if profile.dwell_s > 0 else ""
        self.up = self.fields["pen_up"] + ("\n" + dwell if dwell else "")
        self.down = self.fields["pen_down"] + ("\n" + dwell if dwell else "")
        self.fd = number(profile.feed_draw * s, 1)
        self.ft = number(profile.feed_travel * s, 1)
        self.fmt = f"%.{profile.decimals}f"
        self.out = _Lines()
        self.index: list[dict[str, Any]] = []

    def xy(self, p: np.ndarray) -> np.ndarray:
        """Drawing mm (N, 2) -> machine units (N, 2)."""
        q = np.array(p, dtype=np.float64, copy=True).reshape(-1, 2)
        if self.p.flip_y:
            q[:, 1] = self.d.height_mm - q[:, 1]
        q += self.p.origin_mm
        return np.round(q * self.p.scale, self.p.decimals) + 0.0

    def moves(self, code: str, q: np.ndarray) -> str:
        f = f"{code} X{self.fmt} Y{self.fmt}"
        return compact("\n".join([f] * len(q)) % tuple(q.ravel())) if len(q) else ""

    def travel(self, q0: np.ndarray) -> str:
        if self.p.travel_rapid:
            return self.moves("G0", q0[None])
        return self.moves("G1", q0[None]) + f" F{self.ft}"

    def draw_lines(self, q: np.ndarray) -> str:
        first = self.moves("G1", q[:1]) + f" F{self.fd}"
        return first + ("\n" + self.moves("G1", q[1:]) if len(q) > 1 else "")

    def draw_g5(self, stroke: Stroke) -> str:
        b = stroke.beziers
        assert b is not None
        m = self.xy(b.reshape(-1, 2)).reshape(-1, 4, 2)
        ij = m[:, 1] - m[:, 0]
        pq = m[:, 2] - m[:, 3]
        rows = np.column_stack([ij, pq, m[:, 3]])
        f = " ".join(f"{c}{self.fmt}" for c in "IJPQXY")
        text = compact("\n".join(["G5 " + f] * len(rows)) % tuple(rows.ravel()))
        text = text.replace("G5 I", f"G5 F{self.fd} I", 1)
        if stroke.closed and np.any(m[0, 0] != m[-1, 3]):
            text += "\n" + self.moves("G1", m[:1, 0])
        return text

    def stroke(self, s: Stroke, where: dict[str, Any]) -> None:
        use_g5 = self.p.curves == "g5" and s.beziers is not None and len(s.beziers) > 0
        if use_g5:
            start = self.xy(s.beziers[0, 0])  # type: ignore[index]
            body = self.draw_g5(s)
        else:
            pts = stroke_polyline(s, self.p.tolerance_mm)
            if len(pts) == 0:
                return
            q = self.xy(pts)
            start, body = q[0], (self.draw_lines(q[1:]) if len(q) > 1 else "")
        first = self.out.add(self.travel(start))
        self.out.add(self.down)
        draw = self.out.add(body) if body else self.out.n + 1
        self.out.add(self.up)
        self.index.append(dict(where, travel_line=first, draw_line=draw,
                               moves=body.count("\n") + 1 if body else 0))

    def pen_fields(self, layer: Layer, index: int) -> dict[str, Any]:
        return dict(
            self.fields,
            pen=comment_text(layer.pen.name),
            index=index,
            color=layer.pen.color,
            pen_width_mm=number(layer.pen.width_mm, 3),
        )

    def layer(self, li: int, layer: Layer, index: int, pen_change: bool,
              max_mm: float | None, origin: dict[str, Any] | None) -> None:
        f = self.pen_fields(layer, index)
        if pen_change:
            self.out.add(render_template(self.p.pen_change, f))
        if self.p.layer_start:
            self.out.add(render_template(self.p.layer_start, f))
        if max_mm is None:
            runs = [[(si, 0.0, s) for si, s in enumerate(layer.strokes)]]
        else:
            runs = pen_run_pieces(layer.strokes, max_mm)
        # positions in the drawing this one was resumed from (the one --from refers to)
        first_si = origin["stroke"] if origin else 0
        first_off = float(origin["offset_mm"]) if origin else 0.0
        scale = float(self.d.metadata.get("layout", {}).get("scale", 1.0))
        ink = 0.0
        for r, run in enumerate(runs, start=1):
            if r > 1:
                self.out.add(render_template(self.p.pen_refresh, dict(
                    f, run=r, runs=len(runs), ink_m=number(ink / 1000.0, 2))))
                ink = 0.0
            for si, off, s in run:
                off_src = off / scale + (first_off if si == 0 else 0.0)
                self.stroke(s, {"pen": layer.pen.name, "stroke": si + first_si,
                                "offset_mm": round(off_src, 6), "run": r, "page_stroke": si,
                                "page_offset_mm": round(off, 6)})
                ink += float(stroke_pieces(s)[0].sum())

    def document(self, layers: Sequence[tuple[int, int, Layer]], pen_changes: bool, *,
                 info: Sequence[str], max_mm: dict[str, float] | None,
                 first_prompt: bool = False) -> str:
        pen0 = layers[0][2].pen if layers else None
        first = dict(
            self.fields,
            pen=comment_text(pen0.name) if pen0 else "",
            index=layers[0][1] if layers else 1,
            color=pen0.color if pen0 else "",
            pen_width_mm=number(pen0.width_mm, 3) if pen0 else "",
        )
        for line in info:
            self.out.add("; " + line)
        self.out.add(render_template(self.p.header, first))
        resumed = self.d.metadata.get("resumed_from")
        for n, (li, index, layer) in enumerate(layers):
            lim = None if max_mm is None else max_mm.get(layer.pen.name)
            origin = resumed if resumed and resumed.get("pen") == layer.pen.name else None
            self.layer(li, layer, index, (pen_changes and n > 0) or (first_prompt and n == 0),
                       lim, origin)
        self.out.add(render_template(self.p.footer, first))
        return self.out.text()


def _info_lines(drawing: Drawing, prof: GcodeProfile, est: PlotTime | None,
                pens: Sequence[str]) -> list[str]:
    """The comment block every program starts with: what it is for and what it assumes (names go
    through :func:`comment_text`; the rest is written without comment-ending characters)."""
    lift = {"z": "Z axis", "servo": "servo"}[prof.lift]
    lines = [(f"tspbot {__version__}, profile {comment_text(prof.name)}, firmware {prof.firmware}, "
              f"pen lift by {lift}")]
    if prof.requires:
        lines.append("requires " + comment_text(prof.requires))
    ox, oy = prof.origin_mm
    corner = "bottom-left" if prof.flip_y else "top-left"
    lines.append(
        f"page {number(drawing.width_mm)} x {number(drawing.height_mm)} mm, machine X right and "
        f"Y {'up' if prof.flip_y else 'down'}, page {corner} corner at X{number(ox)} Y{number(oy)} "
        f"mm, units {prof.units}"
    )
    if "resumed_from" in drawing.metadata:
        r = drawing.metadata["resumed_from"]
        lines.append(f"resumed part-way: pen {comment_text(str(r['pen']))} from its stroke "
                     f"{r['stroke']}, {float(r['offset_mm']):.1f} mm into it")
    if est is not None:
        m = est.model
        lines.append(
            f"estimated time {format_duration(est.total_s)} with acceleration "
            f"{number(m['accel_mm_s2'][0])} mm/s2, junction deviation "
            f"{number(m['junction_deviation_mm'], 3)} mm, {m['planner_blocks']}-block look-ahead, "
            f"pen changes not counted. Length over feed says {format_duration(est.naive_s)}"
        )
        for p in est.pens:
            if p.pen in pens:
                lines.append(f"pen {comment_text(p.pen)}: {p.strokes} strokes, ink "
                             f"{p.draw_mm / 1000:.2f} m, travel {p.travel_mm / 1000:.2f} m, "
                             f"{format_duration(p.total_s)}")
    return lines


def pen_limits(drawing: Drawing, max_length_m: float | Mapping[str, float] | None
                ) -> dict[str, float] | None:
    """Per pen, the ink length (mm) a pen lasts, from metres: one value for all, or by pen name."""
    if max_length_m is None:
        return None
    if isinstance(max_length_m, Mapping):
        names = {layer.pen.name for layer in drawing.layers}
        unknown = sorted(set(max_length_m) - names)
        if unknown:
            raise ParameterError(f"pen length given for pen(s) {', '.join(unknown)} that the "
                                 f"drawing does not have ({', '.join(sorted(names))})")
        items = dict(max_length_m)
    else:
        items = {layer.pen.name: max_length_m for layer in drawing.layers}
    out = {}
    for name, v in items.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
            raise ParameterError(f"pen {name!r}: max_length_m must be a positive number of metres, "
                                 f"got {v!r}")
        out[name] = float(v) * 1000.0
    return out


def _chosen(drawing: Drawing, pens: Sequence[str] | None) -> list[tuple[int, int, Layer]]:
    chosen = [(li, li + 1, layer) for li, layer in enumerate(drawing.layers)
              if pens is None or layer.pen.name in pens]
    if pens is not None:
        missing = set(pens) - {layer.pen.name for _, _, layer in chosen}
        if missing:
            raise ParameterError(
                f"no pen(s) {', '.join(sorted(missing))} in the drawing; it has "
                f"{', '.join(layer.pen.name for layer in drawing.layers)}"
            )
    return chosen


def _program(drawing: Drawing, prof: GcodeProfile, pens: Sequence[str] | None, pen_changes: bool,
             max_mm: dict[str, float] | None, est: PlotTime) -> tuple[str, list[dict[str, Any]]]:
    """The program of ``pens`` and its resume index; ``est`` is the whole drawing's estimate."""
    chosen = _chosen(drawing, pens)
    names = [layer.pen.name for _, _, layer in chosen]
    info = _info_lines(drawing, prof, est.subset(names), names)
    w = _Writer(drawing, prof, len(chosen))
    resumed = "resumed_from" in drawing.metadata
    text = w.document(chosen, pen_changes, info=info, max_mm=max_mm, first_prompt=resumed)
    return text, w.index


def drawing_to_gcode(
    drawing: Drawing,
    *,
    profile: str | Path | GcodeProfile = "generic-z",
    pens: Sequence[str] | None = None,
    pen_changes: bool = True,
    max_length_m: float | Mapping[str, float] | None = None,
) -> str:
    """G-code that draws ``drawing`` (or only its ``pens``) with one plotter profile.

    Parameters
    ----------
    drawing : Drawing
        Strokes in canvas mm (x right, y down from the top-left corner). The machine gets X right
        and, with the profile's ``flip_y``, Y up from the bottom-left corner, shifted by
        ``origin_mm``.
    profile : str, Path or GcodeProfile
        A shipped profile name (:func:`list_profiles`), a ``.toml`` path, or a profile.
    pens : sequence of str, optional
        Names of the pens to include, in drawing order (default all).
    pen_changes : bool
        Emit the profile's ``pen_change`` hook before every layer after the first (and before the
        first of a drawing resumed part-way, so that the right pen is fitted).
    max_length_m : float or mapping, optional
        Metres of ink a pen lasts (one value, or by pen name): each pen's path is cut into runs no
        longer than that, at the least visible place (:func:`tspbot.path.split.pen_runs`), with
        the profile's ``pen_refresh`` pause between runs.

    Returns
    -------
    str
        The program. It opens with a comment block (profile, firmware, pen lift, coordinate
        convention, estimated time per pen and in total); one stroke is travel, pen down (+ dwell),
        draw moves, pen up (+ dwell).
    """
    prof = load_profile(profile)
    return _program(drawing, prof, pens, pen_changes, pen_limits(drawing, max_length_m),
                    plot_time(drawing, prof))[0]


def write_gcode(
    drawing: Drawing,
    out_dir: str | Path,
    *,
    profile: str | Path | GcodeProfile = "generic-z",
    single_file: bool = False,
    stem: str = "drawing",
    max_length_m: float | Mapping[str, float] | None = None,
    index_extra: Mapping[str, Any] | None = None,
) -> list[Path]:
    """Write G-code files into ``out_dir`` (atomically, one by one), and their resume index.

    Parameters
    ----------
    drawing : Drawing
        Strokes in canvas mm.
    out_dir : path
        Created if missing.
    profile : str, Path or GcodeProfile
        Plotter profile (see :func:`drawing_to_gcode`).
    single_file : bool
        One ``<stem>.gcode`` with the pen-change hook between layers, instead of one file per pen
        (``<stem>-01-<pen>.gcode``, ...).
    stem : str
        File name stem.
    max_length_m : float or mapping, optional
        Pen wear (see :func:`drawing_to_gcode`).
    index_extra : mapping, optional
        Stored in the index as ``options`` (how the drawing was laid out, for resuming).

    Returns
    -------
    list of Path
        The files written, in drawing order; the index ``<stem>.resume.json`` last (for each file,
        the line where every stroke's travel and drawing start and the run of the pen it belongs
        to, so that a plot that stopped at a line can be resumed there: ``tspbot export gcode
        --from FILE:LINE``; and the time estimate, :meth:`PlotTime.as_dict`).
    """
    out_dir = Path(out_dir)
    if not drawing.layers:
        raise ParameterError("the drawing has no layers: nothing to write as G-code")
    prof = load_profile(profile)
    limits = pen_limits(drawing, max_length_m)
    est = plot_time(drawing, prof)
    base = slug(stem, "drawing")
    if single_file:
        jobs = [(f"{base}.gcode", None, True)]
    else:
        jobs = [(f"{base}-{i:02d}-{slug(layer.pen.name, 'pen')}.gcode", [layer.pen.name], False)
                for i, layer in enumerate(drawing.layers, start=1)]
    paths, files = [], {}
    for name, pens, changes in jobs:
        text, index = _program(drawing, prof, pens, changes, limits, est)
        paths.append(fsutil.write_text(out_dir / name, text))
        files[name] = index
    index_doc = {
        "tspbot_version": __version__,
        "profile": prof.name,
        "tolerance_mm": prof.tolerance_mm,
        "curves": prof.curves,
        "resumed_from": drawing.metadata.get("resumed_from"),
        "max_length_m": None if limits is None else {k: v / 1000 for k, v in limits.items()},
        "options": dict(index_extra or {}),
        "estimate": est.as_dict(),
        "files": files,
    }
    paths.append(fsutil.write_json(out_dir / f"{base}.resume.json", index_doc))
    return paths


# --- resuming part-way ---------------------------------------------------------------------------
def vertex_offsets(stroke: Stroke, tolerance_mm: float) -> np.ndarray:
    """For each vertex of what the G-code draws for ``stroke`` (:func:`stroke_polyline` at
    ``tolerance_mm``), its length along the stroke in the measure of
    :func:`~tspbot.path.split.cut_stroke`, so that a vertex maps to the exact place to cut."""
    lengths, geom = stroke_pieces(stroke)
    csum = np.concatenate([[0.0], np.cumsum(lengths)])
    if geom.ndim != 3:
        return csum
    bz = stroke.beziers
    assert bz is not None
    n = pieces_per_segment(bz, tolerance_mm)
    parts = [csum[i] + lengths[i] * np.arange(n[i]) / n[i] for i in range(len(bz))]
    tail = [csum[len(bz)]]
    if len(geom) > len(bz):  # the closing edge of a closed stroke
        tail.append(csum[-1])
    return np.concatenate([*parts, np.asarray(tail)])


def resume_position(drawing: Drawing, spec: str, *, profile: str | Path | GcodeProfile = "generic-z",
                    page: Drawing | None = None, index: Mapping[str, Any] | None = None,
                    ) -> DrawPosition:
    """Where ``--from spec`` points in ``drawing`` (the art directory's, not laid out).

    ``spec`` (see :func:`tspbot.path.resume.parse_from`): a stroke index, a share of the pen-down
    length, a time into the job (all pens in order, by the plotter time model of ``profile`` on
    ``page``, the drawing as laid out for the machine), or ``FILE:LINE`` of a G-code file written
    by :func:`write_gcode` with its ``index`` (the parsed ``.resume.json``): the plot resumes at
    the start of that line's move, so the move that was cut short is drawn again whole.
    """
    page = drawing if page is None else page
    scale = float(page.metadata.get("layout", {}).get("scale", 1.0))
    if index is not None:
        return _position_at_line(drawing, page, spec, index, scale)
    fs = parse_from(spec)
    if fs.kind == "stroke":
        return position_at_stroke(drawing, int(fs.value))
    if fs.kind == "share":
        return position_at_length(drawing, fs.value * total_length(drawing))
    if fs.kind == "line":
        raise ParameterError(f"--from {spec}: give the G-code file with the line, e.g. "
                             "--from out/drawing-01-cyan.gcode:5120")
    prof = load_profile(profile)
    times = stroke_times(page, prof)
    for li, rows in enumerate(times):
        for si, (_t0, vt) in enumerate(rows):
            if len(vt) and fs.value < vt[-1]:
                s = page.layers[li].strokes[si]
                v = max(0, int(np.searchsorted(vt, fs.value, side="right")) - 1)
                off = float(vertex_offsets(s, prof.tolerance_mm)[v])
                return DrawPosition(li, si, off / scale)
    raise ParameterError(f"--from {spec}: the job takes {format_duration(_times_end(times))} by "
                         "the time model; give an earlier time")


def _times_end(times: list[list[tuple[float, np.ndarray]]]) -> float:
    """The last vertex time of :func:`~tspbot.export.plotter_time.stroke_times`' result."""
    ends = [float(vt[-1]) for rows in times for _t0, vt in rows if len(vt)]
    return max(ends) if ends else 0.0


def _position_at_line(drawing: Drawing, page: Drawing, spec: str, index: Mapping[str, Any],
                      scale: float) -> DrawPosition:
    name, sep, line_s = str(spec).rpartition(":")
    if not sep or not line_s.strip().isdigit():
        raise ParameterError(f"--from {spec!r}: give FILE:LINE, e.g. drawing-01-cyan.gcode:5120")
    line = int(line_s)
    files = index.get("files", {})
    entries = files.get(Path(name).name)
    if entries is None:
        raise ParameterError(f"--from {spec}: {Path(name).name} is not in the resume index; it has "
                             f"{', '.join(files) or 'no files'}")
    started = [e for e in entries if e["travel_line"] <= line]
    if not started:
        return _pen_position(drawing, entries[0]["pen"], entries[0]["stroke"],
                             entries[0]["offset_mm"]) if entries else position_at_stroke(drawing, 0)
    e = started[-1]
    pos = _pen_position(drawing, e["pen"], e["stroke"], e["offset_mm"])
    v = line - e["draw_line"]  # draw move v starts at vertex v
    if v <= 0 or e["moves"] == 0:
        return pos
    v = min(v, e["moves"])
    if v >= e["moves"]:  # past its last move: the next stroke
        later = entries[entries.index(e) + 1:]
        if later:
            return _pen_position(drawing, later[0]["pen"], later[0]["stroke"], later[0]["offset_mm"])
        layer = drawing.layers[pos.layer]
        return DrawPosition(pos.layer, len(layer.strokes), 0.0)
    from tspbot.path.split import cut_stroke

    li = [layer.pen.name for layer in page.layers].index(e["pen"])
    page_stroke = page.layers[li].strokes[pos.stroke]
    _, tail = cut_stroke(page_stroke, pos.offset_mm * scale)
    assert tail is not None
    tol = float(index.get("tolerance_mm", 0.02))
    if index.get("curves") == "g5" and tail.beziers is not None:
        off = float(np.concatenate([[0.0], np.cumsum(stroke_pieces(tail)[0])])[v])
    else:
        off = float(vertex_offsets(tail, tol)[v])
    return DrawPosition(pos.layer, pos.stroke, pos.offset_mm + off / scale)


def _pen_position(drawing: Drawing, pen: str, stroke: int, offset_mm: float) -> DrawPosition:
    names = [layer.pen.name for layer in drawing.layers]
    if pen not in names:
        raise ParameterError(f"the resume index names pen {pen!r}, which this drawing does not have; "
                             "resume with the art directory the G-code was written from")
    return DrawPosition(names.index(pen), int(stroke), float(offset_mm))
