"""`tspbot plan --from`: planning only what is left draws the same pen-down path as the tail of the
uninterrupted plan (issue 20)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tspbot.cell import load_cell
from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ParameterError
from tspbot.path import optimize_path
from tspbot.path.resume import position_at_length, total_length
from tspbot.path.split import drawing_from, drawing_until
from tspbot.pipeline import _resumed, plan_drawing


def _drawing() -> Drawing:
    t = np.linspace(0, 6 * np.pi, 700)
    r = 6 + 24 * t / t[-1]
    spiral = optimize_path(np.column_stack([60 + r * np.cos(t), 40 + r * np.sin(t)]), closed=False)
    wave = optimize_path(np.column_stack([np.linspace(10, 110, 300),
                                          40 + 25 * np.sin(np.linspace(0, 4 * np.pi, 300))]),
                         closed=False)
    return Drawing(120, 80, [
        Layer(Pen("black", "#000000", 0.5), [Stroke(spiral.points, spiral.beziers)]),
        Layer(Pen("cyan", "#00ffff", 0.5), [Stroke(wave.points, wave.beziers)]),
    ])


def _ink(plan) -> list[np.ndarray]:
    """Pen-tip points of every draw segment (canvas frame, mm), in the order drawn."""
    out = []
    for tr in plan.motion.arms.values():
        for sg in tr.segments:
            if sg.kind == "draw":
                out.append(tr.planned[sg.stroke][:, :2] * 1000.0)
    return out


def test_resumed_plan_draws_the_rest_of_the_uninterrupted_plan():
    d = _drawing()
    cell = load_cell("dual-ur5e")
    pos = position_at_length(d, 0.35 * total_length(d))
    # the cut is inside the spiral
    assert pos.layer == 0
    assert pos.offset_mm > 0
    rest, canvas = _resumed(d, "35%")
    assert canvas is None  # a stroke or share keeps the canvas the user asks for
    assert total_length(rest) == pytest.approx(total_length(drawing_from(d, pos)), rel=1e-9)
    full = plan_drawing(d, cell, simulate=False)
    resumed = plan_drawing(rest, cell, simulate=False)
    head = plan_drawing(drawing_until(d, pos), cell, simulate=False)
    # the planned pen-down paths: head + resumed cover the full plan's path and nothing else
    whole = np.vstack(_ink(full))
    parts = np.vstack(_ink(head) + _ink(resumed))
    assert cKDTree(whole).query(parts)[0].max() < 1.5  # planned paths are sampled ~1 mm apart
    assert cKDTree(parts).query(whole)[0].max() < 1.5
    def ink(ps):
        return sum(float(np.hypot(*np.diff(p, axis=0).T).sum()) for p in ps)

    assert ink(_ink(head)) + ink(_ink(resumed)) == pytest.approx(ink(_ink(full)), rel=0.01)
    assert resumed.motion.total_min < full.motion.total_min


def test_resume_forms_a_plan_refuses():
    d = _drawing()
    with pytest.raises(ParameterError, match=r"stroke .* or a share"):
        _resumed(d, "12:30")
    with pytest.raises(ParameterError, match="nothing is left"):
        _resumed(d, "100%")
    assert [len(layer.strokes) for layer in _resumed(d, "1")[0].layers] == [1]
