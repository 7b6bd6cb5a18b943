"""The run report: one HTML page that answers what a run made, how long it takes and whether it is safe.

In order: the Table I figures (canvas size, points, stippling, TSP and drawing times, with units) beside
the paper's; a table per pen (points, tour, drawn and ink lengths, drawing time); the checks (validator,
collision gate, simulated replay, colour fidelity); the figures in pipeline order with captions; every
output file with its size; the run's parameters; and ``report.json`` in full, pretty-printed.

Images that are files are referenced by relative path (a plan's report shows its art folder's pictures
without copying them); images given as arrays or bytes are embedded as base64 PNG. No network.
Numbers taken from ``report.json`` carry ``data-key`` (the dotted key) and ``data-value`` (the raw
value) so that scripts and tests can check them against the file.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError

__all__ = [
    "PAPER_TABLE_I",
    "STAGE_ORDER",
    "report_from_dir",
    "report_html",
    "run_name",
    "table_i",
    "write_report_html",
]

# file-name keywords in pipeline order: images in a run directory are sorted by the first that matches
STAGE_ORDER = (
    "input",
    "channel",
    "stipple",
    "tour",
    "smooth",
    "path",
    "preview",
    "pens",
    "tone",
    "reach",
    "canvas",
    "timeline",
    "joints",
    "sim",
)

CAPTIONS = {
    "input": "Input image, as the stippler saw it",
    "channels": "Colour separation: one channel per pen, tinted in its colour",
    "stipples": "Stipple points of every pen",
    "tours": "TSP tours of every pen",
    "preview": "Preview: the smoothed paths as ink on paper",
    "pens": "Points and line lengths per pen",
    "tone": "Tone curve: drawn darkness against the input's",
    "reach": "Reachability of the canvas plane and the chosen canvas",
    "timeline": "What each arm does over time (stages, pens)",
    "joints": "Joint speed and acceleration against their limits",
    "sim": "Simulated drawing: the trajectories replayed through forward kinematics, seen from the pen's side",
}

#: Table I rows: label, the report key, the unit.
_TABLE_I = (
    ("Canvas size", "canvas_mm", "mm"),
    ("Stippled points", "totals.points", ""),
    ("Stippling time", "totals.stipple_s", "s"),
    ("TSP solving time", "totals.tsp_s", "s"),
    ("Drawing time", "totals.drawing_min", "min"),
    ("Plotting time (pen plotter)", "totals.plotter_min", "min"),
)

#: The paper's Table I: drawing, points, stippling s, TSP s, drawing min (its drawings, an Intel i7).
PAPER_TABLE_I = (
    ("Starry Night", 81_591, 32, 6, 124),
    ("Heart", 21_664, 2, 4, 61),
    ("Violet", 95_155, 35, 17, 585),
    ("EWU", 154_475, 32, 43, 662),
)


def _lookup(report: Mapping[str, Any], dotted: str) -> Any:
    cur: Any = report
    for part in dotted.split("."):
        if isinstance(cur, list) and part.isdigit() and int(part) < len(cur):
            cur = cur[int(part)]
        elif isinstance(cur, Mapping) and part in cur:
            cur = cur[part]
        else:
            return None
    return cur


def _fmt(v: Any) -> str:
    """A value as text (escaped): thousands separators, 3 significant digits under 1000."""
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not np.isfinite(f):
            return escape(str(f))
        return f"{f:,.3g}" if abs(f) < 1000 else f"{f:,.0f}"
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
        return f"{_fmt(v[0])} × {_fmt(v[1])}"
    if isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
        return ", ".join(_fmt(x) for x in v)
    return escape(str(v))


def table_i(report: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The Table I rows found in ``report`` (the pipeline's ``report.json``) as (label, value with unit).

    The canvas is its physical size, ``w × h mm`` (the last two of ``canvas_mm``).
    """
    rows = []
    for label, key, unit, v in _table_i_values(report):
        if key == "canvas_mm" and isinstance(v, (list, tuple)) and len(v) >= 2:
            v = list(v)[-2:]
        rows.append((label, f"{_fmt(v)} {unit}".strip()))
    return rows


