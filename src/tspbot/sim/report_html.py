"""The run report: one self-contained HTML page (images embedded as base64 PNG, no network).

It shows, in pipeline order, the input, the colour channels, stipples, tours, smoothed paths, the
reachability map, the preview and the simulated result, followed by the Table I statistics (canvas
size, points, stippling, TSP and drawing times) and the full ``report.json``.
"""

from __future__ import annotations

import base64
import io
import json
from collections.abc import Mapping, Sequence
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError

__all__ = ["STAGE_ORDER", "report_from_dir", "report_html", "table_i", "write_report_html"]

# file-name keywords in pipeline order: images in a run directory are sorted by the first that matches
STAGE_ORDER = (
    "input",
    "channel",
    "stipple",
    "tour",
    "smooth",
    "path",
    "preview",
    "reach",
    "canvas",
    "sim",
)

# Table I rows: label and the report keys that may hold the value (first found wins)
_TABLE_I = (
    ("Canvas size (mm²)", ("canvas_mm", "canvas.size_mm", "drawing.canvas_mm", "canvas")),
    ("# of stippled points", ("totals.points", "n_points", "points", "stipple.n_points")),
    ("Stippling time (s)", ("totals.stipple_s", "stipple_seconds", "stipple.seconds")),
    ("TSP solving time (s)", ("totals.tsp_s", "tour_seconds", "tour.seconds")),
    ("Drawing time (min)", ("totals.drawing_min", "drawing_minutes", "plan.totals.drawing_min")),
)


def _lookup(report: Mapping[str, Any], dotted: str) -> Any:
    cur: Any = report
    for part in dotted.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):,.3g}" if abs(v) < 1000 else f"{float(v):,.0f}"
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v):
        return f"{_fmt(v[0])} × {_fmt(v[1])}"
    if isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v):
        return ", ".join(_fmt(x) for x in v)
    return escape(str(v))


def table_i(report: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The Table I rows found in ``report`` (``report["table_i"]`` if present, else known keys)."""
    explicit = report.get("table_i") or report.get("table1")
    if isinstance(explicit, Mapping):
        return [(escape(str(k)), _fmt(v)) for k, v in explicit.items()]
    rows = []
    for label, keys in _TABLE_I:
        for k in keys:
            v = _lookup(report, k)
            if v is not None and not isinstance(v, Mapping):
                if label.startswith("Canvas") and isinstance(v, (list, tuple)) and len(v) == 4:
                    v = v[2:]  # [x, y, w, h] of a placed canvas: its size
                rows.append((escape(label), _fmt(v)))
                break
    return rows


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


def _json_rows(obj: Any, prefix: str = "", depth: int = 0) -> list[str]:
    if isinstance(obj, Mapping) and obj and depth < 4:
        rows: list[str] = []
        for k, v in obj.items():
            rows += _json_rows(v, f"{prefix}{k}.", depth + 1)
        return rows
    return [f"<tr><td>{escape(prefix.rstrip('.'))}</td><td>{_short(obj)}</td></tr>"]


def _short(v: Any) -> str:
    s = _fmt(v) if not isinstance(v, (list, dict)) else escape(json.dumps(v)[:300])
    return s


_CSS = """body{font:15px/1.4 system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.6em}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ddd}
.grid{display:flex;flex-wrap:wrap;gap:14px}figure{margin:0;flex:1 1 320px;max-width:520px}
figure img{width:100%;border:1px solid #ccc;background:#fff;image-rendering:auto}
figcaption{font-size:.9em;color:#555}table{border-collapse:collapse}
td,th{border:1px solid #ddd;padding:3px 8px;text-align:left;font-size:.92em}th{background:#f3f3f3}
details{margin-top:1em}"""


def report_html(
    *,
    title: str = "TSP-Bot report",
    images: Sequence[tuple[str, Any]] | Mapping[str, Any] = (),
    report: Mapping[str, Any] | None = None,
    links: Mapping[str, str] | None = None,
    notes: str = "",
) -> str:
    """The report page.

    Parameters
    ----------
    title : str
        Page heading.
    images : sequence of (caption, image) or mapping caption -> image
        Shown in order; an image is an (H, W[, 3]) array (uint8, or float in [0, 1]), PNG/JPEG bytes, or a
        file path. Everything is embedded.
    report : mapping, optional
        The run's ``report.json``: Table I rows and the full content.
    links : mapping, optional
        Caption -> relative URL (e.g. the animation, SVG, G-code) listed under the title.
    notes : str
        Plain text shown under the title.

    Returns
    -------
    str
        HTML text.
    """
    items = list(images.items()) if isinstance(images, Mapping) else list(images)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{escape(title)}</h1>",
    ]
    if notes:
        parts.append(f"<p>{escape(notes)}</p>")
    if links:
        parts.append(
            "<p>"
            + " · ".join(
                f'<a href="{escape(u, quote=True)}">{escape(k)}</a>' for k, u in links.items()
            )
            + "</p>"
        )
    if items:
        parts.append('<h2>Stages</h2><div class="grid">')
        for caption, img in items:
            parts.append(
                f'<figure><img alt="{escape(str(caption), quote=True)}" '
                f'src="data:image/png;base64,{_png_b64(img)}">'
                f"<figcaption>{escape(str(caption))}</figcaption></figure>"
            )
        parts.append("</div>")
    if report is not None:
        rows = table_i(report)
        if rows:
            parts.append("<h2>Table I statistics</h2><table>")
            parts += [f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows]
            parts.append("</table>")
        parts.append("<details><summary>report.json</summary><table>")
        parts += _json_rows(report)
        parts.append("</table></details>")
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


def report_from_dir(
    run_dir: str | Path, *, title: str | None = None, also: Sequence[str | Path] = ()
) -> str:
    """The report of a run directory: its PNG/JPEG images in stage order and its ``report.json``.

    Images are taken from the directory and its direct subdirectories (and from the directories in
    ``also``, e.g. the art directory of a plan, captioned with their name), sorted by the stage
    keywords of :data:`STAGE_ORDER` in their names; HTML and SVG files beside them are linked.
    """
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError(f"{d} is not a run directory")
    found = [(str(p.relative_to(d)), p) for p in _images_in(d)]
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
    found.sort(key=lambda cp: _rank(cp[0].rsplit("/", 1)[-1]))
    report = None
    rj = d / "report.json"
    if rj.is_file():
        try:
            report = json.loads(rj.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read {rj}: {exc}") from None
    links = {p.name: p.name for p in sorted(d.glob("*.html")) if p.name != "report.html"}
    links.update({p.name: p.name for p in sorted(d.glob("*.svg"))})
    return report_html(
        title=title or f"TSP-Bot report: {d.name}", images=found, report=report, links=links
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
