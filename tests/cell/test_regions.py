from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.cell import Rect, Region, clip_strokes_to_regions, count_base_moves
from tspbot.errors import ReachabilityError


def _grid(nx: int, ny: int, w: float, h: float, x0: float = 0.0, y0: float = 0.0) -> list[Region]:
    out = []
    for r in range(ny):
        for c in range(nx):
            b = np.eye(4)
            b[0, 3] = c
            out.append(Region(len(out), r, c, Rect(x0 + c * w / nx, y0 + r * h / ny, w / nx, h / ny),
                              {"arm": b}))
    return out


def _check_pieces(poly: np.ndarray, pieces, regions) -> None:
    # Each piece lies in its region (closed rectangle).
    for reg, pts in pieces:
        assert regions[reg].rect.contains(pts, tol=1e-9).all()
        assert len(pts) >= 1
    # Consecutive pieces share the cut point exactly.
    for (_, a), (_, b) in itertools.pairwise(pieces):
        assert np.array_equal(a[-1], b[0])
    # Stitched: the original vertices appear in order and every new point lies on an original segment.
    stitched = np.vstack([pieces[0][1]] + [p[1:] for _, p in pieces[1:]])
    assert np.array_equal(stitched[0], poly[0])
    assert np.array_equal(stitched[-1], poly[-1])
    k = 0
    for q in stitched:
        if k < len(poly) and np.array_equal(q, poly[k]):
            k += 1
            continue
        a, b = poly[k - 1], poly[k]
        d = b - a
        t = np.dot(q - a, d) / np.dot(d, d)
        assert -1e-12 <= t <= 1 + 1e-12
        assert np.linalg.norm(a + t * d - q) < 1e-9
    assert k == len(poly)
    # Stitched length equals the original length.
    def length(p):
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))

    assert length(stitched) == pytest.approx(length(poly), rel=1e-12, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 3), st.integers(2, 30), st.integers(0, 2**31 - 1))
def test_clip_random_polylines(nx, ny, n, seed):
    rng = np.random.default_rng(seed)
    regions = _grid(nx, ny, 400.0, 300.0, 5.0, 7.0)
    poly = rng.random((n, 2)) * [400.0, 300.0] + [5.0, 7.0]
    if seed % 3 == 0:  # vertices exactly on borders
        poly[0, 0] = 5.0 + 400.0 / nx
        poly[-1, 1] = 7.0
    (pieces,) = clip_strokes_to_regions([poly], regions)
    _check_pieces(poly, pieces, regions)
    # Cut count: no piece boundary except where the region changes.
    for (ra, _), (rb, _) in itertools.pairwise(pieces):
        assert ra != rb


def test_regions_cover_exactly_once():
    regions = _grid(9, 1, 3600.0, 400.0)
    rng = np.random.default_rng(1)
    pts = rng.random((5000, 2)) * [3600.0, 400.0]
    hits = np.zeros(len(pts), int)
    for r in regions:
        x, y = pts[:, 0], pts[:, 1]
        hits += (x >= r.rect.x) & (x < r.rect.x1) & (y >= r.rect.y) & (y < r.rect.y1)
    assert (hits == 1).all()
    assert sum(r.rect.area_mm2 for r in regions) == pytest.approx(3600.0 * 400.0)
    assert count_base_moves(regions) == 8


def test_clip_edge_cases():
    regions = _grid(2, 1, 200.0, 100.0)
    # A dot, a stroke along the border, a stroke ending on the border.
    dot = np.array([[150.0, 50.0]])
    along = np.array([[100.0, 10.0], [100.0, 90.0]])
    to_border = np.array([[10.0, 10.0], [100.0, 10.0], [190.0, 10.0]])
    out = clip_strokes_to_regions([dot, along, to_border, np.zeros((0, 2))], regions)
    assert len(out[0]) == 1
    assert out[0][0][0] == 1
    assert np.array_equal(out[0][0][1], dot)
    assert len(out[1]) == 1
    assert [r for r, _ in out[2]] == [0, 1]
    assert np.array_equal(out[2][0][1][-1], [100.0, 10.0])
    assert out[3] == []
    with pytest.raises(ReachabilityError, match="outside the regions"):
        clip_strokes_to_regions([np.array([[0.0, 0.0], [250.0, 0.0]])], regions)
