"""End to end at small N on the bundled sample: the foundation issue's contract."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from importlib import resources

import numpy as np
import pytest
from click.testing import CliRunner

from tspbot.cli import main
from tspbot.drawing import Drawing
from tspbot.errors import ParameterError
from tspbot.pipeline import ArtOptions, art

SAMPLE = resources.files("tspbot") / "data" / "starry_night_576x448.jpg"
N = 1500


@pytest.fixture(scope="module")
def art_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("art")
    r = CliRunner().invoke(main, ["art", str(SAMPLE), "-o", str(out), "--points", str(N),
                                  "--seed", "7", "-q"], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return out


def test_outputs_exist(art_dir):
    for name in ("art.svg", "preview.png", "drawing.json", "drawing.npz", "report.json"):
        assert (art_dir / name).is_file(), name
    assert not list(art_dir.glob("*.part"))


def test_report_fields(art_dir):
    rep = json.loads((art_dir / "report.json").read_text())
    for key in ("version", "input", "parameters", "canvas_mm", "layers", "totals"):
        assert key in rep
    assert rep["canvas_mm"][0] == pytest.approx(315.0)
    assert len(rep["layers"]) >= 1
    for layer in rep["layers"]:
        for key in ("pen", "color", "points", "stipple_s", "tsp_s", "tour_length_mm",
                    "points_after_simplify"):
            assert key in layer, key
        assert layer["color"].startswith("#")
        assert len(layer["color"]) == 7
    tot = rep["totals"]
    assert tot["points"] == sum(layer["points"] for layer in rep["layers"])
    assert abs(tot["points"] - N) <= 0.1 * N
    assert tot["points_after_simplify"] <= tot["points"]


def test_svg_parses_with_one_layer_per_pen(art_dir):
    root = ET.parse(art_dir / "art.svg").getroot()
    ns = {"svg": "http://www.w3.org/2000/svg",
          "inkscape": "http://www.inkscape.org/namespaces/inkscape"}
    groups = root.findall("svg:g", ns)
    drawing = Drawing.load(art_dir)
    assert len(groups) == len(drawing.layers)
    assert root.get("width").endswith("mm")


def test_every_tour_visits_each_stipple_once():
    res = art(SAMPLE, ArtOptions(points=800, tsp_time=0.5, seed=3))
    assert len(res.tours_mm) == len(res.stipples_px)
    for pts_px, tour in zip(res.stipples_px, res.tours_mm, strict=True):
        pts_mm = pts_px * res.scale_mm_per_px + np.asarray(res.offset_mm)
        assert len(tour) == len(pts_mm)
        a = np.lexsort(pts_mm.T)
        b = np.lexsort(tour.T)
        assert np.array_equal(pts_mm[a], tour[b])  # the same multiset of points: a permutation


def test_same_seed_same_output():
    a = art(SAMPLE, ArtOptions(points=600, seed=11, tsp_kicks_per_point=5))
    # the same, with the pens' tours solved at once by worker processes
    b = art(SAMPLE, ArtOptions(points=600, seed=11, tsp_kicks_per_point=5, workers=2))
    assert len(a.drawing.layers) >= 2
    for la, lb in zip(a.drawing.layers, b.drawing.layers, strict=True):
        assert np.array_equal(la.strokes[0].points, lb.strokes[0].points)
    with pytest.raises(ParameterError, match="--workers"):
        art(SAMPLE, ArtOptions(points=600, workers=0))
    with pytest.raises(ParameterError, match="--scheduler"):
        art(SAMPLE, ArtOptions(points=600, scheduler="somewhere"))


def test_preview_resolution_is_chosen_for_the_canvas():
    from tspbot.pipeline import PREVIEW_MAX_PIXELS, preview_dpi

    assert preview_dpi((315.0, 250.0)) == 150.0
    dpi = preview_dpi((3600.0, 1000.0))
    px = (3600 / 25.4 * dpi) * (1000 / 25.4 * dpi)
    assert dpi < 150
    assert px == pytest.approx(PREVIEW_MAX_PIXELS, rel=1e-9)


def test_work_pixels_have_a_range():
    from tspbot.pipeline import MAX_WORK_PIXELS, ArtOptions

    ArtOptions(max_work_pixels=MAX_WORK_PIXELS).check()
    for bad in (0, MAX_WORK_PIXELS + 1):
        with pytest.raises(ParameterError, match="--work-mp"):
            ArtOptions(max_work_pixels=bad).check()
