"""A drawing that fills its canvas edge to edge plans on every preset cell (issue 26).

Its smoothed curve used to swing up to ~0.5 mm past the canvas edges (control points ~1 mm), and the
placement refused it ("point (...) mm lies outside the regions"). The drawing is made by the path stage
with the defaults ``tspbot art`` uses, saved like ``tspbot art`` saves it, and planned through
:func:`tspbot.pipeline.plan`, what ``tspbot plan`` runs: placement, motion, the validation and
collision gates, the simulated-coverage gate, and the checks of every exported stream.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.path import optimize_path, sample_chain
from tspbot.pipeline import MIN_COVERAGE, plan
from tspbot.tour import solve_tour

# (cell, canvas mm): the mobile canvas is wider than one base position reaches (several regions)
CELLS = [("dual-ur5e", (300.0, 200.0)), ("mobile-iiwa", (1200.0, 150.0))]


def canvas_filling_drawing(w: float, h: float, n: int = 120, seed: int = 5) -> Drawing:
    """One pen, one closed tour through ``n`` seeded points of a w x h mm canvas, a sixth of them on its
    edges and one in each corner."""
    rng = np.random.default_rng(seed)
    p = np.clip(rng.random((n, 2)) * [w * 1.04, h * 1.04] - [w * 0.02, h * 0.02], 0.0, [w, h])
    p[:4] = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]
    tour = p[solve_tour(p, seed=seed, closed=True, max_kicks=n).order]
    path = optimize_path(tour, closed=True)  # the defaults of `tspbot art`
    return Drawing(w, h, [Layer(Pen("black", "#000000", 0.5), [Stroke(path.points, path.beziers, closed=True)])])


@pytest.mark.parametrize("cell, size", CELLS, ids=[c for c, _ in CELLS])
def test_canvas_filling_drawing_plans_on_every_cell(cell, size, tmp_path):
    w, h = size
    drawing = canvas_filling_drawing(w, h)
    stroke = drawing.layers[0].strokes[0]
    art = tmp_path / "art"
    drawing.save(art)
    out = tmp_path / "plan"
    files = plan(art, cell, out, animate=False)
    # it does fill the canvas (the curve comes within 1.5 mm of every edge: d_eps + max_deviation, and
    # a rounded corner's share) and stays on it
    curve = sample_chain(stroke.beziers, 0.05)
    lo, hi = curve.min(axis=0), curve.max(axis=0)
    assert np.all(lo <= 1.5)
    assert np.all(hi >= np.array(size) - 1.5)
    assert np.all(lo >= -1e-9)
    assert np.all(hi <= np.array(size) + 1e-9)
    report = json.loads(files["report"].read_text())["plan"]
    assert report["validation"]["ok"] is True
    assert report["simulation"]["deviation"]["coverage"] >= MIN_COVERAGE
    assert report["canvas_mm"][-2:] == pytest.approx([w, h])
    if cell == "mobile-iiwa":
        assert report["regions_count"] >= 2  # the curve crosses seams between base positions too
    assert any((out / "trajectories").glob("*.csv"))
