"""The subtractive ink model and its compiled per-pixel solver."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear
from skimage.color import deltaE_ciede2000, rgb2lab

from tspbot.colour import _inkmodel as _ink
from tspbot.colour import ink_coverages, load_palette, reconstruct
from tspbot.colour.ink import _pen_matrix
from tspbot.drawing import Pen

PALETTES = ["cmy+k", "stabilo88", "triplus", "cmyk"]


def _objective(Q, B, X):
    return 0.5 * np.einsum("ni,ij,nj->n", X, Q, X) - np.einsum("ni,ni->n", B, X)


@pytest.mark.parametrize("name", PALETTES)
def test_kernel_matches_bvls(name):
    pens = load_palette(name).pens
    A = _pen_matrix(pens)
    px = np.random.default_rng(3).random((60, 3))
    d = _ink.image_densities(px[None], np.ones(3))
    Q, B = _ink.qp_terms(A, d)
    X = _ink.solve_box_qp(Q, B)
    K = A.shape[1]
    M = np.vstack([A, np.sqrt(_ink.RIDGE) * np.eye(K)])
    for n in range(len(px)):
        rhs = np.concatenate([d[n], -_ink.ECONOMY * np.linalg.norm(A, axis=0) / np.sqrt(_ink.RIDGE)])
        ref = lsq_linear(M, rhs, bounds=(0, 1), method="bvls", tol=1e-12).x
        np.testing.assert_allclose(X[n], ref, atol=1e-6)


def test_kernel_matches_numpy_reference():
    pens = load_palette("cmy+k").pens
    A = _pen_matrix(pens)
    px = np.random.default_rng(4).random((200, 3))
    Q, B = _ink.qp_terms(A, _ink.image_densities(px[None], np.ones(3)))
    X = _ink.solve_box_qp(Q, B)
    R = _ink.solve_box_qp_reference(Q, B, iterations=5000)
    # the exact active-set answer is never worse than the iterative reference, and they agree
    assert np.all(_objective(Q, B, X) <= _objective(Q, B, R) + 1e-9)
    np.testing.assert_allclose(X, R, atol=2e-3)


@pytest.mark.parametrize("name", PALETTES)
def test_fused_image_kernel_matches_the_generic_solver(name):
    pens = load_palette(name).pens
    A = _pen_matrix(pens)
    rgb = np.random.default_rng(5).random((300, 3))
    rgb[:10] = 1.0
    rgb[10:20] = 0.0
    paper = np.array([1.0, 0.97, 0.9])
    Q, B = _ink.qp_terms(A, _ink.image_densities(rgb[None], paper))
    expect = _ink.solve_box_qp(Q, B).T
    got = _ink.coverages_from_rgb(rgb, A, Q, _ink.ECONOMY * np.linalg.norm(A, axis=0),
                                  np.clip(_ink.srgb_to_linear(paper), _ink.T_MIN, 1.0))
    np.testing.assert_allclose(got, expect, atol=1e-9)


@pytest.mark.parametrize("name", ["cmy+k", "stabilo88", "triplus"])
def test_pure_ink_maps_to_its_pen(name):
    pens = load_palette(name).pens
    for k, pen in enumerate(pens):
        img = np.broadcast_to(np.array(pen.rgb), (3, 4, 3)).copy()
        ch = ink_coverages(img, pens)
        assert ch[k].min() > 0.98, (pen.name, ch[:, 0, 0])
        others = np.delete(ch, k, axis=0)
        assert others.max() < 0.02, (pen.name, ch[:, 0, 0])


def test_paper_needs_no_ink():
    pens = load_palette("stabilo88").pens
    assert ink_coverages(np.ones((2, 3, 3)), pens).max() == 0.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(PALETTES))
def test_coverages_in_unit_interval_and_in_gamut_roundtrip(seed, name):
    rng = np.random.default_rng(seed)
    pens = load_palette(name).pens
    img = rng.random((5, 6, 3))
    ch = ink_coverages(img, pens)
    assert ch.shape == (len(pens), 5, 6)
    assert ch.min() >= 0.0
    assert ch.max() <= 1.0
    # an image the model makes from some coverages is matched again (not darker than the darkest pen:
    # deeper targets are clipped there, so that black is not piled up from every ink)
    truth = np.zeros((len(pens), 8, 8))
    for i in range(8):
        for j in range(8):  # two pens per pixel
            truth[rng.choice(len(pens), 2, replace=False), i, j] = rng.random(2)
    made = reconstruct(pens, truth)
    back = reconstruct(pens, ink_coverages(made, pens))
    ok = _ink.srgb_to_linear(made).min(axis=2) >= _ink.T_MIN
    de = deltaE_ciede2000(rgb2lab(made), rgb2lab(back))
    assert ok.sum() >= 10
    assert de[ok].max() < 0.5


def test_reconstruct_model():
    pen = Pen("red", "#ff0000")
    full = reconstruct([pen], np.ones((1, 1, 1)))[0, 0]
    np.testing.assert_allclose(full, [1.0, _ink.linear_to_srgb(_ink.T_MIN), _ink.linear_to_srgb(_ink.T_MIN)])
    np.testing.assert_allclose(reconstruct([pen], np.zeros((1, 2, 2))), 1.0)
    # densities add: half coverage gives the square root of the transmittance
    half = _ink.srgb_to_linear(reconstruct([pen], np.full((1, 1, 1), 0.5))[0, 0])
    np.testing.assert_allclose(half[1], np.sqrt(_ink.T_MIN))


def test_srgb_roundtrip():
    v = np.linspace(0, 1, 101)
    np.testing.assert_allclose(_ink.linear_to_srgb(_ink.srgb_to_linear(v)), v, atol=1e-12)
