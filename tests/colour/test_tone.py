"""Issue 25: the coverage model against renders, drawable separations, tone plans and the fidelity figures."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tspbot.colour import separate
from tspbot.colour._inkmodel import srgb_to_linear
from tspbot.colour.fidelity import fidelity, grey_darkness, tone_curve_error
from tspbot.colour.tone import (
    DEFAULT_MODEL,
    apply_tone_curve,
    black_point,
    darkest_reflectance,
    drawable_coverages,
    drawable_plan,
    drawable_separation,
    plan_tone,
    priced_coverages,
    reconstruct_area,
)
from tspbot.drawing import Pen
from tspbot.errors import ParameterError
from tspbot.pipeline import ArtOptions, art
from tspbot.sim._fidelity import art_fidelity

BLACK = Pen("black", "#000000", 0.3)
CMYK = [Pen("cyan", "#00ffff", 0.3), Pen("magenta", "#ff00ff", 0.3), Pen("yellow", "#ffff00", 0.3), BLACK]
# settings with a wide drawable gamut (the tests of tone need tones to reach)
WIDE = {"d_eps": 0.1, "kappa_eps": 8.0}


def _ramp_coverage(kappa_eps: float, d_eps: float, bins: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Render a ramp of target coverages 0..knee through stipple, tour, path; target and drawn per bin."""
    from tspbot.sim.coverage import draw_channel
    from tspbot.sim.render import render_drawing

    w_mm, h_mm, mmpp = 48.0, 10.0, 0.5
    w, h = int(w_mm / mmpp), int(h_mm / mmpp)
    top = DEFAULT_MODEL.peak(0.3, d_eps, kappa_eps)[1]
    target = np.tile(np.linspace(0.0, top, w), (h, 1))[None]
    plan = plan_tone(target, [BLACK], mm_per_px=mmpp, d_eps=d_eps, kappa_eps=kappa_eps)
    drawing, _ = draw_channel(plan.channels[0], plan.counts[0], mm_per_px=mmpp, d_eps=d_eps,
                              kappa_eps=kappa_eps, seed=3)
    img = render_drawing(drawing)
    ppm = img.shape[1] / w_mm
    cov = 1.0 - srgb_to_linear(img[..., 0] / 255.0)
    m = int(2 * ppm)  # the tour turns back along the long edges
    cov = cov[m:-m]
    edges = np.linspace(0, img.shape[1], bins + 1).astype(int)
    got = np.array([cov[:, a:b].mean() for a, b in itertools.pairwise(edges)])
    tcols = np.linspace(0.0, top, img.shape[1])
    want = np.array([tcols[a:b].mean() for a, b in itertools.pairwise(edges)])
    return want, got


def test_coverage_model_matches_a_rendered_ramp():
    want, got = _ramp_coverage(WIDE["kappa_eps"], WIDE["d_eps"])
    assert np.all(np.diff(got) > 0), got  # the drawn ramp rises
    assert np.max(np.abs(got - want)) < 0.06, (want, got)  # measured 0.03 with seed 3
    assert got[-1] > 0.75  # and it reaches the dark end


def test_coverage_model_shape():
    m = DEFAULT_MODEL
    rho = np.geomspace(0.01, 5, 50)
    c = m.coverage(rho, 0.3, 0.5, 2.0)
    assert np.all(np.diff(c) > 0)  # rising below the knee
    # a line's length per area grows with sqrt(density): coverage ~ sqrt(rho) while lines are apart
    lo = m.coverage(np.array([0.01, 0.04]), 0.3, 0.5, 2.0)
    assert lo[1] / lo[0] == pytest.approx(2.0, rel=0.05)
    # the path stage caps the darkest tone: a tighter curvature bound reaches less
    assert m.peak(0.3, 0.5, 2.0)[1] < m.peak(0.3, 0.5, 8.0)[1] < m.peak(0.3, 0.1, 8.0)[1]
    # the inverse gives back the density on the rising branch
    d = m.density(c[:20], 0.3, 0.5, 2.0)
    np.testing.assert_allclose(d, rho[:20], rtol=1e-3)
    with pytest.raises(ParameterError, match="kappa_eps"):
        m.coverage(1.0, 0.3, 0.5, 0.0)


