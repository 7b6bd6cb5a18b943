"""Runs of bounded length: cut at joints, the drawn curve unchanged."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ParameterError
from tspbot.path import optimize_path, sample_chain
from tspbot.path.split import split_drawing, split_stroke


def _tour_stroke(n: int = 400, seed: int = 0) -> Stroke:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.random(n)) * 2 * np.pi
    pts = np.column_stack([100 + 60 * np.cos(t), 80 + 40 * np.sin(3 * t)]) + rng.normal(0, 0.5, (n, 2))
    res = optimize_path(pts, closed=True)
    return Stroke(res.points, res.beziers, closed=True)


def _length(s: Stroke) -> float:
    return s.length_mm(0.05)


def test_runs_are_bounded_and_redraw_the_same_curve():
    s = _tour_stroke()
    runs = split_stroke(s, 100.0)
    assert len(runs) > 3
    assert all(not r.closed for r in runs)
    seg_max = max(_length(Stroke(b[[0, 3]], b[None])) for b in s.beziers)  # one segment may not split
    assert all(_length(r) <= 100.0 + seg_max for r in runs)
    assert all(_length(r) <= 100.0 * 1.001 or len(r.beziers) == 1 for r in runs)
    # consecutive runs meet, the first starts and the last ends where the closed stroke does
    for a, b in itertools.pairwise(runs):
        np.testing.assert_array_equal(a.beziers[-1, 3], b.beziers[0, 0])
    np.testing.assert_array_equal(runs[0].beziers[0, 0], s.beziers[0, 0])
    np.testing.assert_array_equal(runs[-1].beziers[-1, 3], s.beziers[-1, 3])
    # the same segments, in order: the pen draws exactly the same curve
    np.testing.assert_array_equal(np.vstack([r.beziers for r in runs]), s.beziers)
    assert sum(_length(r) for r in runs) == pytest.approx(_length(s), rel=1e-9)
    np.testing.assert_allclose(np.vstack([sample_chain(r.beziers, 0.5) for r in runs])[[0, -1]],
                               sample_chain(s.beziers, 0.5)[[0, -1]])


def test_closed_polyline_keeps_its_closing_edge():
    sq = Stroke(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]), closed=True)
    runs = split_stroke(sq, 15.0)
    pts = np.vstack([runs[0].points] + [r.points[1:] for r in runs[1:]])
    np.testing.assert_array_equal(pts, [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]])
    assert [len(r.points) for r in runs] == [2, 2, 2, 2]  # 10 mm edges, 15 mm runs: one edge each
    assert sum(_length(r) for r in runs) == pytest.approx(40.0)


def test_short_strokes_and_whole_drawings():
    s = _tour_stroke(60, seed=2)
    assert split_stroke(s, 1e6) == [s]
    d = Drawing(200, 160, [Layer(Pen("k", "#000000"), [s]), Layer(Pen("c", "#00a0e0"), [_tour_stroke()])])
    out = split_drawing(d, 80.0)
    assert [la.pen.name for la in out.layers] == ["k", "c"]
    assert out.metadata["max_run_mm"] == 80.0
    for a, b in zip(d.layers, out.layers, strict=True):
        assert sum(_length(r) for r in b.strokes) == pytest.approx(sum(_length(r) for r in a.strokes))
    with pytest.raises(ParameterError):
        split_stroke(s, 0.0)
