"""``animation.html``: the 3D cell viewer, one standalone HTML file (no network, works from file://).

The page shows the cell as solids with three.js — every arm's links, gripper and pen as the capsules of
the collision model, the table, walls, floor, dock holders and the pens standing in them, the mobile
base, the canvas plane and the paper — and plays the plan: joint keyframes on a uniform grid,
interpolated, the ink appearing where and when it is drawn, a timeline of each arm's stages (draw,
travel, tool change, wait, base move) with the pen it holds, play/pause, speed, scrubbing, keyboard
shortcuts, camera presets (overview, canvas, each arm) and mouse/touch orbit, pan and zoom.

three.js (MIT, ``tspbot/data/viewer``) is inlined into the page rather than loaded beside it: a page
from file:// may not load module scripts, and the web app serves a run's files in a sandbox (an opaque
origin) where module imports are cross-origin requests; one self-contained file works in both and can be
mailed or archived alone.

The page is made in steps: :func:`tspbot.sim.viewer.viewer_data` gathers the data, :func:`page_html`
wraps them with the scripts (three.js and OrbitControls made inlinable once, by ``_three`` and
``_orbit``; any script checked by ``_inline_safe``), :func:`animation_html` does both;
:func:`page_data` reads the data back out of a page (a benchmark rewraps an old page's data with the
current script).
"""

from __future__ import annotations

import json
import re
from functools import cache
from html import escape
from importlib import resources
from pathlib import Path
from typing import Any

from tspbot import fsutil
from tspbot.drawing import Drawing
from tspbot.errors import InputError
from tspbot.sim._html import VIEWER_TEMPLATE
from tspbot.sim.viewer import viewer_data

__all__ = ["animation_html", "page_data", "page_html", "write_animation"]

_EXPORT = re.compile(r"export\s*\{([^}]*)\}\s*;?\s*$")
_IMPORT_THREE = re.compile(r"^import\s*\{([^}]*)\}\s*from\s*['\"]three['\"];", re.MULTILINE)


def _asset(name: str) -> str:
    path = resources.files("tspbot") / "data" / "viewer" / name
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:  # pragma: no cover - broken installation
        raise InputError(f"viewer asset {name} is missing: reinstall tspbot ({exc})") from None


def _inline_safe(name: str, text: str) -> str:
    """``text`` if it can sit inside a ``<script>`` element unchanged (no end tag, no comment start)."""
    if re.search(r"</script|<!--", text, re.IGNORECASE):
        raise InputError(f"viewer asset {name} cannot be inlined (it contains a script end tag)")
    return text


@cache
def _three() -> str:
    """three.js as a function body returning its namespace (the module's export list made a return)."""
    three = _asset("three.module.min.js")
    m = _EXPORT.search(three)
    if m is None:
        raise InputError("viewer asset three.module.min.js has no export list: reinstall tspbot")
    pairs = []
    for item in m.group(1).split(","):
        parts = item.split()
        if len(parts) == 3 and parts[1] == "as":
            pairs.append(f"{parts[2]}:{parts[0]}")
        elif len(parts) == 1:
            pairs.append(f"{parts[0]}:{parts[0]}")
    return _inline_safe("three", three[: m.start()] + "return {" + ",".join(pairs) + "};")


@cache
def _orbit() -> str:
    """OrbitControls as a function body of ``THREE`` returning the class (its import made a lookup)."""
    orbit = _asset("OrbitControls.js")
    mi = _IMPORT_THREE.search(orbit)
    if mi is None or "export { OrbitControls };" not in orbit:
        raise InputError(
            "viewer asset OrbitControls.js is not the expected module: reinstall tspbot"
        )
    orbit = orbit[: mi.start()] + "const {" + mi.group(1) + "} = THREE;" + orbit[mi.end() :]
    return _inline_safe("OrbitControls", orbit.replace("export { OrbitControls };", "return OrbitControls;"))


def page_html(data: dict[str, Any], *, viewer_js: str | None = None) -> str:
    """The viewer page around ``data`` (of :func:`tspbot.sim.viewer.viewer_data`), scripts inlined.

    Parameters
    ----------
    data : dict
        The viewer's data; its ``title`` is the page's title and heading.
    viewer_js : str, optional
        The viewer script (default: the packaged ``viewer.js``); benchmarks compare versions with it.

    Returns
    -------
    str
        HTML text; everything is inline.
    """
    viewer = _inline_safe("viewer", _asset("viewer.js") if viewer_js is None else viewer_js)
    # no "<" inside the data at all: "</script>" or "<!--" in a pen name would end or bend the element
    payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")
    parts = {
        "TITLE": escape(str(data.get("title", "")), quote=True),
        "DATA": payload,
        "THREE": _three(),
        "ORBIT": _orbit(),
        "VIEWER": viewer,
    }
    return re.sub(
        r"__(TITLE|DATA|THREE|ORBIT|VIEWER)__", lambda m: parts[m.group(1)], VIEWER_TEMPLATE
    )


def page_data(html: str) -> dict[str, Any]:
    """The viewer data inside a page written by :func:`page_html` (to rebuild or inspect it)."""
    m = re.search(r'<script type="application/json" id="tsp-data">(.*?)</script>', html, re.DOTALL)
    if m is None:
        raise InputError("this is not a TSP-Bot viewer page (no tsp-data element)")
    return json.loads(m.group(1))


def animation_html(
    plan: Any,
    cell: Any,
    drawing: Drawing | None = None,
    *,
    placement: Any = None,
    title: str = "TSP-Bot 3D viewer",
    **options: Any,
) -> str:
    """The standalone viewer page playing ``plan`` in ``cell``.

    Parameters
    ----------
    plan : MotionPlan
        Joint trajectories per arm.
    cell : Cell
        The cell it was planned for.
    drawing : Drawing, optional
        Pens and canvas size.
    placement : Placement, optional
        Where the drawing lies on the canvas plane.
    title : str
        Page title and heading (the run's name).
    **options
        ``max_frames``, ``fps``, ``max_trace_points``, ``contact_tol_mm``, ``tips`` of
        :func:`tspbot.sim.viewer.viewer_data`.

    Returns
    -------
    str
        HTML text; everything is inline.
    """
    return page_html(viewer_data(plan, cell, drawing, placement=placement, title=title, **options))


def write_animation(
    path: str | Path, plan: Any, cell: Any, drawing: Drawing | None = None, **options: Any
) -> Path:
    """Write :func:`animation_html` to ``path`` atomically and return the path."""
    return fsutil.write_text(path, animation_html(plan, cell, drawing, **options))