def _table_i_values(report: Mapping[str, Any]) -> list[tuple[str, str, str, Any]]:
    """(label, key, unit, value) of each Table I row that ``report`` has a plain value for."""
    out = []
    for label, key, unit in _TABLE_I:
        v = _lookup(report, key)
        if v is not None and not isinstance(v, Mapping):
            out.append((label, key, unit, v))
    return out


def _td(report: Mapping[str, Any], key: str, unit: str = "", scale: float = 1.0) -> str:
    """A table cell of a report value with its key and raw value for scripts."""
    v = _lookup(report, key)
    if v is None:
        return "<td>–</td>"
    if isinstance(v, (int, float)) and not isinstance(v, bool) and scale != 1.0:
        shown = _fmt(float(v) * scale)
    else:
        shown = _fmt(v)
    raw = escape(json.dumps(v), quote=True)
    txt = f"{shown} {unit}".strip()
    sc = f' data-scale="{scale:g}"' if scale != 1.0 else ""
    return f'<td data-key="{escape(key, quote=True)}" data-value="{raw}"{sc}>{txt}</td>'


def _png_b64(image: Any) -> str:
    from PIL import Image

    if isinstance(image, (bytes, bytearray)):
        data = bytes(image)
        if not data.startswith(b"\x89PNG"):
            buf = io.BytesIO()
            Image.open(io.BytesIO(data)).save(buf, format="PNG")
            data = buf.getvalue()
    elif isinstance(image, (str, Path)):
        p = Path(image)
        try:
            raw = p.read_bytes()
        except OSError as exc:
            raise InputError(f"cannot read report image {p}: {exc}") from None
        return _png_b64(raw)
    else:
        a = np.asarray(image)
        if a.dtype != np.uint8:
            a = np.clip(np.rint(np.asarray(a, dtype=np.float64) * 255), 0, 255).astype(np.uint8)
        buf = io.BytesIO()
        Image.fromarray(a).save(buf, format="PNG")
        data = buf.getvalue()
    return base64.b64encode(data).decode("ascii")


def _size(n: int) -> str:
    for unit, f in (("GB", 2**30), ("MB", 2**20), ("kB", 2**10)):
        if n >= f:
            return f"{n / f:.1f} {unit}"
    return f"{n} B"


_CSS = """body{font:15px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1150px;color:#222;padding:0 1em}
h1{font-size:1.6em;margin-bottom:.1em}.sub{color:#555;margin-top:0}
h2{font-size:1.2em;margin-top:1.8em;border-bottom:1px solid #ddd}
.grid{display:flex;flex-wrap:wrap;gap:16px}figure{margin:0;flex:1 1 340px;max-width:540px}
figure img{width:100%;border:1px solid #ccc;background:#fff}
figcaption{font-size:.9em;color:#444}figcaption code{color:#777}
table{border-collapse:collapse;margin:.4em 0}
td,th{border:1px solid #ddd;padding:3px 9px;text-align:left;font-size:.92em;vertical-align:top}
th{background:#f3f3f3}td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}
.pair{display:flex;flex-wrap:wrap;gap:28px;align-items:flex-start}
.sw{display:inline-block;width:.9em;height:.9em;border:1px solid #0004;border-radius:50%;
vertical-align:-1px;margin-right:5px}
.ok{color:#2e7d32;font-weight:600}.bad{color:#c62828;font-weight:600}
details{margin-top:1em}pre{background:#f7f7f7;padding:1em;overflow:auto;font-size:12px;max-height:40em}
.links a{margin-right:1.2em}"""


