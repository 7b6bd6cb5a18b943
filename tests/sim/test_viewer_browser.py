"""The viewer and the reports in a real browser: Playwright for Python driving Debian's chromium, WebGL
by SwiftShader (software), pages opened from file:// as a user opens them from a run folder.

Without a browser (no playwright package, no chromium binary, one that cannot start here, or no WebGL)
every test here skips and says why; none passes without having run.
"""

from __future__ import annotations

import io
import json
import re
import time
from pathlib import Path

import numpy as np
import pytest
from browser_support import launched
from viewer_fixtures import mobile_plan, pipeline_run

#: what the web app sends with a run's files (tspbot.gui.server): a sandbox, an opaque origin
GUI_CSP = "sandbox allow-scripts; frame-ancestors 'self'"


@pytest.fixture(scope="module")
def browser():
    with launched(webgl=True) as b:
        yield b


@pytest.fixture(scope="module")
def run() -> Path:
    return pipeline_run()


class Page:
    """A page with its console errors and uncaught exceptions collected."""

    def __init__(self, browser, width: int = 900, height: int = 600):
        self.page = browser.new_page(viewport={"width": width, "height": height})
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.page.close()


def _shot(page, clip=None) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot(clip=clip))).convert("RGB")).astype(int)


def _open_viewer(p: Page, url: str) -> float:
    t0 = time.perf_counter()
    p.page.goto(url)
    p.page.wait_for_function("window.tspViewer && tspViewer.stats.renders > 0", timeout=30_000)
    return time.perf_counter() - t0


def test_viewer_plays_pauses_and_frames_the_canvas(browser, run):
    with Page(browser) as p:
        opened = _open_viewer(p, (run / "plan" / "animation.html").as_uri())
        pg = p.page
        assert pg.title() == "starry-run · plan: 3D cell viewer"
        assert pg.evaluate("tspViewer.presets") == ["Overview", "Canvas", "left", "right"]
        # the default view shows the paper: its screen rectangle is inside the view and not background
        pg.evaluate("tspViewer.pause(); tspViewer.seek(0)")
        pg.wait_for_timeout(200)
        r = pg.evaluate("tspViewer.paperRect()")
        view = pg.evaluate(
            "(() => { const b = document.getElementById('view')"
            ".getBoundingClientRect(); return [b.left, b.top, b.right, b.bottom]; })()"
        )
        assert view[0] <= r["x0"] < r["x1"] <= view[2]
        assert view[1] <= r["y0"] < r["y1"] <= view[3]
        area = (r["x1"] - r["x0"]) * (r["y1"] - r["y0"])
        assert area > 0.005 * (view[2] - view[0]) * (view[3] - view[1])
        cx, cy = (r["x0"] + r["x1"]) / 2, (r["y0"] + r["y1"]) / 2
        w, h = (r["x1"] - r["x0"]) / 4, (r["y1"] - r["y0"]) / 4
        centre = _shot(pg, {"x": cx - w / 2, "y": cy - h / 2, "width": w, "height": h})
        bg = np.array([0xEE, 0xF1, 0xF4])
        assert np.mean(np.abs(centre - bg).sum(axis=-1) > 12) > 0.8  # the paper, not the background
        # paused: the picture holds still; playing: it changes
        still = _shot(pg)
        pg.wait_for_timeout(400)
        assert np.array_equal(still, _shot(pg))
        pg.evaluate("tspViewer.seek(4); tspViewer.state.speed = 16; tspViewer.play()")
        pg.wait_for_timeout(800)
        moving = _shot(pg)
        assert np.abs(moving - still).sum(axis=-1).astype(bool).mean() > 0.001
        # frames while playing, measured
        r0 = pg.evaluate("tspViewer.stats.renders")
        pg.wait_for_timeout(1500)
        fps = (pg.evaluate("tspViewer.stats.renders") - r0) / 1.5
        assert fps > 1
        # keyboard: space pauses, camera presets by number
        pg.focus("#view")
        pg.keyboard.press(" ")
        assert pg.evaluate("tspViewer.state.playing") is False
        pg.keyboard.press("2")
        pg.wait_for_timeout(200)
        r2 = pg.evaluate("tspViewer.paperRect()")
        assert (r2["x1"] - r2["x0"]) > 2 * (r["x1"] - r["x0"])  # the canvas preset zooms in
        assert p.errors == []
        print(
            f"\nviewer: opened in {opened:.2f} s, {fps:.1f} frames/s playing (headless chromium, "
            f"SwiftShader, 900 x 600)"
        )


