from __future__ import annotations

import itertools

import numpy as np
import pytest

from tspbot.cell import Rect, count_base_moves, load_cell, place, plan_regions, reachability_map
from tspbot.cell.reach import get_robot
from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import ReachabilityError
from tspbot.geometry import inv_pose



def _drawing(w: float, h: float, *, layers: int = 4, strokes: int = 4, n: int = 12, seed: int = 0) -> Drawing:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(layers):
        ss = [Stroke(rng.random((n, 2)) * [w, h]) for _ in range(strokes)]
        out.append(Layer(Pen(f"pen{k}", f"#{(40 * k) % 256:02x}2080"), ss))
    return Drawing(w, h, out)


@pytest.fixture(scope="module")
def dual():
    return load_cell("dual-ur5e")


@pytest.fixture(scope="module")
def dual_map(dual):
    return reachability_map(dual, resolution_m=0.02)


def _check_poses_reachable(placement, cell, *, every: int = 1) -> int:
    """Every planned pose: IK solution whose FK is that pose; returns how many were checked."""
    n = 0
    for arm in placement.arms:
        rob = get_robot(arm.model, arm.tcp_m)
        for pw in arm.pens:
            for s in pw.strokes:
                world_c = cell.canvas.to_world(s.canvas_mm)
                base = arm.region_bases[s.region]
                for k in range(0, len(s.poses), every):
                    p = s.poses[k]
                    # Pose = the canvas point, pen perpendicular to the canvas, into it.
                    np.testing.assert_allclose((base @ p)[:3, 3], world_c[k], atol=1e-12)
                    np.testing.assert_allclose((base @ p)[:3, 2], -cell.canvas.normal, atol=1e-12)
                    sols = rob.ik(p, free_yaw=True)
                    assert len(sols), f"pose {k} of a stroke of {pw.pen.name} unreachable"
                    t = rob.fk(sols[0])
                    assert np.linalg.norm(t[:3, 3] - p[:3, 3]) < 1e-5
                    assert np.arccos(np.clip(t[:3, 2] @ p[:3, 2], -1, 1)) < 1e-4
                    assert np.all(sols[0] >= rob.lower - 1e-9)
                    assert np.all(sols[0] <= rob.upper + 1e-9)
                    n += 1
    return n


def test_dual_shared_every_pose_reachable(dual, dual_map):
    d = _drawing(315.0, 250.0, strokes=2, n=6)
    pl = place(d, dual, reach=dual_map, step_mm=6.0)
    assert pl.mode == "shared"
    assert len(pl.regions) == 1
    c = pl.canvas
    assert c.w / c.h == pytest.approx(315 / 250)
    assert pl.scale == pytest.approx(c.w / 315.0)
    # Each pen goes to the arm holding its dock, with the dock pose in that arm's base frame.
    for arm in pl.arms:
        for pw in arm.pens:
            assert pw.dock is not None
            assert pw.dock.arm == arm.name
            np.testing.assert_allclose(arm.base @ pw.dock_pose, pw.dock.pose, atol=1e-12)
            for s in pw.strokes:
                assert c.contains(s.canvas_mm, tol=1e-9).all()
    assert _check_poses_reachable(pl, dual) == pl.report["n_poses"]
    rep = pl.report
    assert rep["cell"] == "dual-ur5e"
    assert rep["canvas_mm"] == pytest.approx(c.as_list())
    assert rep["regions"][0]["rect_mm"] == pytest.approx(c.as_list())
    assert rep["reachable_area_m2"] > 0
    # Lift poses: pen raised along the canvas normal.
    s = pl.arms[0].pens[0].strokes[0]
    up = s.lifted(pl.lift_mm)
    n_base = inv_pose(pl.arms[0].base)[:3, :3] @ dual.canvas.normal
    np.testing.assert_allclose((up[:, :3, 3] - s.poses[:, :3, 3]) @ n_base, 0.010, atol=1e-12)


def test_strokes_sampled_and_mapped(dual, dual_map):
    # One straight stroke: its samples follow the segment at <= step spacing, scaled onto the canvas.
    d = Drawing(100.0, 50.0, [Layer(Pen("k", "#000000"), [Stroke([[0.0, 0.0], [100.0, 50.0]])])])
    pl = place(d, dual, reach=dual_map, canvas=Rect(400.0, 100.0, 200.0, 100.0), step_mm=2.0)
    assert pl.scale == pytest.approx(2.0)
    (s,) = pl.arms[0].pens[0].strokes
    # mirrored in y within the canvas rectangle on the table (the drawing reads right from the pen's
    # side, see test_handedness.py): drawing (0, 0) is canvas (400, 100 + 100), (100, 50) is (600, 100)
    assert dual.canvas.mirror_axis == "y"
    np.testing.assert_allclose(s.canvas_mm[0], [400.0, 200.0])
    np.testing.assert_allclose(s.canvas_mm[-1], [600.0, 100.0])
    gaps = np.hypot(*np.diff(s.canvas_mm, axis=0).T)
    assert gaps.max() <= 2.0 + 1e-9
    assert gaps.min() > 1.0


def test_empty_layers_and_json(dual, dual_map):
    import json

    d = Drawing(100.0, 80.0, [Layer(Pen("a", "#000000"), []), Layer(Pen("b", "#ff0000"), [])])
    pl = place(d, dual, reach=dual_map)
    assert pl.report["n_poses"] == 0
    assert all(not a.pens for a in pl.arms)
    json.dumps(pl.report)