def _section_table_i(report: Mapping[str, Any]) -> list[str]:
    rows = []
    for label, key, unit, v in _table_i_values(report):
        if key == "canvas_mm" and isinstance(v, (list, tuple)) and len(v) >= 2:
            w, h = list(v)[-2:]  # [x, y, w, h] of a placed canvas: its size
            raw = escape(json.dumps(v), quote=True)
            cell = (
                f'<td class="n" data-key="{key}" data-value="{raw}">{_fmt(w)} × {_fmt(h)} mm</td>'
            )
        else:
            cell = _td(report, key, unit).replace("<td ", '<td class="n" ', 1)
        rows.append(f"<tr><th>{label}</th>{cell}</tr>")
    if not rows:
        return []
    paper = [
        (
            "<table><tr><th>drawing</th><th class=n>points</th><th class=n>stippling s</th>"
            "<th class=n>TSP s</th><th class=n>drawing min</th></tr>"
        )
    ]
    for name, pts, st, tsp, dmin in PAPER_TABLE_I:
        paper.append(
            f"<tr><td>{name}</td><td class=n>{pts:,}</td><td class=n>{st}</td>"
            f"<td class=n>{tsp}</td><td class=n>{dmin}</td></tr>"
        )
    paper.append("</table>")
    return [
        "<h2>Table I figures</h2><div class=pair><div><b>This run</b><table>",
        *rows,
        "</table><small>times are sums over the pens, as in the paper</small></div>",
        "<div><b>The paper's Table I</b> (its drawings, an Intel i7)",
        *paper,
        "</div></div>",
    ]


def _section_pens(report: Mapping[str, Any]) -> list[str]:
    layers = [la for la in report.get("layers") or [] if isinstance(la, Mapping) and la.get("pen")]
    if not layers:
        return []
    per_pen_sim = (
        _lookup(report, "plan.simulation.deviation.per_pen")
        or _lookup(report, "simulation.deviation.per_pen")
        or {}
    )
    cols = [
        ("points", "points", "", 1.0),
        ("points_after_simplify", "after simplify", "", 1.0),
        ("tour_length_mm", "tour length", "m", 1e-3),
        ("drawn_length_mm", "ink length (drawn curve)", "m", 1e-3),
        ("stipple_s", "stippling", "s", 1.0),
        ("tsp_s", "TSP", "s", 1.0),
        ("drawing_min", "robot drawing time", "min", 1.0),
    ]
    cols = [c for c in cols if any(c[0] in la for la in layers)]
    # the pen plotter's estimate (report "plotter", by pen name)
    plotter = {
        str(p.get("pen")): j
        for j, p in enumerate(_lookup(report, "plotter.pens") or [])
        if isinstance(p, Mapping)
    }
    pcols = [("plotter_min", "plotting time", "min"), ("travel_m", "plotter travel", "m")]
    pcols = pcols if plotter else []
    head = "".join(f"<th class=n>{escape(t)}{f' ({u})' if u else ''}</th>" for _, t, u, _ in cols)
    head += "".join(f"<th class=n>{escape(t)} ({u})</th>" for _, t, u in pcols)
    sim = (
        "<th class=n>replay coverage</th><th class=n>max deviation (mm)</th>" if per_pen_sim else ""
    )
    out = [f"<h2>Pens</h2><table><tr><th>pen</th>{head}{sim}</tr>"]
    for i, la in enumerate(report.get("layers") or []):
        if not (isinstance(la, Mapping) and la.get("pen")):
            continue
        colour = str(la.get("color") or "")
        colour = colour if re.fullmatch(r"#[0-9a-fA-F]{3,8}", colour) else "#888888"
        cells = "".join(
            _td(report, f"layers.{i}.{k}", "", s).replace("<td ", '<td class="n" ', 1)
            for k, _, _, s in cols
        )
        j = plotter.get(str(la["pen"]))
        for k, _, _ in pcols:
            key = f"plotter.pens.{j}.{k}"
            cells += (
                _td(report, key).replace("<td ", '<td class="n" ', 1)
                if j is not None
                else "<td>–</td>"
            )
        extra = ""
        if per_pen_sim:
            e = per_pen_sim.get(la["pen"]) or {}
            cov = e.get("coverage")
            extra = (
                f"<td class=n>{_fmt(100 * cov) + ' %' if isinstance(cov, (int, float)) else '–'}</td>"
                f"<td class=n>{_fmt(e.get('max_deviation_mm'))}</td>"
            )
        out.append(
            f'<tr><td><span class=sw style="background:{colour}"></span>'
            f"{escape(str(la['pen']))}</td>{cells}{extra}</tr>"
        )
    tot = report.get("totals") or {}
    if tot:
        cells = []
        for k, _, _, s in cols:
            key = "totals." + ("layers_min" if k == "drawing_min" and "layers_min" in tot else k)
            if _lookup(report, key) is not None:
                cells.append(_td(report, key, "", s).replace("<td ", '<td class="n" ', 1))
            else:  # a sum the report does not hold
                vals = [la.get(k) for la in layers if isinstance(la.get(k), (int, float))]
                cells.append(f"<td class=n>{_fmt(sum(vals) * s)}</td>" if vals else "<td></td>")
        if pcols:
            cells.append(_td(report, "plotter.plotter_min").replace("<td ", '<td class="n" ', 1))
            cells += ["<td></td>"] * (len(pcols) - 1)
        out.append(
            f"<tr><th>all pens</th>{''.join(cells)}{'<td></td><td></td>' if sim else ''}</tr>"
        )
    out.append("</table>")
    if plotter:
        out.append(
            f"<small>plotting time: a pen plotter ({escape(str(_lookup(report, 'plotter.profile')))}"
            " profile, its acceleration model); robot drawing time: the timed robot plan</small><br>"
        )
    lost = _lookup(report, "tone.length_lost_share_max")
    if lost is not None:
        out.append(
            f"<small>the smoothing shortens a tour by at most {_fmt(100 * float(lost))} % "
            "(ink length against tour length)</small>"
        )
    return out