def test_frames_redrawn_in_part_equal_a_whole_redraw(browser, run):
    """A frame redraws only the rectangles of what changed (the arms, taken dock pens, new ink);
    after many such frames the picture is the one a whole redraw makes, bar single pixels of
    1-px lines along a rectangle's edge, at full resolution and at the reduced one of playing.
    The cell's solids include the table's legs."""
    with Page(browser, 1000, 700) as p:
        _open_viewer(p, (run / "plan" / "animation.html").as_uri())
        pg = p.page
        for ratio in (0.6, 1.0):
            pg.evaluate(
                f"tspViewer.pause(); tspViewer.seek(2); tspViewer.renderer.setPixelRatio({ratio});"
                " const v = document.getElementById('view');"
                " tspViewer.renderer.setSize(v.clientWidth, v.clientHeight, false);"
                " tspViewer.redrawAll()"
            )
            pg.wait_for_timeout(300)
            full0 = pg.evaluate("tspViewer.stats.renders")
            for _ in range(30):  # paused steps: each redrawn in part
                pg.evaluate("tspViewer.seek(tspViewer.state.t + 0.7)")
                pg.wait_for_timeout(40)
            assert pg.evaluate("tspViewer.stats.renders") > full0 + 20
            assert pg.evaluate("tspViewer.stats.drawnShare") < 0.6  # most redrew a part only
            part = _shot(pg)
            pg.evaluate("tspViewer.redrawAll(); tspViewer.state.dirty = true")
            pg.wait_for_timeout(300)
            whole = _shot(pg)
            diff = np.abs(part - whole).sum(axis=-1) > 40
            assert diff.mean() < 5e-4, f"{diff.sum()} pixels differ at pixel ratio {ratio}"
        solids = {s["name"]: s for s in pg.evaluate("tspViewer.solids()")}
        for k in range(1, 5):
            assert solids[f"table leg {k}"]["visible"]
        assert {"table", "paper"} <= set(solids)
        # shadows: key s turns them on (the picture changes, the switch shows it) and off
        pg.focus("#view")
        pg.keyboard.press("s")
        pg.wait_for_timeout(400)
        assert pg.evaluate("document.getElementById('shadows').checked") is True
        shadowed = _shot(pg)
        assert np.abs(shadowed - whole).sum(axis=-1).astype(bool).mean() > 0.001
        pg.keyboard.press("s")
        pg.wait_for_timeout(400)
        assert pg.evaluate("document.getElementById('shadows').checked") is False
        assert p.errors == []


def test_the_mobile_base_rolls_on_wheels(browser, tmp_path):
    from tspbot.sim.animate import page_html
    from tspbot.sim.viewer import viewer_data

    d, cell, pl, plan = mobile_plan()
    page = tmp_path / "animation.html"
    page.write_text(page_html(viewer_data(plan, cell, d, placement=pl, max_frames=300)))
    with Page(browser, 900, 600) as p:
        _open_viewer(p, page.as_uri())
        solids = {s["name"]: s for s in p.page.evaluate("tspViewer.solids()")}
        body = "clearpath-ridgeback body"
        for w in ("front left", "front right", "rear left", "rear right"):
            assert solids[f"{body} wheel {w}"]["visible"]
        # the chassis instead
        assert solids[f"{body} chassis"]["visible"]
        assert body not in solids
        p.page.evaluate("tspViewer.seek(tspViewer.state.t + 5)")
        p.page.wait_for_timeout(300)
        assert p.errors == []


def test_viewer_runs_in_the_web_apps_sandbox(browser, run):
    """Served as the web app serves a run's files (a sandboxed, opaque origin), the page still runs."""
    html = (run / "plan" / "animation.html").read_bytes()
    with Page(browser, 800, 500) as p:
        p.page.route(
            "http://tspbot.test/**",
            lambda route: route.fulfill(
                status=200,
                body=html,
                headers={
                    "Content-Type": "text/html; charset=utf-8",
                    "Content-Security-Policy": GUI_CSP,
                },
            ),
        )
        _open_viewer(p, "http://tspbot.test/api/runs/r/files/plan/animation.html")
        assert p.errors == []


def _number(text: str) -> float | None:
    m = re.search(r"-?[\d,]*\.?\d+(?:e[-+]?\d+)?", text.replace("\u2009", ""))
    return float(m.group(0).replace(",", "")) if m else None


@pytest.mark.parametrize("which", ["art", "plan"])
def test_reports_load_and_show_report_json(browser, run, which):
    folder = run / which
    report = json.loads((folder / "report.json").read_text())
    with Page(browser, 1100, 900) as p:
        p.page.goto((folder / "report.html").as_uri())
        p.page.wait_for_load_state("load")
        assert p.page.title() == f"starry-run · {which}"
        broken = p.page.evaluate(
            "[...document.images].filter(i => !i.complete || !i.naturalWidth)"
            ".map(i => i.getAttribute('src'))"
        )
        assert broken == []
        cells = p.page.evaluate(
            "[...document.querySelectorAll('[data-key]')].map(e => [e.dataset.key,"
            " e.dataset.value, e.dataset.scale || '1', e.textContent])"
        )
        assert len(cells) > 8
        for key, raw, scale, text in cells:
            cur = report
            for part in key.split("."):
                cur = cur[int(part)] if isinstance(cur, list) else cur[part]
            assert json.loads(raw) == cur, key
            if isinstance(cur, bool) or cur is None:
                continue
            if isinstance(cur, list):  # a canvas: "w × h mm"
                assert text == f"{cur[-2]:,.0f} × {cur[-1]:,.0f} mm", key
                continue
            shown, want = _number(text), float(cur) * float(scale)
            assert shown == pytest.approx(want, rel=6e-3, abs=5e-4 * max(1.0, abs(want))), key
        assert p.errors == []
