from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ParameterError
from tspbot.sim._raster import multiply_layers
from tspbot.sim.render import render_drawing, render_traces, write_png


def cross(width=1.0):
    return Drawing(
        100,
        50,
        [
            Layer(Pen("cyan", "#00ffff", width), [Stroke([[10, 25], [90, 25]])]),
            Layer(Pen("yellow", "#ffff00", width), [Stroke([[50, 5], [50, 45]])]),
        ],
    )


def test_shape_and_paper():
    im = render_drawing(cross(), dpi=254)  # 10 px/mm
    assert im.shape == (500, 1000, 3)
    assert im.dtype == np.uint8
    assert (im[5, 5] == 255).all()
    assert (im[-3, -3] == 255).all()


def test_colours_and_subtractive_overlap():
    im = render_drawing(cross(), px_per_mm=10).astype(int)
    assert list(im[250, 200]) == [0, 255, 255]  # cyan line
    assert list(im[100, 500]) == [255, 255, 0]  # yellow line
    assert list(im[250, 500]) == [0, 255, 0]  # cyan over yellow: green
    # ink only within the pen width (1 mm = 10 px): rows 245..255 for the cyan line
    col = im[:, 200, 0]
    dark = np.flatnonzero(col < 128)
    assert dark.min() >= 243
    assert dark.max() <= 256
    assert 8 <= len(dark) <= 12


def test_width_scales_ink_and_round_caps():
    thin = render_drawing(cross(0.5), px_per_mm=8)
    thick = render_drawing(cross(2.0), px_per_mm=8)
    def ink(im):
        return float((255 - im.astype(float)).sum())
    assert 3.0 < ink(thick) / ink(thin) < 4.5
    # a single-point stroke draws a round dot of the pen width
    d = Drawing(20, 20, [Layer(Pen("k", "#000000", 4.0), [Stroke([[10, 10]])])])
    im = render_drawing(d, px_per_mm=10)[..., 0]
    area = float((255 - im.astype(float)).sum() / 255) / 100  # mm²
    assert area == pytest.approx(np.pi * 4, rel=0.05)


def test_bezier_strokes_are_curves():
    bz = np.array([[[10, 40], [10, 0], [50, 0], [50, 40]]], float)
    d = Drawing(60, 50, [Layer(Pen("k", "#000000", 0.5), [Stroke(bz[0, [0, 3]], bz)])])
    im = render_drawing(d, px_per_mm=10)[..., 0]
    assert im[100, 300] < 255 - 50 or im[95:106, 300].min() < 100  # the apex (30, 10) is inked
    assert im[400, 300] == 255  # the chord (y = 40) is not


def test_multiply_reference():
    a = np.array([[0.0, 0.5, 1.0]], dtype=np.float32)
    out = multiply_layers([a, a], [(0.0, 1.0, 1.0), (1.0, 1.0, 0.0)])
    np.testing.assert_allclose(out[0, 2], [0, 1, 0])
    np.testing.assert_allclose(out[0, 1], [0.5, 1, 0.5])
    np.testing.assert_allclose(out[0, 0], [1, 1, 1])


def test_traces_and_errors(tmp_path):
    im = render_traces(
        [(Pen("m", "#ff00ff", 1.0), [np.array([[0, 5], [20, 5]])])], 20, 10, px_per_mm=5
    )
    assert list(im[25, 50]) == [255, 0, 255]
    with pytest.raises(ParameterError):
        render_drawing(cross(), dpi=100, px_per_mm=2)
    with pytest.raises(ParameterError):
        render_drawing(cross(), dpi=-1)
    p = write_png(im, tmp_path / "x.png")
    np.testing.assert_array_equal(np.asarray(Image.open(p)), im)
    with pytest.raises(ParameterError):
        write_png(im.astype(float), tmp_path / "y.png")


def test_render_dispatch():
    from tspbot.sim import render

    d = cross()
    np.testing.assert_array_equal(render(d, px_per_mm=3), render_drawing(d, px_per_mm=3))
    traces = {"cyan": [np.array([[10.0, 25.0], [90.0, 25.0]])]}
    im = render(traces, drawing=d, px_per_mm=3)
    assert list(im[75, 150]) == [0, 255, 255]
    assert list(im[30, 150]) == [255, 255, 255]
    with pytest.raises(ParameterError, match="orange"):
        render({"orange": []}, drawing=d)