def test_unreachable_canvas_error(dual, dual_map):
    d = _drawing(400.0, 300.0, layers=1, strokes=1)
    with pytest.raises(ReachabilityError) as e:
        place(d, dual, reach=dual_map, canvas=(900.0, 700.0))
    msg = str(e.value)
    assert "dual-ur5e" in msg
    assert "can draw at most" in msg
    assert " mm at (" in msg
    with pytest.raises(ReachabilityError, match="can draw at most"):
        place(d, dual, reach=dual_map, canvas=Rect(0.0, 600.0, 300.0, 100.0))


def test_split_mode_draws_larger(dual, dual_map):
    d = _drawing(400.0, 300.0, layers=2, strokes=3, n=8, seed=2)
    shared = place(d, dual, reach=dual_map, step_mm=8.0)
    split = place(d, dual, reach=dual_map, step_mm=8.0, mode="split")
    assert split.canvas.area_mm2 > shared.canvas.area_mm2
    assert _check_poses_reachable(split, dual, every=4) > 0
    # Hand-overs share their cut point, so each stroke's pieces stitch back together.
    pieces: dict[tuple[int, int], list] = {}
    for arm in split.arms:
        for pw in arm.pens:
            for s in pw.strokes:
                pieces.setdefault((s.layer, s.stroke), []).append(s)
    assert split.report["handovers"] > 0
    for ps in pieces.values():
        if len(ps) > 1 and split.report["max_gap_mm"] == 0:
            ends = {tuple(p.canvas_mm[-1]) for p in ps}
            starts = {tuple(p.canvas_mm[0]) for p in ps}
            assert len(ends & starts) >= 1


def test_mobile_ewu_regions():
    cell = load_cell("mobile-iiwa")
    regions = plan_regions(cell, 3600.0, 400.0, resolution_m=0.02)
    n = len(regions)
    assert 4 <= n <= 12
    assert count_base_moves(regions) == n - 1
    # Regions tile the canvas exactly once.
    assert sum(r.rect.area_mm2 for r in regions) == pytest.approx(3600.0 * 400.0)
    xs = sorted((r.rect.x, r.rect.x1) for r in regions)
    assert xs[0][0] == pytest.approx(0.0)
    assert xs[-1][1] == pytest.approx(3600.0)
    for (_, a1), (b0, _) in itertools.pairwise(xs):
        assert a1 == b0
    # Boustrophedon on one row: left to right, the base moves along the wall only.
    assert [r.col for r in regions] == list(range(n))
    z = [r.bases["arm"][2, 3] for r in regions]
    y = [r.bases["arm"][1, 3] for r in regions]
    assert np.ptp(z) == 0
    assert np.ptp(y) == 0
    # Too tall for the arm on a wall: clear error.
    with pytest.raises(ReachabilityError, match="can draw at most"):
        plan_regions(cell, 3600.0, 1300.0, resolution_m=0.02)


def test_mobile_place_reachable_and_stitched():
    cell = load_cell("mobile-iiwa")
    d = _drawing(1500.0, 300.0, layers=1, strokes=3, n=8, seed=5)
    pl = place(d, cell, step_mm=10.0, resolution_m=0.02)
    assert len(pl.regions) >= 2
    assert pl.report["base_moves"] == len(pl.regions) - 1
    assert _check_poses_reachable(pl, cell, every=3) > 0
    # Pieces of each source stroke, in order, rebuild it with the cut points shared exactly.
    (arm,) = pl.arms
    by_stroke: dict[int, list] = {}
    for s in arm.pens[0].strokes:
        by_stroke.setdefault(s.stroke, []).append(s)
        assert pl.regions[s.region].rect.contains(s.canvas_mm, tol=1e-9).all()
    for ps in by_stroke.values():
        ps.sort(key=lambda s: s.piece)
        for a, b in itertools.pairwise(ps):
            assert np.array_equal(a.canvas_mm[-1], b.canvas_mm[0])


def test_origin_centres_a_drawing_of_another_aspect(dual):
    """canvas point = origin_mm + scale * (x, h - y) on the table (mirrored in y, see
    test_handedness.py), also when the drawing is centred in a canvas of another aspect (the
    simulation replays against this mapping, ``Placement.to_canvas``)."""
    d = Drawing(300.0, 100.0, [Layer(Pen("k", "#000000"), [Stroke(np.array([[0.0, 0.0], [300.0, 100.0]]))])])
    p = place(d, dual, canvas=(300.0, 300.0))
    x0, y0 = p.origin_mm
    s = p.scale
    assert s == pytest.approx(1.0)
    assert (x0, y0) == pytest.approx((p.canvas.x, p.canvas.y + 100.0))  # centred: 100 mm above and below
    assert p.drawing_rect.as_list() == pytest.approx([x0, y0, 300.0 * s, 100.0 * s])
    pts = np.vstack([st.canvas_mm for a in p.arms for pw in a.pens for st in pw.strokes])
    assert pts.min(axis=0) == pytest.approx([x0, y0], abs=1e-6)
    assert pts.max(axis=0) == pytest.approx([x0 + 300.0 * s, y0 + 100.0 * s], abs=1e-6)
    # the stroke runs from the drawing's top-left to its bottom-right: canvas y decreases along it
    first = min((st for a in p.arms for pw in a.pens for st in pw.strokes), key=lambda st: st.piece)
    assert first.canvas_mm[0] == pytest.approx([x0, y0 + 100.0 * s], abs=1e-6)
    np.testing.assert_allclose(p.to_canvas([[0.0, 0.0], [300.0, 100.0]]),
                               [[x0, y0 + 100.0 * s], [x0 + 300.0 * s, y0]], atol=1e-9)
    np.testing.assert_allclose(p.to_drawing(pts), np.column_stack([(pts[:, 0] - x0) / s,
                                                                    100.0 - (pts[:, 1] - y0) / s]), atol=1e-9)