def _ok(v: Any) -> str:
    return '<span class="ok">passed</span>' if v else '<span class="bad">FAILED</span>'


def _section_checks(report: Mapping[str, Any]) -> list[str]:
    plan = report.get("plan") if isinstance(report.get("plan"), Mapping) else report
    out: list[str] = []
    val = plan.get("validation") if isinstance(plan, Mapping) else None
    pre = "plan." if plan is not report else ""
    if isinstance(val, Mapping):
        out.append(
            f"<h3>Validator: {_ok(val.get('ok'))}</h3><table><tr><th>arm</th>"
            "<th class=n>peak joint speed (% of the plan's limit)</th>"
            "<th class=n>peak joint acceleration (% of the plan's limit)</th>"
            "<th class=n>position margin (rad)</th><th class=n>max tip deviation (mm)</th></tr>"
        )
        for arm, info in (val.get("arms") or {}).items():
            if not isinstance(info, Mapping):
                continue
            k = f"{pre}validation.arms.{arm}."
            out.append(
                f"<tr><td>{escape(arm)}</td>"
                + _td(report, k + "max_velocity_ratio", "%", 100).replace("<td ", "<td class=n ", 1)
                + _td(report, k + "max_accel_ratio", "%", 100).replace("<td ", "<td class=n ", 1)
                + _td(report, k + "position_margin_rad").replace("<td ", "<td class=n ", 1)
                + _td(report, k + "max_deviation_mm").replace("<td ", "<td class=n ", 1)
                + "</tr>"
            )
        out.append("</table>")
        coll = val.get("collision")
        if isinstance(coll, Mapping):
            out.append(
                f"<h3>Collision gate: {_ok(coll.get('ok'))}</h3><p>safety margin "
                f"{_fmt(coll.get('margin_mm'))} mm, {_fmt(coll.get('samples'))} samples every "
                f"{_fmt(1000 * float(coll.get('dt_s') or 0))} ms per arm, "
                f"{_fmt(coll.get('n_violations', 0))} stretch(es) below the margin</p>"
                "<table><tr><th>pairs</th><th class=n>closest (mm)</th><th class=n>at (s)</th>"
                "<th>between</th></tr>"
            )
            for cls, c in (coll.get("classes") or {}).items():
                if isinstance(c, Mapping):
                    bodies = " – ".join(map(str, c.get("bodies") or []))
                    out.append(
                        f"<tr><td>{escape(cls)}</td>"
                        + _td(report, f"{pre}validation.collision.classes.{cls}.min_mm").replace(
                            "<td ", "<td class=n ", 1
                        )
                        + f"<td class=n>{_fmt(c.get('t'))}</td><td>{escape(bodies)}</td></tr>"
                    )
                else:
                    out.append(f"<tr><td>{escape(cls)}</td><td colspan=3>no such pairs</td></tr>")
            out.append("</table>")
            for v in coll.get("violations") or []:
                out.append(f"<p class=bad>{escape(str(v))}</p>")
    sim = plan.get("simulation") if isinstance(plan, Mapping) else None
    if isinstance(sim, Mapping) and isinstance(sim.get("deviation"), Mapping):
        k = f"{pre}simulation.deviation."
        out.append(
            "<h3>Simulated replay</h3><table>"
            f"<tr><th>drawing covered by the replayed ink</th>{_td(report, k + 'coverage', '%', 100)}</tr>"
            f"<tr><th>largest ink deviation from the drawing</th>{_td(report, k + 'max_deviation_mm', 'mm')}</tr>"
            f"<tr><th>99th percentile deviation</th>{_td(report, k + 'p99_deviation_mm', 'mm')}</tr>"
            f"<tr><th>largest gap in the ink</th>{_td(report, k + 'max_missing_mm', 'mm')}</tr></table>"
        )
    fid = report.get("color_fidelity")
    if isinstance(fid, Mapping) and isinstance(fid.get("drawing"), Mapping):
        out.append(
            "<h3>Colour fidelity of the drawing against the input</h3><table>"
            f"<tr><th>mean ΔE00</th>{_td(report, 'color_fidelity.drawing.delta_e_mean')}</tr>"
            f"<tr><th>95th percentile ΔE00</th>{_td(report, 'color_fidelity.drawing.delta_e_p95')}</tr>"
            f"<tr><th>SSIM (grey)</th>{_td(report, 'color_fidelity.drawing.ssim_grey')}</tr>"
            f"<tr><th>mean darkness, drawing / input</th><td>"
            f"{_fmt(fid['drawing'].get('darkness_mean'))} / "
            f"{_fmt(fid['drawing'].get('darkness_mean_reference'))}</td></tr></table>"
        )
    return ["<h2>Checks</h2>", *out] if out else []


