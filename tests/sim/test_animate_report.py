from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from sim_fixtures import plan_from_drawing

from tspbot.errors import InputError, ParameterError
from tspbot.sim.animate import _decimate, _rebreak, animation_html, write_animation
from tspbot.sim.render import render_drawing
from tspbot.sim.report_html import report_from_dir, report_html, table_i, write_report_html


def _data(html: str) -> dict:
    m = re.search(r"const D = (\{.*?\});\n", html, re.DOTALL)
    assert m
    return json.loads(m.group(1))


def test_animation_is_standalone_and_faithful(two_pen_drawing, cell, scara, tmp_path):
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    html = animation_html(plan, cell, two_pen_drawing, max_frames=200, max_trace_points=300)
    assert (
        "<canvas" in html
        and "http://" not in html
        and "https://" not in html
        and "src=" not in html
    )
    d = _data(html)
    assert len(d["times"]) == 200 and d["times"][0] == 0
    assert d["times"][-1] == pytest.approx(plan.t[-1], abs=1e-3)
    arm = d["arms"][0]
    assert len(arm["links"]) == 200
    assert len(arm["links"][0]) == 3 * (1 + 4 + 1)  # base, fk_links frames, pen tip (mm)
    tip = np.array([f[-3:] for f in arm["links"]], float) * 1e-3
    tf = np.linspace(plan.t[0], plan.t[-1], 200)
    np.testing.assert_allclose(d["times"], tf, atol=1e-3)
    q = np.column_stack([np.interp(tf, plan.t, plan.q[:, j]) for j in range(3)])
    np.testing.assert_allclose(tip, scara.fk(q)[:, :3, 3], atol=1e-3)
    tr = arm["trace"]
    assert 2 <= len(tr["x"]) <= 300 + 2 * sum(tr["b"])
    assert np.all(np.diff(tr["f"]) >= 0)
    assert {d["pens"][c]["name"] for c in tr["c"]} == {"cyan", "yellow"}
    # every kept ink point lies on the planned drawing (0.1 mm quantisation)
    from tspbot.export._bezier import stroke_polyline
    from tspbot.sim._geometry import nearest_distance, stack_dense

    planned = stack_dense(
        [stroke_polyline(s, 0.01) for l in two_pen_drawing.layers for s in l.strokes], 0.02
    )
    pts = np.column_stack([tr["x"], tr["y"]]) * 0.1
    assert nearest_distance(pts, planned).max() < 0.1
    p = write_animation(tmp_path / "anim.html", plan, cell, two_pen_drawing)
    assert p.stat().st_size < 3e6


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed")
def test_animation_script_runs(two_pen_drawing, cell, scara, tmp_path):
    plan = plan_from_drawing(two_pen_drawing, cell, scara)
    html = animation_html(plan, cell, two_pen_drawing, max_frames=50)
    script = re.search(r"<script>(.*)</script>", html, re.DOTALL).group(1)
    harness = """
    const counts = {lineTo: 0, arc: 0, stroke: 0};
    const fakeCtx = new Proxy({}, {get: (o, k) => k in counts ? (() => counts[k]++) : (k in o ? o[k] : () => {}),
                               set: (o, k, v) => { o[k] = v; return true; }});
    const el = {getContext: () => fakeCtx, clientWidth: 800, clientHeight: 600, width: 0, height: 0,
                addEventListener() {}, value: "16", max: "0"};
    globalThis.window = {addEventListener() {}};
    globalThis.devicePixelRatio = 1;
    globalThis.document = {getElementById: () => el};
    let n = 0;
    globalThis.requestAnimationFrame = (f) => { if (n++ < 30) setTimeout(() => f(n * 500), 0); };
    process.on("exit", () => console.log(JSON.stringify(counts)));
    """
    js = tmp_path / "run.js"
    js.write_text(harness + "(function () {" + script + "})();")
    out = subprocess.run(["node", str(js)], capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    counts = json.loads(out.stdout.strip().splitlines()[-1])
    assert counts["lineTo"] > 100 and counts["arc"] > 0


def test_decimate_keeps_run_ends():
    rng = np.random.default_rng(1)
    p = np.cumsum(rng.uniform(0, 1, (1000, 2)), axis=0)
    brk = np.zeros(1000, bool)
    brk[[0, 300, 301, 700]] = True
    keep = _decimate(p, brk, 100)
    assert len(keep) <= 100 + 8 and {0, 299, 300, 301, 699, 700, 999} <= set(keep.tolist())
    nb = _rebreak(brk, keep)
    assert nb.sum() == 4


def test_animation_errors(cell):
    with pytest.raises(ParameterError):
        animation_html([], cell)


def test_report_page(two_pen_drawing, tmp_path):
    img = render_drawing(two_pen_drawing, px_per_mm=2)
    report = {
        "canvas_mm": [315, 250],
        "n_points": 81591,
        "stipple": {"seconds": 32.0},
        "tour": {"seconds": 6.2},
        "drawing_minutes": 124.0,
        "nested": {"a": {"b": 1}},
    }
    html = report_html(
        title="Starry <night>",
        images=[("preview", img), ("sim", img)],
        report=report,
        links={"animation": "animation.html"},
    )
    assert "<title>Starry &lt;night&gt;</title>" in html
    assert html.count("data:image/png;base64,") == 2
    assert "http" not in html.replace('href="animation.html"', "")
    rows = dict(table_i(report))
    assert rows["Canvas size (mm²)"] == "315 × 250" and rows["# of stippled points"] == "81,591"
    assert rows["Stippling time (s)"] == "32" and rows["Drawing time (min)"] == "124"
    assert "nested.a.b" in html
    # the pipeline's report.json layout
    piped = {
        "canvas_mm": [200.0, 0.0, 315.0, 250.0],
        "totals": {"points": 1200, "stipple_s": 1.5, "tsp_s": 0.25, "drawing_min": 61.0},
    }
    assert dict(table_i(piped)) == {
        "Canvas size (mm²)": "315 × 250",
        "# of stippled points": "1,200",
        "Stippling time (s)": "1.5",
        "TSP solving time (s)": "0.25",
        "Drawing time (min)": "61",
    }
    # from a run directory: stage order by file name
    from tspbot.sim.render import write_png

    for name in ("sim.png", "preview.png", "input.png", "channels.png", "stipples.png"):
        write_png(img, tmp_path / name)
    (tmp_path / "report.json").write_text(json.dumps(report))
    (tmp_path / "animation.html").write_text("<html></html>")
    page = report_from_dir(tmp_path)
    order = re.findall(r"<figcaption>([^<]+)</figcaption>", page)
    assert order == ["input.png", "channels.png", "stipples.png", "preview.png", "sim.png"]
    assert 'href="animation.html"' in page
    out = write_report_html(tmp_path / "report.html", run_dir=tmp_path)
    assert out.read_text() == page
    with pytest.raises(InputError):
        report_from_dir(tmp_path / "missing")
    with pytest.raises(ParameterError):
        write_report_html(tmp_path / "r.html")


def test_stage_images_and_report_with_art_dir(two_pen_drawing, tmp_path):
    from types import SimpleNamespace

    from tspbot.drawing import Pen
    from tspbot.sim.stages import stage_images, write_stage_images

    rng = np.random.default_rng(0)
    h, w = 60, 90
    image = rng.uniform(0, 1, (h, w, 3))
    cyan, yellow = Pen("cyan", "#00ffff"), Pen("yellow", "#ffff00")
    channels = np.zeros((2, h, w))
    channels[0, :, :45] = 1.0  # cyan on the left half, yellow on the right
    channels[1, :, 45:] = 1.0
    sep = SimpleNamespace(pens=[cyan, yellow], channels=channels)
    stipples = [
        np.column_stack([rng.uniform(0, 45, 200), rng.uniform(0, 60, 200)]),
        np.column_stack([rng.uniform(45, 90, 200), rng.uniform(0, 60, 200)]),
    ]
    tours = [np.array([[10, 10], [100, 10], [100, 60]]), np.array([[10, 70], [110, 70]])]
    imgs = dict(
        stage_images(
            image=image,
            separation=sep,
            stipples_px=stipples,
            tours_mm=tours,
            drawing=two_pen_drawing,
            max_px=180,
        )
    )
    assert list(imgs) == ["input", "channels", "stipples", "tours"]
    assert imgs["input"].shape == (60, 90, 3)
    ch = imgs["channels"].astype(int)
    assert list(ch[30, 20]) == [0, 255, 255] and list(ch[30, 60]) == [255, 255, 255]  # tile 1: cyan
    st = imgs["stipples"].astype(int)
    mid = st.shape[1] // 2  # dots near the middle may spill a pixel over it
    left, right = st[:, : mid - 2], st[:, mid + 2 :]
    assert (left[..., 0] < 128).sum() > 50 and (left[..., 2] < 128).sum() == 0  # cyan dots only
    assert (right[..., 2] < 128).sum() > 50 and (right[..., 0] < 128).sum() == 0  # yellow dots only
    assert imgs["tours"].shape == (120, 180, 3)
    # a plan directory's report also shows the art directory's pictures, in stage order
    art, plan = tmp_path / "art", tmp_path / "plan"
    write_stage_images(art, image=image, separation=sep)
    from tspbot.sim.render import write_png

    write_png(imgs["tours"], plan / "sim.png")
    write_png(imgs["tours"], art / "preview.png")
    page = report_from_dir(plan, also=[art])
    order = re.findall(r"<figcaption>([^<]+)</figcaption>", page)
    assert order == ["art/input.png", "art/channels.png", "art/preview.png", "sim.png"]
