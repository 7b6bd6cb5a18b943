from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tspbot.errors import InputError, ParameterError
from tspbot.sim.animate import animation_html
from tspbot.sim.render import render_drawing
from tspbot.sim.report_html import report_from_dir, report_html, table_i, write_report_html
from tspbot.sim.viewer import decimate, rebreak


def test_decimate_keeps_run_ends():
    rng = np.random.default_rng(1)
    p = np.cumsum(rng.uniform(0, 1, (1000, 2)), axis=0)
    brk = np.zeros(1000, bool)
    brk[[0, 300, 301, 700]] = True
    keep = decimate(p, brk, 100)
    assert len(keep) <= 100 + 8
    assert {0, 299, 300, 301, 699, 700, 999} <= set(keep.tolist())
    nb = rebreak(brk, keep)
    assert nb.sum() == 4


def test_animation_errors(cell):
    from types import SimpleNamespace

    with pytest.raises(ParameterError):
        animation_html(SimpleNamespace(arms={}), cell)


def test_report_page(two_pen_drawing, tmp_path):
    img = render_drawing(two_pen_drawing, px_per_mm=2)
    report = {
        "canvas_mm": [315, 250],
        "totals": {"points": 81591, "stipple_s": 32.0, "tsp_s": 6.2, "drawing_min": 124.0},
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
    assert rows["Canvas size"] == "315 × 250 mm"
    assert rows["Stippled points"] == "81,591"
    assert rows["Stippling time"] == "32 s"
    assert rows["Drawing time"] == "124 min"
    assert "mm²" not in html
    assert '"nested": {\n    "a": {\n      "b": 1' in html.replace("&quot;", '"')  # pretty-printed
    # the pipeline's report.json layout
    piped = {
        "canvas_mm": [200.0, 0.0, 315.0, 250.0],
        "totals": {"points": 1200, "stipple_s": 1.5, "tsp_s": 0.25, "drawing_min": 61.0},
    }
    assert dict(table_i(piped)) == {
        "Canvas size": "315 × 250 mm",
        "Stippled points": "1,200",
        "Stippling time": "1.5 s",
        "TSP solving time": "0.25 s",
        "Drawing time": "61 min",
    }
    # from a run directory: stage order by file name
    from tspbot.sim.render import write_png

    for name in ("sim.png", "preview.png", "input.png", "channels.png", "stipples.png"):
        write_png(img, tmp_path / name)
    (tmp_path / "report.json").write_text(json.dumps(report))
    (tmp_path / "animation.html").write_text("<html></html>")
    page = report_from_dir(tmp_path)
    order = re.findall(r"<code>([^<]+)</code></figcaption>", page)
    assert order == ["input.png", "channels.png", "stipples.png", "preview.png", "sim.png"]
    assert 'href="animation.html"' in page
    # files are referenced
    assert "data:image" not in page
    assert 'src="input.png"' in page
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
    # tile 1: cyan
    assert list(ch[30, 20]) == [0, 255, 255]
    assert list(ch[30, 60]) == [255, 255, 255]
    st = imgs["stipples"].astype(int)
    mid = st.shape[1] // 2  # dots near the middle may spill a pixel over it
    left, right = st[:, : mid - 2], st[:, mid + 2 :]
    # cyan dots only
    # yellow dots only
    assert (left[..., 0] < 128).sum() > 50
    assert (left[..., 2] < 128).sum() == 0
    assert (right[..., 2] < 128).sum() > 50
    assert (right[..., 0] < 128).sum() == 0
    assert imgs["tours"].shape == (120, 180, 3)
    # a plan directory's report also shows the art directory's pictures, in stage order
    art, plan = tmp_path / "art", tmp_path / "plan"
    write_stage_images(art, image=image, separation=sep)
    from tspbot.sim.render import write_png

    write_png(imgs["tours"], plan / "sim.png")
    write_png(imgs["tours"], art / "preview.png")
    page = report_from_dir(plan, also=[art])
    order = re.findall(r"<code>([^<]+)</code></figcaption>", page)
    assert order == ["art/input.png", "art/channels.png", "art/preview.png", "sim.png"]
    # not embedded again
    assert "data:image" not in page
    assert 'src="../art/preview.png"' in page