def _section_parameters(report: Mapping[str, Any]) -> list[str]:
    rows = []
    params = report.get("parameters")
    if isinstance(params, Mapping):
        rows += [(f"art: {k}", v) for k, v in params.items()]
    plan = report.get("plan") if isinstance(report.get("plan"), Mapping) else None
    src = plan if plan is not None else report
    for k in ("cell", "mode", "speed_scale"):
        if k in src and not isinstance(src[k], Mapping):
            rows.append((f"plan: {k}", src[k]))
    inp = report.get("input")
    if isinstance(inp, Mapping):
        rows += [(f"input: {k}", v) for k, v in inp.items()]
    if not rows:
        return []
    return [
        "<h2>Parameters</h2><table>",
        *[f"<tr><th>{escape(str(k))}</th><td>{_fmt(v)}</td></tr>" for k, v in rows],
        "</table>",
    ]


def _section_outputs(files: Sequence[tuple[str, int]]) -> list[str]:
    if not files:
        return []
    out = ["<h2>Outputs</h2><table><tr><th>file</th><th class=n>size</th></tr>"]
    by_dir: dict[str, list[tuple[str, int]]] = {}
    for rel, n in files:
        top = rel.split("/", 1)[0] if "/" in rel else ""
        by_dir.setdefault(top, []).append((rel, n))
    for top, items in by_dir.items():
        if top and len(items) > 6:
            total = sum(n for _, n in items)
            inner = "".join(
                f'<a href="{escape(r, quote=True)}">{escape(r)}</a> ({_size(n)})<br>'
                for r, n in items
            )
            out.append(
                f"<tr><td><details><summary>{escape(top)}/ ({len(items)} files)</summary>"
                f"{inner}</details></td><td class=n>{_size(total)}</td></tr>"
            )
        else:
            out += [
                f'<tr><td><a href="{escape(r, quote=True)}">{escape(r)}</a></td>'
                f"<td class=n>{_size(n)}</td></tr>"
                for r, n in items
            ]
    out.append("</table>")
    return out


