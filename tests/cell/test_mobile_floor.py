from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from tspbot.cell import count_base_moves, load_cell, movable_axes, parse_cell, place, plan_regions
from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ReachabilityError


FLOOR = """
name = "floor-iiwa"
[tool]
tcp = 0.18
[canvas]
xyz = [0.0, 0.0, 0.0]
rpy_deg = [0.0, 0.0, 0.0]
max_size_mm = [4000.0, 3000.0]
[[robots]]
name = "arm"
model = "iiwa7"
xyz = [-0.3, 0.5, 0.36]
rpy_deg = [0.0, 0.0, 0.0]
mobile = true
[mobile_base]
type = "clearpath-ridgeback"
standoff_m = 0.36
x_limits_m = [-2.0, 6.0]
y_limits_m = [-2.0, 5.0]
"""


@pytest.fixture(scope="module")
def floor():
    return parse_cell(FLOOR, source="floor.toml")


def test_floor_boustrophedon(floor):
    assert movable_axes(floor) == (True, True)
    regions = plan_regions(floor, 2000.0, 1500.0, resolution_m=0.03)
    rows = max(r.row for r in regions) + 1
    cols = max(r.col for r in regions) + 1
    assert len(regions) == rows * cols
    assert rows >= 2
    assert cols >= 2
    assert sum(r.rect.area_mm2 for r in regions) == pytest.approx(2000.0 * 1500.0)
    # Snake order: each next region shares an edge with the previous one.
    for a, b in itertools.pairwise(regions):
        assert abs(a.row - b.row) + abs(a.col - b.col) == 1
    assert [r.col for r in regions[:cols]] == list(range(cols))
    assert [r.col for r in regions[cols:2 * cols]] == list(range(cols - 1, -1, -1))
    assert count_base_moves(regions) == len(regions) - 1
    # The base stays at its height; it only translates in the floor plane.
    assert np.ptp([r.bases["arm"][2, 3] for r in regions]) == 0
    # Tiles are disjoint: pairwise overlap area 0.
    for i, a in enumerate(regions):
        for b in regions[i + 1:]:
            ox = min(a.rect.x1, b.rect.x1) - max(a.rect.x, b.rect.x)
            oy = min(a.rect.y1, b.rect.y1) - max(a.rect.y, b.rect.y)
            assert min(ox, oy) <= 1e-9


def test_floor_place_bezier_and_report(floor):
    # A Bezier stroke crossing several regions: sampled along the curve, cut, each piece reachable.
    b = np.array([[[50.0, 50.0], [900.0, 0.0], [1100.0, 1400.0], [1950.0, 1450.0]]])
    d = Drawing(2000.0, 1500.0, [Layer(Pen("k", "#000000"), [Stroke(b[0, [0, 3]], b)])])
    pl = place(d, floor, step_mm=20.0, resolution_m=0.03)
    rep = pl.report
    assert rep["n_regions"] == len(pl.regions) >= 4
    assert rep["base_moves"] == len(pl.regions) - 1
    json.dumps(rep)  # report.json-ready
    strokes = pl.arms[0].pens[0].strokes
    assert len({s.region for s in strokes}) >= 2
    pts = pl.to_drawing(np.vstack([s.canvas_mm for s in sorted(strokes, key=lambda s: s.piece)]))
    # Samples, mapped back to drawing mm, lie on the Bezier curve (dense check against the curve).
    t = np.linspace(0, 1, 20001)[:, None]
    curve = (1 - t) ** 3 * b[0, 0] + 3 * (1 - t) ** 2 * t * b[0, 1] + 3 * (1 - t) * t ** 2 * b[0, 2] + t ** 3 * b[0, 3]
    dist = np.min(np.linalg.norm(pts[:, None, :] - curve[None, ::10, :], axis=2), axis=1)
    assert dist.max() < 1.0
    for s in strokes:
        assert pl.regions[s.region].rect.contains(s.canvas_mm, tol=1e-9).all()


def test_static_cell_regions_and_errors():
    dual = load_cell("dual-ur5e")
    (r,) = plan_regions(dual, 300.0, 200.0, resolution_m=0.02)
    assert r.rect.w == pytest.approx(300.0)
    assert r.rect.h == pytest.approx(200.0)
    with pytest.raises(ReachabilityError, match=r"without a mobile base.*can draw at most"):
        plan_regions(dual, 2000.0, 200.0, resolution_m=0.02)


def test_standoff_search_reduces_regions():
    cell = load_cell("mobile-iiwa")
    nominal = plan_regions(cell, 3600.0, 400.0, resolution_m=0.02)
    searched = plan_regions(cell, 3600.0, 400.0, resolution_m=0.02,
                            standoffs_m=[0.62, 0.70, 0.75, 0.80])
    assert len(searched) <= len(nominal)
    d = [float(np.dot(r.bases["arm"][:3, 3] - cell.canvas.pose[:3, 3], cell.canvas.normal)) for r in searched]
    assert np.ptp(d) < 1e-12
    assert min(abs(x - s) for x in d for s in (0.62, 0.70, 0.75, 0.80)) < 1e-9