def test_drawable_coverages_reproduce_reachable_colours():
    pens = [Pen("cyan", "#00ffff"), Pen("magenta", "#ff00ff"), Pen("yellow", "#ffff00"), BLACK]
    rng = np.random.default_rng(2)
    a = rng.uniform(0, 0.8, size=(4, 6, 6))
    # the image that these area coverages make as overlapping layers
    T = np.clip(srgb_to_linear(np.array([p.rgb for p in pens])), 1e-2, 1)
    lin = np.prod(1 - a.transpose(1, 2, 0)[..., None] * (1 - T)[None, None], axis=2)
    from tspbot.colour._inkmodel import linear_to_srgb

    img = linear_to_srgb(lin)
    for economy, tol in ((0.0, 1e-3), (1e-3, 6e-3)):  # the ink-economy tie-breaker costs a little light
        got = drawable_coverages(img, pens, iterations=30, economy=economy)
        lin2 = np.prod(1 - got.transpose(1, 2, 0)[..., None] * (1 - T)[None, None], axis=2)
        np.testing.assert_allclose(lin2, lin, atol=tol)  # same light (the coverages need not be unique)
    capped = drawable_coverages(img, pens, caps=[0.3, 0.3, 0.3, 0.3])
    assert capped.max() <= 0.3 + 1e-12


def test_drawable_separation_keeps_white_and_maps_into_the_gamut():
    img = np.ones((20, 40, 3))
    img[:, 20:] = 0.0  # black half
    img[:5, :5] = 0.985  # lighter than the white threshold
    sep = separate(img, "cmyk")
    caps = [0.5] * 4
    ds = drawable_separation(sep, img, caps, white=0.04)
    assert ds.channels[:, :, :20].max() == 0.0  # paper and near-white stay paper
    assert ds.channels[:, :, 20:].max() <= 0.5 + 1e-12
    r = darkest_reflectance(sep.pens, caps)
    assert 0 < r < 1
    y = np.linspace(0, 1, 101)
    f = black_point(y, r)
    assert f[0] == pytest.approx(r)
    assert f[-1] == pytest.approx(1.0)
    assert np.all(np.diff(f) > 0)


