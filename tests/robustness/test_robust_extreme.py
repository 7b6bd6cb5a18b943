"""Extreme images through `tspbot art`: a clear result (a drawing, or one clear error line), never a
crash and never a partial output.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from robust_helpers import assert_clean_error, invoke, leftovers, part_files, png_bytes

DEFAULT_WIDTH_MM = 315.0  # the default canvas width (ArtOptions.canvas_mm = None)


def _save(tmp_path: Path, name: str, a: np.ndarray) -> Path:
    p = tmp_path / name
    p.write_bytes(png_bytes(a))
    return p


def _run(img: Path, out: Path, *extra: str):
    r = invoke(["art", img, "-o", out, "-q", "--points", "300", *extra])
    assert "Traceback" not in r.output, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    return r


def _finished(out: Path) -> dict:
    for name in ("art.svg", "preview.png", "drawing.json", "drawing.npz", "report.json"):
        assert (out / name).is_file(), f"{name} missing from a successful run"
    assert part_files(out.parent) == []
    return json.loads((out / "report.json").read_text())


def _points_by_pen(rep: dict) -> dict[str, int]:
    return {la["pen"]: la["points"] for la in rep["layers"]}


def _clear_result(r, out: Path) -> dict | None:
    """Either a finished art directory (its report) or one clean error line and no outputs (None)."""
    if r.exit_code == 0:
        return _finished(out)
    assert_clean_error(r)
    assert leftovers(out) == []
    return None


def test_one_pixel_many_points(tmp_path):
    img = _save(tmp_path, "px.png", np.zeros((1, 1, 3), np.uint8))
    out = tmp_path / "out"
    _clear_result(invoke(["art", img, "-o", out, "-q", "--points", "300"]), out)


def test_one_pixel_one_point():
    """One black pixel, one point: a drawing of one stipple on the black layer.

    (Through the library: writing this drawing's outputs currently takes over a minute, see the
    report of this suite, so the CLI run is left out of the suite's time budget.)
    """
    from tspbot.errors import ParameterError
    from tspbot.pipeline import ArtOptions, art

    # the drawn tone model gives a pen no fewer points than make a line: one point is refused clearly
    with pytest.raises(ParameterError, match="too few for any pen"):
        art(np.zeros((1, 1, 3), np.uint8), ArtOptions(points=1))
    res = art(np.zeros((1, 1, 3), np.uint8), ArtOptions(points=1, tone="legacy"))
    assert res.report["totals"]["points"] == 1
    assert [la.pen.name for la in res.drawing.layers] == ["black"]
    p = res.drawing.layers[0].strokes[0].points
    assert np.all(p >= 0)
    assert np.all(p <= [res.drawing.width_mm, res.drawing.height_mm])


@pytest.mark.parametrize("palette", ["cmyk", "kmeans:2"])
def test_all_white(tmp_path, palette):
    img = _save(tmp_path, "white.png", np.full((16, 16, 3), 255, np.uint8))
    out = tmp_path / "out"
    assert _clear_result(_run(img, out, "--palette", palette), out) is None  # never an empty drawing


def test_fully_transparent_rgba_is_blank_paper(tmp_path):
    """Black pixels with alpha 0 are invisible: nothing may be drawn."""
    a = np.zeros((16, 16, 4), np.uint8)
    img = _save(tmp_path, "clear.png", a)
    out = tmp_path / "out"
    r = _run(img, out)
    assert _clear_result(r, out) is None
    assert_clean_error(r, "no ink")


def test_all_black_uses_only_the_black_pen(tmp_path):
    img = _save(tmp_path, "black.png", np.zeros((16, 16, 3), np.uint8))
    out = tmp_path / "out"
    # GCR puts a neutral in black alone; the drawn tone model (the default) stacks C, M and Y under
    # black where black's lines alone cannot reach the tone (tests/colour/test_tone.py checks that)
    r = _run(img, out, "--tone", "legacy")
    assert r.exit_code == 0, r.output
    by_pen = _points_by_pen(_finished(out))
    assert by_pen.get("black", 0) > 250, by_pen
    assert all(n == 0 for pen, n in by_pen.items() if pen != "black"), by_pen


def test_single_colour(tmp_path):
    """Pure red is magenta + yellow ink: no cyan, no black."""
    a = np.zeros((16, 16, 3), np.uint8)
    a[..., 0] = 255
    img = _save(tmp_path, "red.png", a)
    out = tmp_path / "out"
    r = _run(img, out)
    assert r.exit_code == 0, r.output
    by_pen = _points_by_pen(_finished(out))
    assert by_pen.get("magenta", 0) > 0, by_pen
    assert by_pen.get("yellow", 0) > 0, by_pen
    assert by_pen.get("cyan", 0) == 0, by_pen
    assert by_pen.get("black", 0) == 0, by_pen


def test_single_colour_more_clusters_than_colours(tmp_path):
    a = np.broadcast_to(np.array([30, 60, 200], np.uint8), (12, 12, 3)).copy()
    img = _save(tmp_path, "blue.png", a)
    out = tmp_path / "out"
    rep = _clear_result(_run(img, out, "--palette", "kmeans:4"), out)
    if rep is not None:
        assert rep["totals"]["points"] > 0


@pytest.mark.parametrize("shape", [(1, 500), (500, 1)], ids=["1x500", "500x1"])
def test_extreme_aspect_ratio(tmp_path, shape):
    rng = np.random.default_rng(0)
    img = _save(tmp_path, "strip.png", (rng.random((*shape, 3)) * 255).astype(np.uint8))
    out = tmp_path / "out"
    r = _run(img, out)
    assert r.exit_code == 0, r.output
    rep = _finished(out)
    w, h = rep["canvas_mm"]
    # the default canvas is a sheet of paper, not a 157 m long strip
    assert 0 < w <= DEFAULT_WIDTH_MM + 1e-9, rep["canvas_mm"]
    assert 0 < h <= DEFAULT_WIDTH_MM + 1e-9, rep["canvas_mm"]
    assert rep["totals"]["points"] > 0


def test_sixteen_bit_png(tmp_path):
    rng = np.random.default_rng(2)
    a16 = (rng.random((16, 20, 3)) * 65535).astype(np.uint16)
    img16 = _save(tmp_path, "deep.png", a16)
    img8 = _save(tmp_path, "flat.png", (a16 >> 8).astype(np.uint8))
    from tspbot.imageio import load_image

    np.testing.assert_allclose(load_image(img16), load_image(img8), atol=1.5 / 255)
    out = tmp_path / "out"
    r = _run(img16, out)
    assert r.exit_code == 0, r.output
    rep = _finished(out)
    assert rep["input"]["size_px"] == [20, 16]
    assert rep["totals"]["points"] > 0


def test_sixteen_bit_grey_png(tmp_path):
    a = (np.linspace(0, 65535, 16 * 16).reshape(16, 16)).astype(np.uint16)
    img = tmp_path / "grey16.png"
    Image.fromarray(a).save(img)  # uint16 -> mode I;16
    out = tmp_path / "out"
    r = _run(img, out)
    assert r.exit_code == 0, r.output
    assert _finished(out)["totals"]["points"] > 0
