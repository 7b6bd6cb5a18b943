"""Grid crossing counter and point-to-polyline distances against brute force; arc-length sampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.errors import ParameterError
from tspbot.path import bezier_curvature, sample_chain
from tspbot.path._geom import count_crossings_ref, crossing_pairs, points_to_segments


def _random_segments(seed, n, scale):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 10, size=(n, 2))
    b = a + rng.normal(scale=scale, size=(n, 2))
    return np.ascontiguousarray(np.hstack([a, b]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 120), scale=st.floats(0.1, 4.0),
       cell=st.floats(0.05, 5.0))
def test_grid_crossings_match_brute_force(seed, n, scale, cell):
    s = _random_segments(seed, n, scale)
    pairs = crossing_pairs(s, cell)
    assert len(pairs) == count_crossings_ref(s)
    assert len({tuple(p) for p in pairs.tolist()}) == len(pairs)


def test_touching_and_collinear_are_not_crossings():
    s = np.array([[0, 0, 1, 0], [1, 0, 2, 1], [0.5, 0, 1.5, 0], [0, -1, 0, 1.0]], float)
    assert len(crossing_pairs(s, 0.5)) == 0
    s2 = np.array([[0, 0, 2, 2], [0, 2, 2, 0]], float)
    assert crossing_pairs(s2, 0.5).tolist() == [[0, 1]]


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), cell=st.floats(0.05, 3.0))
def test_point_distances_match_brute_force(seed, cell):
    s = _random_segments(seed, 40, 1.0)
    pts = np.random.default_rng(seed + 1).uniform(-5, 15, size=(50, 2))
    got = points_to_segments(pts, s, cell)
    a, b = s[None, :, :2], s[None, :, 2:]
    d = b - a
    ll = np.maximum((d * d).sum(-1), 1e-300)
    t = np.clip(((pts[:, None] - a) * d).sum(-1) / ll, 0, 1)
    ref = np.hypot(*(pts[:, None] - a - t[..., None] * d).transpose(2, 0, 1)).min(axis=1)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def _eval(bz, t):
    t = np.asarray(t)[:, None]
    s = 1 - t
    return s**3 * bz[0] + 3 * s * s * t * bz[1] + 3 * s * t * t * bz[2] + t**3 * bz[3]


@pytest.mark.parametrize("step", [0.05, 0.3, 1.0, 7.0])
def test_sample_chain_spacing_endpoints_and_on_curve(step):
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(size=(6, 2)) * 3, axis=0)
    bz = np.empty((5, 4, 2))
    for i in range(5):
        d = pts[i + 1] - pts[i]
        bz[i] = [pts[i], pts[i] + d / 3 + rng.normal(size=2), pts[i + 1] - d / 3 + rng.normal(size=2),
                 pts[i + 1]]
    s = sample_chain(bz, step)
    gaps = np.hypot(*np.diff(s, axis=0).T)
    assert gaps.max() <= step + 1e-12
    np.testing.assert_allclose(s[0], bz[0, 0])
    np.testing.assert_allclose(s[-1], bz[-1, 3])
    for i in range(1, 5):  # every joint is a sample
        assert np.hypot(*(s - bz[i, 0]).T).min() < 1e-12
    # every sample lies on the chain
    dense = np.vstack([_eval(b, np.linspace(0, 1, 20001)) for b in bz])
    near = np.array([np.hypot(*(dense - x).T).min() for x in s[:: max(1, len(s) // 200)]])
    assert near.max() < 1e-3
    # about step apart (not much finer than asked)
    length = gaps.sum()
    assert len(s) - 1 <= length / step * 1.05 + len(bz) + 1


def test_sample_chain_edge_cases():
    assert sample_chain(np.zeros((0, 4, 2)), 0.5).shape == (0, 2)
    line = np.array([[[0, 0], [1, 0], [2, 0], [3, 0]]], float)
    s = sample_chain(line, 1.0)
    assert len(s) >= 4
    assert np.allclose(s[:, 1], 0)
    with pytest.raises(ParameterError):
        sample_chain(line, 0.0)


def test_bezier_curvature_of_a_circle_arc():
    r = 2.5
    phi = np.pi / 3
    h = 4 / 3 * np.tan(phi / 4) * r
    p0 = np.array([r, 0.0])
    p3 = r * np.array([np.cos(phi), np.sin(phi)])
    bz = np.array([[p0, p0 + np.array([0.0, h]), p3 - h * np.array([-np.sin(phi), np.cos(phi)]), p3]])
    k = bezier_curvature(bz, np.linspace(0, 1, 101))
    np.testing.assert_allclose(k, 1 / r, rtol=5e-3)  # a cubic arc is within 0.5 %
    straight = np.array([[[0, 0], [1, 1], [2, 2], [3, 3]]], float)
    assert np.all(bezier_curvature(straight, np.linspace(0, 1, 11)) == 0)
