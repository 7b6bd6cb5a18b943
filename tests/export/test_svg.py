from __future__ import annotations

import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ParameterError
from tspbot.geometry import flatten_chain
from tspbot.export.svg import drawing_to_svg, write_svg

NS = {"svg": "http://www.w3.org/2000/svg", "ink": "http://www.inkscape.org/namespaces/inkscape"}
PX_PER_MM = 96 / 25.4


def exact_length(stroke: Stroke) -> float:
    if stroke.beziers is not None:
        p = flatten_chain(stroke.beziers, 1e-5)
        if stroke.closed:
            p = np.vstack([p, p[:1]])
    else:
        p = np.vstack([stroke.points, stroke.points[:1]]) if stroke.closed else stroke.points
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def test_structure(drawing):
    root = ET.fromstring(drawing_to_svg(drawing))
    assert root.tag == "{{{}}}svg".format(NS["svg"])
    assert root.get("width") == "120mm"
    assert root.get("height") == "80mm"
    assert root.get("viewBox") == "0 0 120 80"
    layers = root.findall("svg:g", NS)
    assert len(layers) == 3
    for i, (g, layer) in enumerate(zip(layers, drawing.layers, strict=True), start=1):
        assert g.get("{{{}}}groupmode".format(NS["ink"])) == "layer"
        assert g.get("{{{}}}label".format(NS["ink"])) == f"{i} {layer.pen.name}"
        assert g.get("fill") == "none"
        assert g.get("stroke") == layer.pen.color
        assert float(g.get("stroke-width")) == pytest.approx(layer.pen.width_mm)
        assert g.get("stroke-linecap") == "round"
        assert g.get("stroke-linejoin") == "round"
        assert len(g.findall("svg:path", NS)) == len(layer.strokes)
    ids = [g.get("id") for g in layers]
    assert len(set(ids)) == len(ids)
    d0 = layers[0].findall("svg:path", NS)[0].get("d")
    assert d0 == "M10,10C40,0 60,40 90,20 100,15 110,40 100,60"
    assert layers[1].findall("svg:path", NS)[0].get("d").endswith("Z")


def test_pause_labels(drawing):
    root = ET.fromstring(drawing_to_svg(drawing, pause_between_pens=True))
    labels = [g.get("{{{}}}label".format(NS["ink"])) for g in root.findall("svg:g", NS)]
    assert labels == ["1 cyan", "!2 magenta pen", "!3 black"]


def test_vpype_reads_layers_and_lengths(drawing, tmp_path):
    vpype = pytest.importorskip("vpype")
    path = write_svg(drawing, tmp_path / "out.svg")
    doc = vpype.read_multilayer_svg(str(path), 0.01)
    assert doc.page_size == pytest.approx((120 * PX_PER_MM, 80 * PX_PER_MM), rel=1e-6)
    assert len(doc.layers) == 2  # the empty pen has no geometry: vpype drops it
    by_name = {lc.metadata["vp_name"]: lc for lc in doc.layers.values()}
    for i, layer in enumerate(drawing.layers, start=1):
        if not layer.strokes:
            continue
        lc = by_name[f"{i} {layer.pen.name}"]
        want = sum(exact_length(s) for s in layer.strokes)
        assert lc.length() / PX_PER_MM == pytest.approx(want, rel=5e-3, abs=1e-3)
        assert lc.metadata["vp_pen_width"] / PX_PER_MM == pytest.approx(
            layer.pen.width_mm, rel=1e-6
        )


def test_write_is_atomic_and_replaces(drawing, tmp_path):
    p = tmp_path / "a" / "out.svg"
    p.parent.mkdir()
    p.write_text("old")
    write_svg(drawing, p)
    assert p.read_text().startswith("<?xml")
    assert [q.name for q in p.parent.iterdir()] == ["out.svg"]


def test_bad_decimals(drawing):
    with pytest.raises(ParameterError):
        drawing_to_svg(drawing, decimals=-1)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 200), st.floats(0, 200)), min_size=2, max_size=30),
    st.booleans(),
)
def test_polyline_round_trip(points, closed):
    pts = np.array(points)
    d = Drawing(200, 200, [Layer(Pen("k", "#000000"), [Stroke(pts, closed=closed)])])
    root = ET.fromstring(drawing_to_svg(d, decimals=4))
    dtext = root.find("svg:g/svg:path", NS).get("d")
    assert dtext.endswith("Z") == closed
    nums = np.array(
        [
            float(v)
            for v in dtext.replace("M", " ")
            .replace("L", " ")
            .replace("Z", " ")
            .replace(",", " ")
            .split()
        ]
    ).reshape(-1, 2)
    np.testing.assert_allclose(nums, pts, atol=5.1e-5)


def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        p = shutil.which(name)
        if p:
            return p
    return None


@pytest.mark.skipif(_browser() is None, reason="no headless Chromium/Chrome on this machine")
def test_renders_in_browser(drawing, tmp_path):
    from PIL import Image

    svg = write_svg(drawing, tmp_path / "out.svg")
    png = tmp_path / "shot.png"
    subprocess.run(
        [
            _browser(),
            "--headless",
            "--disable-gpu",
            "--no-sandbox",
            f"--screenshot={png}",
            "--window-size=600,400",
            svg.as_uri(),
        ],
        check=True,
        timeout=60,
        capture_output=True,
    )
    im = np.asarray(Image.open(png).convert("RGB"))
    assert (im.min(axis=2) < 200).mean() > 0.001  # some ink, not a blank page