def report_html(
    *,
    title: str = "TSP-Bot report",
    images: Sequence[tuple[str, Any]] | Mapping[str, Any] = (),
    report: Mapping[str, Any] | None = None,
    links: Mapping[str, str] | None = None,
    notes: str = "",
    files: Sequence[tuple[str, int]] = (),
    relative_to: str | Path | None = None,
) -> str:
    """The report page.

    Parameters
    ----------
    title : str
        Page title and heading (the run's name).
    images : sequence of (caption, image) or mapping caption -> image
        Shown in order. An (H, W[, 3]) array (uint8, or float in [0, 1]) or PNG/JPEG bytes is embedded;
        a file path is referenced relative to ``relative_to`` (embedded when that is None).
    report : mapping, optional
        The run's ``report.json``.
    links : mapping, optional
        Caption -> relative URL (the 3D viewer, the art report) listed under the title.
    notes : str
        Plain text shown under the title.
    files : sequence of (relative path, bytes)
        The run's outputs, listed with links and sizes.
    relative_to : path, optional
        The folder the page will live in.

    Returns
    -------
    str
        HTML text.
    """
    items = list(images.items()) if isinstance(images, Mapping) else list(images)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{escape(title)}</h1>",
    ]
    if notes:
        parts.append(f'<p class="sub">{escape(notes)}</p>')
    if links:
        parts.append(
            '<p class="links">'
            + "".join(
                f'<a href="{escape(u, quote=True)}">{escape(k)}</a>' for k, u in links.items()
            )
            + "</p>"
        )
    if report is not None:
        parts += _section_table_i(report)
        parts += _section_pens(report)
        parts += _section_checks(report)
    if items:
        parts.append('<h2>Figures</h2><div class="grid">')
        for caption, img in items:
            if isinstance(img, (str, Path)) and relative_to is not None:
                src = escape(
                    Path(
                        os.path.relpath(Path(img).resolve(), Path(relative_to).resolve())
                    ).as_posix(),
                    quote=True,
                )
            else:
                src = f"data:image/png;base64,{_png_b64(img)}"
            cap = str(caption)
            stem = cap.rsplit("/", 1)[-1].rsplit(".", 1)[0]
            text = CAPTIONS.get(stem)
            shown = f"{escape(text)} <code>{escape(cap)}</code>" if text else escape(cap)
            img_tag = f'<img alt="{escape(text or cap, quote=True)}" src="{src}">'
            if not src.startswith("data:"):  # a file: the picture links to itself at full size
                img_tag = f'<a href="{src}">{img_tag}</a>'
            parts.append(f"<figure>{img_tag}<figcaption>{shown}</figcaption></figure>")
        parts.append("</div>")
    parts += _section_outputs(files)
    if report is not None:
        parts += _section_parameters(report)
        pretty = escape(json.dumps(report, indent=2, ensure_ascii=False, default=str))
        parts.append(
            f"<details><summary>report.json (in full)</summary><pre>{pretty}</pre></details>"
        )
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _rank(name: str) -> tuple[int, str]:
    low = name.lower()
    for k, key in enumerate(STAGE_ORDER):
        if key in low:
            return (k, low)
    return (len(STAGE_ORDER), low)


def _images_in(d: Path) -> list[Path]:
    return [
        p
        for pat in ("*.png", "*.jpg", "*.jpeg", "*/*.png", "*/*.jpg")
        for p in d.glob(pat)
        if p.is_file() and not p.name.startswith(".")
    ]


