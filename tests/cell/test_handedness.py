"""The robots draw the drawing as it reads, not its mirror image.

The canvas frame (:class:`tspbot.cell.CanvasPlane`) is a proper rotation with x along the canvas, y
down the drawing and z out of the surface towards the pen. Seen from the pen's side (z towards the
eye), such a frame has x to the viewer's *left* when y runs down, so the drawing cannot go onto it as
``origin + scale · (x, y)``: that is its mirror image. These tests place a drawing with three marked
corners on each preset cell, map the placed points to the world and look at them from the pen's
side: viewer's right ``r`` and up ``u`` in the surface with ``r × u = normal``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tspbot.cell import list_presets, load_cell, place
from tspbot.drawing import Drawing, Layer, Pen, Stroke

W, H = 120.0, 80.0
# one short stroke at each of three corners: top-left, top-right, bottom-left (drawing mm, y down)
CORNERS = {"top_left": (10.0, 10.0), "top_right": (110.0, 10.0), "bottom_left": (10.0, 70.0)}

# Per preset: the viewer's up direction in the world for the person the drawing is meant for
# (the wall cell: someone standing behind the robot, facing the wall; the table cell: someone
# standing behind the arms, looking across the table, for whom the drawing's top is the far edge).
VIEWER_UP = {"mobile-iiwa": np.array([0.0, 0.0, 1.0]), "dual-ur5e": np.array([0.0, 1.0, 0.0])}


def _drawing() -> Drawing:
    strokes = [Stroke(np.array([[x - 2.0, y], [x + 2.0, y]])) for x, y in CORNERS.values()]
    return Drawing(W, H, [Layer(Pen("k", "#000000", 0.5), strokes)])


@pytest.fixture(scope="module", params=sorted(VIEWER_UP))
def placed(request):
    cell = load_cell(request.param)
    kw = {"canvas": (W, H)} if not cell.is_mobile else {}
    pl = place(_drawing(), cell, resolution_m=0.02, **kw)
    world = {}
    for arm in pl.arms:
        for pw in arm.pens:
            for s in pw.strokes:
                world.setdefault(s.stroke, []).append(cell.canvas.to_world(s.canvas_mm))
    names = list(CORNERS)
    pts = {names[k]: np.vstack(v).mean(axis=0) for k, v in world.items()}
    assert set(pts) == set(CORNERS)
    return request.param, cell, pl, pts


def test_presets_covered():
    assert set(VIEWER_UP) == set(list_presets())


def test_not_mirrored_seen_from_the_pen(placed):
    """Drawing x × drawing up = the surface normal: any viewer on the pen's side sees it unmirrored."""
    _name, cell, _pl, p = placed
    x_dir = p["top_right"] - p["top_left"]
    up_dir = p["top_left"] - p["bottom_left"]
    n = cell.canvas.normal
    # on the surface
    assert abs(x_dir @ n) < 1e-9
    assert abs(up_dir @ n) < 1e-9
    orient = np.cross(x_dir, up_dir) @ n / (np.linalg.norm(x_dir) * np.linalg.norm(up_dir))
    assert orient == pytest.approx(1.0, abs=1e-9), "the drawing lands mirrored on the canvas"


def test_reads_upright_for_its_viewer(placed):
    """Projected on (r, u) for the cell's viewer: drawing x along r, drawing y (down) along -u, and
    the top-left corner at the viewer's top-left."""
    name, cell, _pl, p = placed
    n = cell.canvas.normal
    u = VIEWER_UP[name] - (VIEWER_UP[name] @ n) * n
    u /= np.linalg.norm(u)
    r = np.cross(u, n)
    np.testing.assert_allclose(np.cross(r, u), n, atol=1e-12)
    view = {k: np.array([v @ r, v @ u]) for k, v in p.items()}
    x_dir = view["top_right"] - view["top_left"]
    down_dir = view["bottom_left"] - view["top_left"]
    np.testing.assert_allclose(x_dir / np.linalg.norm(x_dir), [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(down_dir / np.linalg.norm(down_dir), [0.0, -1.0], atol=1e-9)
    tl = view["top_left"]
    assert all(tl[0] < v[0] + 1e-9 and tl[1] > v[1] - 1e-9 for v in view.values())


def test_placement_maps_both_ways(placed):
    """``to_canvas`` is the mapping the strokes went through; ``to_drawing`` undoes it; the drawing
    keeps its rectangle on the canvas."""
    _name, _cell, pl, _p = placed
    corners = np.array([[0.0, 0.0], [W, 0.0], [0.0, H], [W, H], [37.0, 21.0]])
    c = pl.to_canvas(corners)
    np.testing.assert_allclose(pl.to_drawing(c), corners, atol=1e-9)
    rect = pl.drawing_rect
    assert c[:, 0].min() == pytest.approx(rect.x)
    assert c[:, 0].max() == pytest.approx(rect.x + rect.w)
    assert c[:, 1].min() == pytest.approx(rect.y)
    assert c[:, 1].max() == pytest.approx(rect.y + rect.h)
    assert rect.w == pytest.approx(W * pl.scale)
    assert rect.h == pytest.approx(H * pl.scale)
    pts = np.vstack([s.canvas_mm for a in pl.arms for pw in a.pens for s in pw.strokes])
    back = pl.to_drawing(pts)
    d = np.min([np.hypot(*(back - np.array(xy)).T) for xy in CORNERS.values()], axis=0)
    assert d.max() <= 2.0 + 1e-9  # every placed point lies on one of the three marks
