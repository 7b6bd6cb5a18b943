"""RDP simplification: the Hausdorff bound, the compiled kernel against the recursive reference."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tspbot.errors import InputError, ParameterError
from tspbot.path import simplify


def _seg_dist(p, a, b):
    d = b - a
    ll = float(d @ d)
    if ll == 0.0:
        return np.hypot(*(p - a).T)
    t = np.clip((p - a) @ d / ll, 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * d).T)


def _max_removed_distance(p, kept, closed):
    """Largest distance of a removed vertex from the kept segment that replaced it."""
    idx = list(kept) + ([len(p)] if closed else [])
    q = np.vstack([p, p[:1]]) if closed else p
    worst = 0.0
    for a, b in itertools.pairwise(idx):
        if b - a > 1:
            worst = max(worst, float(_seg_dist(q[a + 1 : b], q[a], q[b]).max()))
    return worst


coords = arrays(np.float64, st.tuples(st.integers(3, 60), st.just(2)),
                elements=st.floats(-20, 20, allow_nan=False, width=32))


@settings(max_examples=60, deadline=None)
@given(p=coords, eps=st.floats(0.0, 3.0), closed=st.booleans())
def test_removed_vertices_within_d_eps(p, eps, closed):
    kept = simplify(p, eps, closed=closed)
    assert kept.dtype == np.int64
    assert np.all(np.diff(kept) > 0)
    assert kept[0] == 0
    if not closed:
        assert kept[-1] == len(p) - 1
    assert _max_removed_distance(p, kept, closed) <= eps + 1e-9


@settings(max_examples=60, deadline=None)
@given(p=coords, eps=st.floats(0.0, 3.0), closed=st.booleans())
def test_numba_matches_recursive_reference(p, eps, closed):
    np.testing.assert_array_equal(simplify(p, eps, closed=closed),
                                  simplify(p, eps, closed=closed, _reference=True))


def test_collinear_points_collapse_to_endpoints():
    p = np.column_stack([np.linspace(0, 10, 50), np.linspace(0, 5, 50)])
    np.testing.assert_array_equal(simplify(p, 1e-9), [0, 49])


def test_duplicates_and_tiny_inputs():
    p = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [2, 0]], float)
    np.testing.assert_array_equal(simplify(p, 0.1), [0, 4])
    assert simplify(np.zeros((0, 2)), 0.5).tolist() == []
    assert simplify(np.array([[1.0, 2.0]]), 0.5).tolist() == [0]
    assert simplify(np.array([[0.0, 0], [3, 4]]), 0.5).tolist() == [0, 1]
    assert simplify(np.ones((5, 2)), 0.5, closed=True).tolist() == [0]


def test_keeps_a_corner_beyond_tolerance_and_drops_noise():
    p = np.array([[0, 0], [1, 0.05], [2, 0], [2.05, 1], [2, 2]], float)
    np.testing.assert_array_equal(simplify(p, 0.1), [0, 2, 4])
    np.testing.assert_array_equal(simplify(p, 0.01), [0, 1, 2, 3, 4])


def test_closed_loop_keeps_its_shape():
    ang = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    p = np.column_stack([10 * np.cos(ang), 10 * np.sin(ang)])
    kept = simplify(p, 0.05, closed=True)
    assert 10 < len(kept) < 200
    assert _max_removed_distance(p, kept, True) <= 0.05


def test_bad_parameters():
    with pytest.raises(ParameterError):
        simplify(np.zeros((3, 2)), -1.0)
    with pytest.raises(ParameterError):
        simplify(np.zeros((3, 2)), float("nan"))
    with pytest.raises(InputError):
        simplify(np.zeros((3, 3)), 0.5)
    with pytest.raises(InputError):
        simplify(np.array([[0.0, np.nan], [1, 1]]), 0.5)
