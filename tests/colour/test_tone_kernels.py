"""The compiled priced separation (tspbot.colour._tone_kernels) against the numpy formulas and solver."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tspbot.colour import _tone_kernels, separate
from tspbot.colour import tone as tone_mod
from tspbot.colour.tone import DEFAULT_MODEL, CoverageModel, drawable_plan, plan_tone
from tspbot.drawing import Pen
from tspbot.errors import ParameterError

CMYK = [Pen("cyan", "#00ffff", 0.3), Pen("magenta", "#ff00ff", 0.3), Pen("yellow", "#ffff00", 0.3),
        Pen("black", "#000000", 0.3)]
# six pens of three widths, two of them alike in hue (more pens than channels, as in stabilo88)
SIX = [Pen("blue", "#1f3fbf", 0.4), Pen("red", "#d02020", 0.3), Pen("green", "#208040", 0.5),
       Pen("ochre", "#c8a040", 0.3), Pen("grey", "#606060", 0.4), Pen("black", "#101010", 0.3)]


def _kernel_args(model: CoverageModel, width: float, d_eps: float, kappa_eps: float) -> tuple:
    return (model.gain * width * model.tour_constant,
            model.turn_length / kappa_eps + model.simplify_length * d_eps,
            model.retention_exponent, model.overlap_exponent)


@pytest.mark.parametrize("model", [DEFAULT_MODEL, CoverageModel(gain=1.0, retention_exponent=1.2,
                                                                 overlap_exponent=3.0)])
def test_kernel_coverage_and_slope_equal_the_model(model):
    # roots of densities from none through the knee to the falling branch, and subnormal ones
    # (whose squares vanish: coverage sees 0, the slope the root itself)
    roots = np.concatenate([[0.0, 1e-170, 1e-160, 1e-9], np.geomspace(1e-4, 1e2, 400)])
    for width, d_eps, kappa_eps in itertools.product((0.1, 0.3, 0.8), (0.0, 0.5, 2.0), (0.5, 2.0, 8.0)):
        cov, slope = _tone_kernels.coverage_and_slope(roots, *_kernel_args(model, width, d_eps, kappa_eps))
        want_c = model.coverage(roots ** 2, width, d_eps, kappa_eps)
        want_s = model.slope(roots, width, d_eps, kappa_eps)
        np.testing.assert_allclose(cov, want_c, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(slope, want_s, rtol=1e-12, atol=1e-15)
        assert cov[1] == 0.0  # the subnormal root: no coverage, ...
        assert slope[1] > 0  # ... and the white paper's slope


def _colours(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = rng.uniform(0.0, 1.0, (n, 3))
    c[: n // 8] = rng.uniform(0.0, 1.0, (n // 8, 1))  # greys, where black and the colours compete
    return c


def _objective(s: np.ndarray, colours: np.ndarray, pens, *, paper: str, price: float,
               d_eps: float, kappa_eps: float) -> np.ndarray:
    """The priced objective per row from the public model, written afresh (priced_coverages)."""
    _s0, t, B, hue, _smax = tone_mod._priced_setup(colours, pens, paper=paper, model=DEFAULT_MODEL,
                                                   d_eps=d_eps, kappa_eps=kappa_eps, hue_cost=None,
                                                   init=None)
    a = np.stack([DEFAULT_MODEL.coverage(s[:, k] ** 2, p.width_mm, d_eps, kappa_eps)
                  for k, p in enumerate(pens)], axis=1)
    R = np.maximum(np.prod(np.maximum(1.0 - a[:, :, None] * B[None], 1e-9), axis=1), 1e-4)
    e = np.cbrt(R) @ tone_mod._OPPONENT.T - t
    return (e * e).sum(axis=1) + price * (s * s).sum(axis=1) + a @ hue


@pytest.mark.parametrize("pens, paper, price, d_eps, kappa_eps", [
    (CMYK, "#ffffff", 1e-5, 0.5, 2.0),
    (CMYK, "#ffffff", 0.3, 0.1, 8.0),
    (SIX, "#f4eee0", 1e-3, 0.5, 2.0),
])
def test_kernel_solve_equals_the_numpy_solver(pens, paper, price, d_eps, kappa_eps):
    colours = _colours(600, seed=len(pens))
    kw = {"paper": paper, "model": DEFAULT_MODEL, "d_eps": d_eps, "kappa_eps": kappa_eps, "price": price}
    # the first steps, before any colour nears its minimum: the same numbers up to rounding
    early = tone_mod._priced_solve(colours, pens, iterations=2, **kw)
    np.testing.assert_allclose(early, tone_mod._priced_solve_reference(colours, pens, iterations=2, **kw),
                               rtol=0, atol=1e-11)
    # solved, and solved again from there (the price search's warm starts)
    for init in (None, early):
        got = tone_mod._priced_solve(colours, pens, iterations=25, init=init, **kw)
        ref = tone_mod._priced_solve_reference(colours, pens, iterations=25, init=init, **kw)
        # near a minimum a halving is taken or not on the last bits of the objective, so the two
        # part by up to ~6e-7 along the flat directions (as the numpy solver does from itself on
        # another BLAS); the objective, which is what the solver minimises, agrees to ~1e-14
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5)
        ok = dict(paper=paper, price=price, d_eps=d_eps, kappa_eps=kappa_eps)
        o_got, o_ref = _objective(got, colours, pens, **ok), _objective(ref, colours, pens, **ok)
        np.testing.assert_allclose(o_got, o_ref, rtol=1e-11, atol=1e-15)
        assert o_got.mean() < _objective(early, colours, pens, **ok).mean()  # and it did descend
        smax = np.sqrt([DEFAULT_MODEL.peak(p.width_mm, d_eps, kappa_eps)[0] for p in pens])
        assert got.min() >= 0.0
        assert np.all(got <= smax)


def test_kernel_keeps_a_row_that_cannot_move():
    # paper white: every pen at 0 with its gradient pushing it there stays at exactly 0
    s = tone_mod._priced_solve(np.ones((3, 3)), CMYK, paper="#ffffff", model=DEFAULT_MODEL, d_eps=0.5,
                               kappa_eps=2.0, price=1e-3)
    assert np.array_equal(s, np.zeros((3, 4)))


def _image() -> np.ndarray:
    yy, xx = np.mgrid[0:30, 0:40] / np.array([29.0, 39.0])[:, None, None]
    img = np.stack([xx, yy, 1.0 - 0.5 * (xx + yy)], axis=2) ** 1.5
    img[:, :6] = np.linspace(1.0, 0.0, 30)[:, None, None]  # a grey ramp
    return np.clip(img, 0.0, 1.0)


@pytest.mark.parametrize("palette, n_points", [("cmyk", None), ("cmyk", 900), ("cmyk", 300),
                                               ("kmeans:3", 700)])
def test_plan_equals_the_numpy_solvers(monkeypatch, palette, n_points):
    img = _image()
    sep = separate(img, palette, rng=0)
    kw = {"mm_per_px": 0.5, "d_eps": 0.5, "kappa_eps": 2.0, "n_points": n_points}
    out, plan = drawable_plan(sep, img, **kw)
    monkeypatch.setattr(tone_mod, "_priced_solve", tone_mod._priced_solve_reference)
    out_r, plan_r = drawable_plan(sep, img, **kw)
    assert plan.counts == plan_r.counts
    assert plan.auto_counts == plan_r.auto_counts
    assert plan.stats["price"] == plan_r.stats["price"]  # the same price search, step for step
    # (measured up to 3e-7 and 4e-8: see test_kernel_solve_equals_the_numpy_solver)
    np.testing.assert_allclose(plan.channels, plan_r.channels, rtol=0, atol=1e-5)
    np.testing.assert_allclose(out.channels, out_r.channels, rtol=0, atol=1e-6)
    if n_points is not None:
        assert abs(sum(plan.counts) - n_points) <= len(sep.pens)


@pytest.mark.parametrize("n_points", [None, 500])
def test_plan_by_colour_equals_plan_by_pixel(n_points):
    rng = np.random.default_rng(5)
    cov_c = rng.uniform(0.0, 0.6, (4, 50))
    cov_c[1, :10] = 0.0
    index = rng.integers(0, 50, 24 * 18)
    kw = {"mm_per_px": 0.7, "d_eps": 0.5, "kappa_eps": 2.0, "n_points": n_points, "max_points": 400_000,
          "model": DEFAULT_MODEL, "overrides": None}
    by_colour = tone_mod._plan_tone(cov_c, CMYK, index=index, shape=(24, 18), **kw)
    by_pixel = plan_tone(cov_c[:, index].reshape(4, 24, 18), CMYK, **{k: v for k, v in kw.items()
                                                                      if k != "overrides"})
    assert by_colour.counts == by_pixel.counts
    assert by_colour.stats == by_pixel.stats
    assert np.array_equal(by_colour.channels, by_pixel.channels)
    assert np.array_equal(by_colour.targets, by_pixel.targets)


@pytest.mark.parametrize("n_codes", [8 ** 3, 64 ** 3, 256 ** 3])
def test_unique_codes_equal_numpy_unique(n_codes):
    code = np.random.default_rng(1).integers(0, n_codes, 20_000)
    for got, want in zip(tone_mod._unique_codes(code, n_codes),
                         np.unique(code, return_inverse=True, return_counts=True), strict=True):
        assert np.array_equal(got, want)


def test_knee_table_is_shared_and_read_only():
    rho, cov = DEFAULT_MODEL._table(0.3, 0.5, 2.0)
    assert DEFAULT_MODEL._table(0.3, 0.5, 2.0)[0] is rho
    assert not rho.flags.writeable
    assert not cov.flags.writeable
    assert DEFAULT_MODEL.peak(0.3, 0.5, 2.0) == (float(rho[-1]), float(cov[-1]))
    with pytest.raises(ParameterError, match="kappa_eps"):
        DEFAULT_MODEL.peak(0.3, 0.5, 0.0)
    with pytest.raises(ParameterError, match="pen width"):
        DEFAULT_MODEL.density(0.1, float("nan"), 0.5, 2.0)