def _staged(d: Path) -> bool:
    """Whether ``d`` is a hidden staging folder inside the output folder (see :mod:`tspbot.fsutil`)."""
    return d.name.startswith(".")  # ".tspbot-<kind>.<pid>.<random>.part" (older: ".staging")


def run_name(run_dir: str | Path) -> str:
    """The name of the run a folder holds: the output folder's, also while it is being staged; the
    ``art`` and ``plan`` folders of a run (``tspbot demo``, the web app) are named with the run's."""
    d = Path(run_dir).resolve()
    d = d.parent if _staged(d) else d
    if d.name in ("art", "plan") and d.parent.name:
        return f"{d.parent.name} · {d.name}"
    return d.name


def _files(d: Path) -> list[tuple[str, int]]:
    out = []
    for p in sorted(d.rglob("*")):
        rel = p.relative_to(d)
        if p.is_file() and not any(part.startswith(".") for part in rel.parts):
            out.append((rel.as_posix(), p.stat().st_size))
    return out


def report_from_dir(
    run_dir: str | Path, *, title: str | None = None, also: Sequence[str | Path] = ()
) -> str:
    """The report of a run directory: its images in stage order, its ``report.json`` and its files.

    Images are taken from the directory and its direct subdirectories (and from the directories in
    ``also``, e.g. the art directory of a plan, captioned with their name), sorted by the stage keywords
    of :data:`STAGE_ORDER` in their names, and referenced by relative path. ``run_dir`` may be the hidden
    staging folder of an output folder: links and the title are then those of the output folder.
    """
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError(f"{d} is not a run directory")
    final = d.resolve().parent if _staged(d.resolve()) else d.resolve()
    found = [(str(p.relative_to(d)), p) for p in _images_in(d)]
    links: dict[str, str] = {}
    if (d / "animation.html").is_file():
        links["3D viewer (animation.html)"] = "animation.html"
    for extra in also:
        e = Path(extra)
        if not e.is_dir():
            raise InputError(f"{e} is not a directory")
        names = {c for c, _ in found}
        found += [
            (f"{e.name}/{p.relative_to(e)}", p)
            for p in _images_in(e)
            if str(p.relative_to(e)) not in names
        ]
        if (e / "report.html").is_file():
            rel = Path(os.path.relpath(e.resolve() / "report.html", final)).as_posix()
            links[f"art report ({e.name})"] = rel
    found.sort(key=lambda cp: _rank(cp[0].rsplit("/", 1)[-1]))
    # a file of the staging folder is referenced where it will be: the same name in the output folder
    images = [(cap, final / p.relative_to(d) if p.is_relative_to(d) else p) for cap, p in found]
    report = None
    rj = d / "report.json"
    if rj.is_file():
        try:
            report = json.loads(rj.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {rj}: {exc}") from None
    for p in sorted(d.glob("*.svg")):
        links[p.name] = p.name
    kind = "plan" if isinstance(report, Mapping) and "plan" in report else "art"
    notes = f"TSP-Bot {kind} run"
    if isinstance(report, Mapping):
        if report.get("cell"):
            notes += f" · cell {report['cell']}"
        if report.get("version"):
            notes += f" · tspbot {report['version']}"
    files = [f for f in _files(d) if f[0] != "report.html"]
    return report_html(
        title=title or run_name(d),
        images=images,
        report=report,
        links=links,
        notes=notes,
        files=files,
        relative_to=final,
    )


def write_report_html(
    path: str | Path,
    html: str | None = None,
    *,
    run_dir: str | Path | None = None,
    also: Sequence[str | Path] = (),
) -> Path:
    """Write a report page atomically: ``html`` as given, or :func:`report_from_dir` of ``run_dir``
    (with the images of the directories in ``also``)."""
    if (html is None) == (run_dir is None):
        raise ParameterError("give either the html text or a run_dir")
    text = html if html is not None else report_from_dir(run_dir, also=also)  # type: ignore[arg-type]
    return fsutil.write_text(path, text)
