"""count_crossings and the untangling pass against a plain exact-arithmetic reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.tour import count_crossings
from tspbot.tour._crossings import untangle
from tspbot.tour._solver import path_length


def _orient(a, b, c) -> int:
    v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    return (v > 0) - (v < 0)


def reference_conflicts(pts: np.ndarray, order: np.ndarray, closed: bool) -> int:
    """O(m^2) reference on integer coordinates: exact orientation tests, proper crossings only."""
    p = [tuple(int(v) for v in row) for row in pts]
    n = len(order)
    m = n if closed else n - 1
    count = 0
    for i in range(m):
        for j in range(i + 1, m):
            if j == i + 1 or (closed and i == 0 and j == m - 1):
                continue
            a, b = p[order[i]], p[order[(i + 1) % n]]
            c, d = p[order[j]], p[order[(j + 1) % n]]
            o1, o2, o3, o4 = _orient(a, b, c), _orient(a, b, d), _orient(c, d, a), _orient(c, d, b)
            if o1 * o2 < 0 and o3 * o4 < 0:
                count += 1
    return count


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 40), st.integers(1, 12), st.integers(0, 2**32 - 1), st.booleans())
def test_count_matches_reference(n, span, seed, closed):
    # small integer lattices give plenty of collinear, overlapping and coincident cases
    rng = np.random.default_rng(seed)
    pts = rng.integers(0, span + 1, size=(n, 2)).astype(float)
    order = rng.permutation(n)
    assert count_crossings(pts, order, closed=closed) == reference_conflicts(pts, order, closed)


def test_known_cases():
    x = np.array([[0, 0], [2, 2], [2, 0], [0, 2]], float)  # the two diagonals cross
    assert count_crossings(x, np.arange(4)) == 1
    assert count_crossings(x, np.array([0, 2, 1, 3])) == 0
    # neither a collinear overlap (a doubled stroke) nor touching at a point is a crossing
    line = np.array([[0, 0], [2, 0], [1, 0], [3, 0], [5, 5]], float)
    assert count_crossings(line, np.array([0, 1, 4, 2, 3]), closed=False) == 0
    touch = np.array([[0, 0], [2, 0], [5, 5], [1, 0], [1, 3]], float)
    assert count_crossings(touch, np.arange(5), closed=False) == 0
    same = np.array([[0, 0], [0, 0], [1, 1], [1, 1]], float)
    assert count_crossings(same, np.arange(4)) == 0


def test_untangle_removes_all_and_shortens():
    rng = np.random.default_rng(3)
    for closed in (True, False):
        pts = rng.random((300, 2)) * 50
        order = rng.permutation(300)
        before = path_length(pts, order, closed)
        assert count_crossings(pts, order, closed=closed) > 100
        o = order.astype(np.int64).copy()
        fixes, remaining = untangle(pts[:, 0].copy(), pts[:, 1].copy(), o, closed, 10_000)
        assert remaining == 0
        assert fixes > 0
        assert np.array_equal(np.sort(o), np.arange(300))
        assert count_crossings(pts, o, closed=closed) == 0
        assert path_length(pts, o, closed) < before


def test_bad_order():
    from tspbot.errors import ParameterError

    with pytest.raises(ParameterError):
        count_crossings(np.zeros((3, 2)), np.array([0, 1]))


def test_untangle_removes_shortening_overlaps():
    # on a line, 0 -> 2 then 1 -> 3 doubles the stroke [1, 2]; 2-opt makes 0-1, 2-3
    pts = np.array([[0, 0], [2, 0], [1, 0], [3, 0], [3, 5], [0, 5]], float)
    order = np.array([0, 1, 2, 3, 4, 5], np.int64)
    before = path_length(pts, order, True)
    fixes, remaining = untangle(pts[:, 0].copy(), pts[:, 1].copy(), order, True, 10)
    assert fixes == 1
    assert remaining == 0
    assert path_length(pts, order, True) == pytest.approx(before - 2.0)
