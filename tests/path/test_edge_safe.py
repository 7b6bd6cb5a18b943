"""Edge-safe curves: every control point, and so the curve, stays inside the drawing's rectangle.

Tours here touch all four edges (points clamped onto them, corners included), the case in which the
unbounded spline swings out by up to ~1 mm. The curvature and deviation contracts are checked with the
independent samplers of the other path tests.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.errors import ParameterError
from tspbot.path import bezier_curvature, optimize_path, sample_chain, smooth
from tspbot.path._geom import polyline_segments
from tspbot.path.smooth import resolve_bounds

from ._tourgen import _hilbert_index, _window_2opt

KAPPA = 2.0
D_EPS = 0.5
TOL = 1e-9


def _beyond(pts: np.ndarray, box) -> float:
    """How far (mm) any of ``pts`` lies outside ``box`` (xmin, ymin, xmax, ymax); <= 0 inside."""
    x0, y0, x1, y1 = box
    return float(max(x0 - pts[:, 0].min(), y0 - pts[:, 1].min(), pts[:, 0].max() - x1,
                     pts[:, 1].max() - y1))


def _dist(pts: np.ndarray, poly: np.ndarray, closed: bool) -> np.ndarray:
    """Brute-force distance from each point to the polyline (in chunks of points)."""
    seg = polyline_segments(poly, closed)
    a, d = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]
    dd = np.maximum((d * d).sum(-1), 1e-300)
    out = np.empty(len(pts))
    step = max(1, 2_000_000 // max(len(seg), 1))
    for i in range(0, len(pts), step):
        q = pts[i : i + step, None]
        t = np.clip(((q - a) * d).sum(-1) / dd, 0, 1)
        out[i : i + step] = np.hypot(*(q - a - t[..., None] * d).transpose(2, 0, 1)).min(axis=1)
    return out


def edge_tour(n: int, w: float, h: float, seed: int, order: str = "hilbert") -> np.ndarray:
    """``n`` stipple-like points (N, 2) on a w x h mm rectangle, a sixth of them clamped onto its edges
    and the four corners among them, in a tour-like (``hilbert``: locally 2-opted) or random order."""
    rng = np.random.default_rng(seed)
    p = rng.random((n, 2)) * [w * 1.2, h * 1.2] - [w * 0.1, h * 0.1]
    p = np.clip(p, 0.0, [w, h])
    p[:4] = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]
    if order == "random":
        return p[rng.permutation(n)]
    o = np.argsort(_hilbert_index(p), kind="stable").astype(np.int64)
    return np.ascontiguousarray(p[_window_2opt(np.ascontiguousarray(p), o, 30, 3)])


def check_inside_and_bounded(r, tour: np.ndarray, box, closed: bool, *, measure: bool = True) -> None:
    """The edge property and the curvature and deviation contracts, measured independently (the
    brute-force deviation check only with ``measure``)."""
    bz = r.beziers
    assert len(bz)
    assert _beyond(bz.reshape(-1, 2), box) <= TOL  # every control point
    assert _beyond(sample_chain(bz, 0.05), box) <= TOL  # the flattened curve
    assert r.stats["segments_outside_bounds"] == 0
    assert r.stats["outside_bounds_mm"] <= TOL
    # the hard curvature bound, along the whole curve (numpy closed form, not the compiled kernel)
    assert float(bezier_curvature(bz, np.linspace(0.0, 1.0, 513)).max()) <= KAPPA * (1 + 1e-9)
    assert r.stats["max_curvature_per_mm"] <= KAPPA
    # RDP's bound: every tour point within d_eps of the simplified polyline
    assert _dist(tour, r.points, closed and len(r.points) > 2).max() <= D_EPS + 1e-9
    if not measure:
        return
    # the deviation contract: the curve within d_eps + max_deviation of the tour except at the corners
    # that cannot meet both bounds, which are measured and counted: the figures agree with these (the
    # stage samples the curve every 0.1 mm, this check every 0.04 mm; distances are 1-Lipschitz)
    curve = sample_chain(bz, 0.04)
    dc = _dist(curve, tour, closed)
    dv = _dist(r.points, curve, False)
    lim = 0.5
    assert int((dv > lim + 0.03).sum()) <= r.stats["corners_beyond_deviation"] <= int((dv > lim - 0.03).sum())
    assert dc.max() - 0.05 - 1e-9 <= r.stats["tour_curve_max_mm"] <= dc.max() + 0.02 + 1e-9
    assert abs(float(np.mean(dc > D_EPS + lim)) - r.stats["deviation_beyond_share"]) <= 0.02


@settings(max_examples=15, deadline=None)
@given(n=st.integers(30, 120), w=st.floats(4.0, 20.0), h=st.floats(4.0, 20.0),
       seed=st.integers(0, 2**31 - 1), closed=st.booleans(), order=st.sampled_from(["hilbert", "random"]))
def test_tour_touching_all_edges_stays_inside_its_extent(n, w, h, seed, closed, order):
    # random orders: long legs and every kind of corner (their curves are long: fewer points)
    tour = edge_tour(n if order == "hilbert" else n // 3 + 4, w, h, seed, order)
    r = optimize_path(tour, d_eps=D_EPS, kappa_eps=KAPPA, closed=closed)  # default: the tour's extent
    box = (0.0, 0.0, w, h)
    assert r.stats["bounds_mm"] == pytest.approx(list(box), abs=1e-12)
    check_inside_and_bounded(r, tour, box, closed)


@settings(max_examples=10, deadline=None)
@given(n=st.integers(30, 160), w=st.floats(4.0, 25.0), h=st.floats(4.0, 25.0), margin=st.floats(0.0, 2.0),
       seed=st.integers(0, 2**31 - 1), closed=st.booleans())
def test_canvas_bounds_around_the_tour(n, w, h, margin, seed, closed):
    # a canvas a little larger than the tour: the curve may use the room up to the canvas's edges
    tour = edge_tour(n, w, h, seed) + margin
    box = (0.0, 0.0, w + 2 * margin, h + 2 * margin)
    r = optimize_path(tour, d_eps=D_EPS, kappa_eps=KAPPA, closed=closed, bounds=box)
    assert r.stats["bounds_mm"] == pytest.approx(list(box))
    check_inside_and_bounded(r, tour, box, closed)


@pytest.mark.parametrize("seed", range(4))
def test_seeded_edge_tours_leave_their_rectangle_unbounded_and_stay_in_it_bounded(seed):
    # the same tours without the bound swing out (what made canvas-filling drawings fail to plan)
    tour = edge_tour(1500, 60.0, 35.0, seed)
    box = (0.0, 0.0, 60.0, 35.0)
    free = optimize_path(tour, closed=True, bounds=None)
    assert free.stats["bounds_mm"] is None
    assert _beyond(free.beziers.reshape(-1, 2), box) > 0.05
    r = optimize_path(tour, closed=True)
    check_inside_and_bounded(r, tour, box, True, measure=False)
    # the price: more corners beyond the deviation bound (a third of these tours' points lie on an
    # edge, where a turn can no longer swing out), still a small share of the vertices
    extra = r.stats["corners_beyond_deviation"] - free.stats["corners_beyond_deviation"]
    assert extra <= 0.1 * len(r.points)
    assert r.stats["corners_beyond_deviation"] <= 0.25 * len(r.points)


def test_hairpin_into_an_edge_turns_inside():
    # a tour that runs into the edge y = 0 and back: the unbounded loop bulges past the edge; the
    # bounded one moves in, still passing close to the vertex on the edge
    s = 6.0 * np.sin(np.radians(0.5))  # legs 6 mm long, a 179-degree turn at (3, 0)
    p = np.array([[3.0 - s, 6.0], [3.0, 0.0], [3.0 + s, 6.0]])
    box = (0.0, 0.0, 10.0, 10.0)
    free = smooth(p, KAPPA)
    assert free.beziers[..., 1].min() < -0.1
    r = smooth(p, KAPPA, bounds=box)
    assert _beyond(r.beziers.reshape(-1, 2), box) <= TOL
    assert float(bezier_curvature(r.beziers, np.linspace(0, 1, 513)).max()) <= KAPPA * (1 + 1e-9)
    assert _dist(p[1:2], sample_chain(r.beziers, 0.01), False)[0] <= 0.6  # the apex is not cut off


def test_path_along_an_edge_follows_it():
    # vertices on the edge x = 0 (a stroke of the tour along the canvas border): interpolated, inside
    y = np.arange(0.0, 20.0, 1.3)
    p = np.vstack([np.column_stack([np.zeros_like(y), y]), [[3.0, 20.0], [6.0, 10.0], [3.0, 0.0]]])
    r = optimize_path(p, d_eps=0.0, closed=True)
    check_inside_and_bounded(r, p, (0.0, 0.0, 6.0, 20.0), True)
    # the interior vertices on the edge are passed through, tangent to it
    d = _dist(p[1:-4], sample_chain(r.beziers, 0.01), False)
    assert d.max() <= 1e-6


@pytest.mark.parametrize("start", [[0.0, 0.0], [0.0, 3.0]])
def test_open_path_starting_on_an_edge_leaves_it_inwards(start):
    # the mirrored end tangent would point out of the edge: it is turned along or into it
    p = np.array([start, [2.0, 0.2], [4.0, 3.0], [6.0, 0.0]], dtype=float)
    box = (0.0, 0.0, 6.0, 3.0)
    r = smooth(p, KAPPA, bounds=box)
    np.testing.assert_allclose(r.beziers[0, 0], p[0])
    np.testing.assert_allclose(r.beziers[-1, 3], p[-1])
    assert _beyond(r.beziers.reshape(-1, 2), box) <= TOL
    assert float(bezier_curvature(r.beziers, np.linspace(0, 1, 513)).max()) <= KAPPA * (1 + 1e-9)


def test_thin_drawing_gets_room_to_turn():
    # a back-and-forth along one line has a zero-height extent: the box grows to 2.5 turning radii
    p = np.array([[0.0, 0.0], [5.0, 0.0], [1.0, 0.0], [6.0, 0.0]])
    b = resolve_bounds("extent", p, min_size=2.5 / KAPPA)
    np.testing.assert_allclose(b, [0.0, -0.625, 6.0, 0.625])
    r = optimize_path(p, d_eps=0.0)
    assert r.stats["bounds_mm"] == pytest.approx([0.0, -0.625, 6.0, 0.625])
    assert r.stats["segments_outside_bounds"] == 0
    assert _beyond(r.beziers.reshape(-1, 2), b) <= TOL
    assert r.stats["max_curvature_per_mm"] <= KAPPA


@pytest.mark.parametrize("bounds, msg", [
    ((0.0, 0.0, 5.0), "xmin, ymin, xmax, ymax"),
    ((0.0, 0.0, np.nan, 5.0), "finite"),
    ((5.0, 0.0, 0.0, 5.0), "xmin <= xmax"),
    ("canvas", "'extent', None"),
    ((0.0, 0.0, 3.0, 3.0), "lies outside the bounds"),
])
def test_bad_bounds_are_one_line_errors(bounds, msg):
    p = np.array([[0.0, 0.0], [4.0, 1.0], [2.0, 2.0]])
    with pytest.raises(ParameterError, match=msg) as e:
        optimize_path(p, bounds=bounds)
    assert "\n" not in str(e.value)


def test_points_on_the_edge_within_rounding_are_accepted():
    # canvas mappings round: 1e-7 mm past an edge is on it, and the curve keeps to the points' side
    p = np.array([[-1e-7, 0.0], [4.0, 1.0], [2.0, 2.0 + 1e-7]])
    r = optimize_path(p, bounds=(0.0, 0.0, 4.0, 2.0), closed=True)
    lo = r.stats["bounds_mm"]
    assert lo[0] == -1e-7
    assert lo[3] == 2.0 + 1e-7
    assert _beyond(r.beziers.reshape(-1, 2), lo) <= TOL
