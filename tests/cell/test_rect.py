from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tspbot.cell import largest_canvas
from tspbot.cell._rect import widest_by_height, widest_by_height_ref
from tspbot.errors import ParameterError

masks = st.tuples(st.integers(1, 9), st.integers(1, 9)).flatmap(
    lambda t: arrays(bool, (t[0], t[1]), elements=st.booleans()))


def _brute(m: np.ndarray):
    """All all-true blocks (top, left, h, w)."""
    rows, cols = m.shape
    for t in range(rows):
        for left in range(cols):
            for h in range(1, rows - t + 1):
                for w in range(1, cols - left + 1):
                    if m[t:t + h, left:left + w].all():
                        yield t, left, h, w


@settings(max_examples=150, deadline=None)
@given(masks)
def test_kernel_matches_reference(m):
    w, top, left = widest_by_height(m)
    np.testing.assert_array_equal(w, widest_by_height_ref(m))
    for h in range(1, m.shape[0] + 1):
        if w[h]:
            assert m[top[h]:top[h] + h, left[h]:left[h] + w[h]].all()


@settings(max_examples=120, deadline=None)
@given(masks, st.sampled_from([None, 0.5, 1.0, 4 / 3, 2.5]))
def test_largest_vs_brute_force(m, aspect):
    res = 2.0
    r = largest_canvas(m, aspect=aspect, resolution_mm=res, origin_mm=(10.0, -4.0))
    blocks = list(_brute(m))
    if not blocks:
        assert r.w == 0
        assert r.h == 0
        return
    if aspect is None:
        best = max(h * w for _, _, h, w in blocks) * res * res
        assert r.w * r.h == pytest.approx(best)
    else:
        best = max(min(h * res, w * res / aspect) for _, _, h, w in blocks)
        assert r.h == pytest.approx(best)
        assert r.w == pytest.approx(best * aspect)
    # Every cell the rectangle overlaps is true.
    j0 = int(np.floor((r.x - 10.0) / res + 1e-9))
    j1 = int(np.ceil((r.x1 - 10.0) / res - 1e-9))
    i0 = int(np.floor((r.y + 4.0) / res + 1e-9))
    i1 = int(np.ceil((r.y1 + 4.0) / res - 1e-9))
    assert 0 <= i0 < i1 <= m.shape[0]
    assert 0 <= j0 < j1 <= m.shape[1]
    assert m[i0:i1, j0:j1].all()


def test_margin_and_errors():
    m = np.ones((20, 30), bool)
    m[10, 15] = False  # one hole
    full = largest_canvas(m)
    assert full.w * full.h == max(10 * 30, 20 * 15)
    r = largest_canvas(m, margin_mm=3)
    # Rectangle keeps 3 cells from the hole (the grid edge is not a reach edge).
    hole = np.array([15.5, 10.5])
    dx = max(r.x - hole[0], hole[0] - r.x1, 0)
    dy = max(r.y - hole[1], hole[1] - r.y1, 0)
    assert max(dx, dy) >= 3.0
    assert r.w * r.h < full.w * full.h
    with pytest.raises(ParameterError):
        largest_canvas(m, aspect=0.0)
    with pytest.raises(ParameterError):
        largest_canvas(m, margin_mm=-1)
    assert largest_canvas(np.zeros((3, 3), bool)).w == 0