def test_plan_tone_budget():
    target = np.tile(np.linspace(0, 0.3, 60), (30, 1))[None]
    auto = plan_tone(target, [BLACK], mm_per_px=0.5, d_eps=0.5, kappa_eps=2.0)
    assert auto.counts[0] == auto.auto_counts[0] > 0
    half = plan_tone(target, [BLACK], mm_per_px=0.5, d_eps=0.5, kappa_eps=2.0,
                     n_points=auto.counts[0] // 2)
    assert abs(half.counts[0] - auto.counts[0] // 2) <= 1
    assert half.targets.max() < auto.targets.max()  # fewer points: lighter, in order
    assert np.all(np.diff(half.targets[0, 0]) >= 0)
    with pytest.raises(ParameterError, match="points"):
        plan_tone(target, [BLACK], mm_per_px=0.5, d_eps=0.5, kappa_eps=2.0, n_points=0)


def test_tone_curve_controls():
    img = np.full((2, 2, 3), 0.5)
    assert np.array_equal(apply_tone_curve(img), img)
    darker = apply_tone_curve(img, gamma=0.5)
    assert (1 - darker).mean() == pytest.approx(0.5 ** 0.5)
    assert apply_tone_curve(np.ones((2, 2, 3)), contrast=2.0).min() == 1.0  # white stays white
    with pytest.raises(ParameterError, match="--gamma"):
        apply_tone_curve(img, gamma=0)


def _grey_art(value: float, **kw):
    img = np.full((48, 48, 3), value)
    opts = ArtOptions(canvas_mm=(40.0, 40.0), seed=1, tsp_kicks_per_point=2.0, **WIDE, **kw)
    return art(img, opts)


def test_flat_grey_patch_reaches_its_grey():
    res = _grey_art(0.7)  # darkness 0.3
    f = art_fidelity(res)
    assert f["darkness_mean_reference"] == pytest.approx(0.3, abs=1e-6)
    assert f["darkness_mean"] == pytest.approx(0.3, abs=0.06)
    assert f["delta_e_mean"] < 6.0
    assert res.report["tone"]["points_capped"] is False


def test_white_stays_white():
    img = np.full((40, 80, 3), 0.6)
    img[:, :40] = 1.0
    res = art(img, ArtOptions(canvas_mm=(60.0, 30.0), seed=2, tsp_kicks_per_point=2.0, **WIDE))
    from tspbot.sim.render import render_drawing

    prev = render_drawing(res.drawing)
    w = prev.shape[1]
    inner = prev[10:-10, 10: w // 2 - 20]  # the white half, away from its border with the grey
    cov = 1 - srgb_to_linear(inner / 255.0).mean()
    assert cov < 0.01  # only the tour's short crossings, if any
    grey = 1 - srgb_to_linear(prev[10:-10, w // 2 + 20: -10] / 255.0).mean()
    assert grey > 0.3


def test_fixed_points_report_darkest_tone():
    res = _grey_art(0.2, points=400)  # far fewer points than a dark grey needs
    t = res.report["tone"]
    assert t["points_full_tone"] > 400
    assert t["gamut_shrink"] < 1.0
    assert 0 < t["darkest_darkness"] < 0.8
    # the drawing is as dark as the plan says it can be, not darker than the input
    assert art_fidelity(res)["darkness_mean"] < 0.8


def test_fidelity_definition():
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 1, (32, 32, 3))
    f = fidelity(img, img, sigma_px=2.0)
    assert f["delta_e_mean"] == 0.0
    assert f["ssim_grey"] == pytest.approx(1.0)
    assert f["psnr_grey"] == float("inf")
    assert sum(b["share"] for b in f["tone_curve"]) == pytest.approx(1.0)
    lighter = np.clip(img + 0.2, 0, 1)
    g = fidelity(img, lighter, sigma_px=2.0)
    assert g["darkness_mean"] < g["darkness_mean_reference"]
    assert all(b["drawn"] <= b["input"] + 1e-9 for b in g["tone_curve"])
    e = tone_curve_error(g["tone_curve"])
    assert e["monotonic"]
    assert e["max_abs"] > 0.05
    assert grey_darkness(np.zeros((1, 1, 3)))[0, 0] == 1.0


def test_points_auto_options_validate():
    with pytest.raises(ParameterError, match="auto"):
        ArtOptions(points="many").check()
    with pytest.raises(ParameterError, match="legacy"):
        ArtOptions(points="auto", tone="legacy").check()
    with pytest.raises(ParameterError, match="--white"):
        ArtOptions(white=1.5).check()
    ArtOptions(points=1000, tone="legacy").check()


def test_report_fidelity_equals_the_benchmarks(tmp_path):
    import importlib.util
    import json
    from importlib import resources
    from pathlib import Path

    from PIL import Image

    from tspbot.colour.fidelity import stipple_spacing
    from tspbot.pipeline import write_art
    from tspbot.sim._fidelity import drawing_fidelity

    bench = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_fidelity.py"
    spec = importlib.util.spec_from_file_location("bench_fidelity_under_test", bench)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sample = resources.files("tspbot") / "data" / "starry_night_576x448.jpg"
    res = art(str(sample), ArtOptions(points=1200, max_work_pixels=20_000, seed=3, tsp_kicks_per_point=1.0))
    write_art(res, tmp_path)
    rep = json.loads((tmp_path / "report.json").read_text())["color_fidelity"]["drawing"]
    ours = mod.measure(res)
    for key in ("delta_e_mean", "delta_e_p95", "psnr_grey", "ssim_grey", "darkness_mean"):
        assert rep[key] == pytest.approx(ours[key], rel=1e-12), key
    assert [b["drawn"] for b in rep["tone_curve"]] == pytest.approx([b["drawn"] for b in ours["tone_curve"]])
    # and from the written preview.png, as anyone can measure it afterwards
    png = np.asarray(Image.open(tmp_path / "preview.png").convert("RGB"))
    again = drawing_fidelity(res.image, png, res.drawing.size_mm, res.scale_mm_per_px, res.offset_mm,
                             stipple_spacing(res.image.shape, rep_points := res.report["totals"]["points"]))
    assert rep_points > 0
    assert again["delta_e_mean"] == pytest.approx(rep["delta_e_mean"], rel=1e-12)


def test_tone_curve_plot():
    from tspbot.sim._fidelity import tone_curve_image

    img = np.random.default_rng(1).uniform(0, 1, (24, 24, 3))
    pic = tone_curve_image(fidelity(img, np.clip(img + 0.1, 0, 1), sigma_px=1.0))
    assert pic.dtype == np.uint8
    assert pic.ndim == 3
    assert pic.shape[2] == 3
    assert pic.min() < 50  # something is drawn


def test_stage_cache_follows_tone_settings(tmp_path):
    img = np.tile(np.linspace(1.0, 0.3, 40), (20, 1))[..., None].repeat(3, axis=2)
    said: list[str] = []
    opts = {"canvas_mm": (40.0, 20.0), "points": 600, "seed": 4, "tsp_kicks_per_point": 1.0}
    a = art(img, ArtOptions(**opts), cache_dir=tmp_path, progress=said.append)
    said.clear()
    b = art(img, ArtOptions(**opts), cache_dir=tmp_path, progress=said.append)
    assert any("stipple" in s and "(cached)" in s for s in said)
    np.testing.assert_array_equal(a.stipples_px[0], b.stipples_px[0])
    said.clear()
    c = art(img, ArtOptions(gamma=0.5, **opts), cache_dir=tmp_path, progress=said.append)
    assert not any("stipple" in s and "(cached)" in s for s in said)  # a new tone curve, new stipples
    assert not np.array_equal(a.stipples_px[0], c.stipples_px[0])


def test_all_black_is_drawn_as_dark_as_the_pens_reach():
    opts = {"canvas_mm": (30.0, 30.0), "seed": 1, "tsp_kicks_per_point": 1.0}
    # a budget far below the full tone goes to black alone: one black line darkens all three
    # channels, a coloured line one
    few = art(np.zeros((16, 16, 3)), ArtOptions(points=300, **opts))
    pts = {la["pen"]: la["points"] for la in few.report["layers"]}
    assert pts["black"] >= 290
    assert pts["cyan"] == pts["magenta"] == pts["yellow"] == 0
    res = art(np.zeros((16, 16, 3)), ArtOptions(points="auto", **opts))
    pts = {la["pen"]: la["points"] for la in res.report["layers"]}
    assert pts["black"] == max(pts.values()) > 0  # black first ...
    t = res.report["tone"]
    # ... and with the full tone, C, M, Y stacked under it, since black's lines alone stop short of black
    assert all(pts[p] > 0 for p in ("cyan", "magenta", "yellow")), pts
    from tspbot.colour._inkmodel import linear_to_srgb

    black_alone = 1 - float(linear_to_srgb(np.array(1 - 0.99 * t["pen_coverage_max"]["black"])))
    dark = art_fidelity(res)["darkness_mean"]
    assert dark > 1.5 * black_alone  # stacking reaches darker than black alone (measured 0.283 / 0.159)
    assert dark == pytest.approx(t["darkest_darkness"], abs=0.03)  # and what the plan said it would


def test_priced_separation_draws_greys_in_black_and_keeps_hue():
    grey = np.linspace(1.0, 0.45, 12)  # all within what black's lines reach at WIDE
    img = np.repeat(grey[None, :, None], 3, axis=2)
    cov = priced_coverages(img, CMYK, price=1e-3, **WIDE)
    assert cov[:3].max() == 0.0  # no colour mixed into a grey (it would show as coloured lines)
    assert np.all(np.diff(cov[3, 0]) > 0)  # a darker grey, more black
    np.testing.assert_allclose(reconstruct_area(CMYK, cov)[0, :, 0], grey, atol=0.02)
    blue = np.array([[[0.3, 0.4, 0.7]]])  # within what the lines reach
    c = priced_coverages(blue, CMYK, price=1e-3, **WIDE)[:, 0, 0]
    assert c[0] > c[2]  # blue is cyan + magenta, not yellow
    assert c[1] > c[2]
    np.testing.assert_allclose(reconstruct_area(CMYK, c[:, None, None])[0, 0], blue[0, 0], atol=0.03)
    # a red is magenta + yellow even when points are dear: black lines would be darker and grey
    red = np.array([[[1.0, 0.0, 0.0]]])
    r = priced_coverages(red, CMYK, price=1e-3, **WIDE)[:, 0, 0]
    assert r[0] == r[3] == 0.0, r  # measured M = Y = 0.89, no C, no K
    assert min(r[1], r[2]) > 0.8, r
    r = priced_coverages(red, CMYK, price=1.0, **WIDE)[:, 0, 0]  # dear points: still mostly hue
    assert min(r[1], r[2]) > 2 * r[3], r  # measured 0.149, 0.149 against 0.062 (without the
    # chroma weight: 0.038 against 0.079, a red drawn darker in black than in red)
    with pytest.raises(ParameterError, match="price"):
        priced_coverages(img, CMYK, price=0.0, **WIDE)


def test_a_budget_goes_where_it_darkens_most():
    """Points spent on the black pen's lines darken a grey more than the same points shared by the
    four pens (coverage grows with sqrt(density), and a black line darkens every channel)."""
    img = np.full((20, 20, 3), 0.25)
    sep = separate(img, "cmyk")
    _, auto = drawable_plan(sep, img, mm_per_px=0.5, **WIDE)
    n = sum(auto.counts) // 3  # a third of what the full tone takes
    _, plan = drawable_plan(sep, img, mm_per_px=0.5, n_points=n, **WIDE)
    assert abs(sum(plan.counts) - n) <= len(CMYK)
    assert plan.counts[3] == n  # all on black
    planned = grey_darkness(reconstruct_area(sep.pens, plan.targets)).mean()
    a = DEFAULT_MODEL.coverage(n / 4 / (20 * 20 * 0.25), 0.3, **WIDE)  # n / 4 points per pen
    shared = grey_darkness(reconstruct_area(sep.pens, np.full((4, 20, 20), a))).mean()
    assert planned > shared + 0.03, (planned, shared)  # measured 0.421 against 0.375


def test_plans_keep_the_tone_order_and_darken_with_points():
    ramp = np.repeat(np.tile(np.linspace(1.0, 0.1, 40), (10, 1))[..., None], 3, axis=2)
    sep = separate(ramp, "cmyk")
    last = 0.0
    for n in (200, 500, None):  # the full tone takes ~850
        _, plan = drawable_plan(sep, ramp, mm_per_px=0.5, n_points=n, **WIDE)
        if n is not None:
            assert abs(sum(plan.counts) - n) <= len(CMYK)
        d = grey_darkness(reconstruct_area(sep.pens, plan.targets))[0]
        assert np.all(np.diff(d) >= -1e-9), d  # a darker input is never drawn lighter
        assert plan.targets[:, :, 0].max() == 0.0  # paper stays paper
        assert d.mean() > last + 0.02  # more points, a darker drawing
        last = d.mean()
    # auto draws the full tone (counted on a coarser quantisation of the colours)
    assert plan.stats["points_full_tone"] == pytest.approx(sum(plan.counts), rel=0.02)
