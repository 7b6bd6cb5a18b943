from __future__ import annotations

import json

import numpy as np
import pytest

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import InputError, ParameterError


def _drawing(seed: int = 3) -> Drawing:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 100, size=(50, 2))
    bz = rng.uniform(0, 100, size=(7, 4, 2))
    bz[1:, 0] = bz[:-1, 3]
    return Drawing(120.0, 80.5, [
        Layer(Pen("cyan", "#00A0E0", 0.3), [Stroke(pts, bz, closed=True)]),
        Layer(Pen("black", "#000000", 0.5), [Stroke(pts[:3]), Stroke(pts[3:9], closed=False)]),
    ], metadata={"source": "x.png"})


def test_save_load_is_lossless(tmp_path):
    d = _drawing()
    d.save(tmp_path)
    back = Drawing.load(tmp_path)
    assert back.size_mm == d.size_mm
    assert back.metadata == d.metadata
    assert [layer.pen for layer in back.layers] == [layer.pen for layer in d.layers]
    for la, lb in zip(d.layers, back.layers, strict=True):
        assert len(la.strokes) == len(lb.strokes)
        for sa, sb in zip(la.strokes, lb.strokes, strict=True):
            assert np.array_equal(sa.points, sb.points)  # bit-exact
            assert sa.closed == sb.closed
            assert (sa.beziers is None) == (sb.beziers is None)
            if sa.beziers is not None:
                assert np.array_equal(sa.beziers, sb.beziers)
    meta = json.loads((tmp_path / "drawing.json").read_text())
    assert meta["canvas_mm"] == [120.0, 80.5]
    assert meta["units"] == "mm"
    assert not list(tmp_path.glob("*.part"))


def test_pen_validation_and_colour():
    assert Pen("c", "#00A0E0").color == "#00a0e0"
    assert Pen("k", "#ff0000").rgb == (1.0, 0.0, 0.0)
    with pytest.raises(ParameterError, match="#rrggbb"):
        Pen("bad", "cyan")
    with pytest.raises(ParameterError, match="width"):
        Pen("w", "#000000", 0.0)
    with pytest.raises(ParameterError, match="name"):
        Pen(" ", "#000000")


def test_drawing_validation():
    with pytest.raises(ParameterError, match="positive"):
        Drawing(0, 10)
    with pytest.raises(ParameterError, match="duplicate"):
        Drawing(10, 10, [Layer(Pen("a", "#000000")), Layer(Pen("a", "#111111"))])


def test_load_errors(tmp_path):
    with pytest.raises(InputError, match="tspbot art"):
        Drawing.load(tmp_path)
    (tmp_path / "drawing.json").write_text("{not json")
    with pytest.raises(InputError, match="cannot read"):
        Drawing.load(tmp_path)


def test_polyline_and_length():
    s = Stroke(np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]), closed=True)
    assert np.allclose(s.polyline()[-1], [0, 0])
    assert s.length_mm() == pytest.approx(12.0)
    assert Stroke(np.zeros((1, 2))).length_mm() == 0.0


def test_bounds():
    d = Drawing(10, 10, [Layer(Pen("a", "#000000"), [Stroke(np.array([[1.0, 2.0], [4.0, 9.0]]))])])
    assert d.bounds() == (1.0, 2.0, 4.0, 9.0)
    assert Drawing(10, 20).bounds() == (0.0, 0.0, 10.0, 20.0)
