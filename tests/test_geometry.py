"""One home for the shared maths (issue 23): what ``tspbot.geometry`` promises its callers."""

from __future__ import annotations

import numpy as np
import pytest

import tspbot.path
from tspbot import geometry
from tspbot.drawing import Stroke
from tspbot.errors import ParameterError


def test_densify_keeps_every_vertex_and_the_step():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = rng.uniform(-40, 40, (rng.integers(2, 30), 2))
        step = float(rng.uniform(0.05, 3.0))
        d = geometry.densify(p, step)
        np.testing.assert_array_equal(d, geometry.densify_reference(p, step))  # kernel == numpy, bit for bit
        assert np.hypot(*np.diff(d, axis=0).T).max() <= step * (1 + 1e-12)
        # every vertex is in the output exactly (not recomputed as a + 1.0 * (b - a)), in order
        rows = {tuple(r) for r in d}
        assert all(tuple(v) in rows for v in p)
        np.testing.assert_array_equal(d[[0, -1]], p[[0, -1]])


def test_densify_short_inputs_are_copies():
    one = np.array([[1.0, 2.0]])
    out = geometry.densify(one, 0.5)
    assert out.shape == (1, 2)
    assert out is not one
    assert geometry.densify(np.zeros((0, 2)), 0.5).shape == (0, 2)


def test_flatten_chain_within_tolerance_and_ends_exact():
    rng = np.random.default_rng(1)
    b = np.cumsum(rng.normal(0, 3, (8, 4, 2)), axis=1)
    b[1:, 0] = b[:-1, 3]  # a chain
    for tol in (0.5, 0.05, 0.005):
        p = geometry.flatten_chain(b, tol)
        np.testing.assert_allclose(p, geometry.flatten_chain_reference(b, tol), atol=1e-9)
        np.testing.assert_array_equal(p[[0, -1]], [b[0, 0], b[-1, 3]])
        fine = geometry.flatten_chain_reference(b, tol / 100)
        assert geometry.polyline_distance(fine, p).max() <= tol * 1.01
    with pytest.raises(ParameterError):
        geometry.flatten_chain(b, 0.0)


def test_stroke_polyline_closes_closed_strokes():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    p = geometry.stroke_polyline(Stroke(square, closed=True))
    np.testing.assert_array_equal(p, np.vstack([square, square[:1]]))
    np.testing.assert_array_equal(geometry.stroke_polyline(Stroke(square)), square)


def test_sample_chain_has_one_home():
    assert tspbot.path.sample_chain is geometry.sample_chain
    line = np.array([[[0, 0], [1, 0], [2, 0], [3, 0]]], float)
    s = geometry.sample_chain(line, 0.25)
    assert np.hypot(*np.diff(s, axis=0).T).max() <= 0.25 + 1e-9
    np.testing.assert_allclose(s[[0, -1]], [[0, 0], [3, 0]])
