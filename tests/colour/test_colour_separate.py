"""separate(), kmeans palettes, point allocation and fidelity."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from tspbot.colour import (
    Separation,
    allocate_points,
    color_fidelity,
    kmeans_palette,
    load_palette,
    parse_palette,
    reconstruct,
    separate,
    separation_fidelity,
    stipple_spacing,
)
from tspbot.drawing import Pen
from tspbot.errors import InputError, ParameterError


def _blobs(seed=0, h=48, w=64):
    """White paper with soft patches of six colours."""
    rng = np.random.default_rng(seed)
    cols = np.array([[0.9, 0.1, 0.1], [0.1, 0.6, 0.2], [0.1, 0.2, 0.8], [0.95, 0.8, 0.1],
                     [0.5, 0.1, 0.6], [0.1, 0.1, 0.1]])
    img = np.ones((h, w, 3))
    yy, xx = np.mgrid[0:h, 0:w]
    for i, c in enumerate(cols):
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        a = np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * (6 + 2 * i) ** 2))[..., None]
        img = img * (1 - a) + c * a
    return np.clip(img, 0, 1)


@pytest.fixture(scope="module")
def blobs():
    return _blobs()


def test_separation_fields(blobs):
    sep = separate(blobs, "cmy+k")
    assert isinstance(sep, Separation)
    assert sep.mode == "ink"
    assert sep.palette_toml is None
    assert sep.channels.shape == (4, *blobs.shape[:2])
    assert sep.channels.dtype == np.float64
    assert sep.channels.min() >= 0
    assert sep.channels.max() <= 1
    assert sep.stats["seconds"] >= 0
    assert set(sep.stats["ink"]) == {p.name for p in sep.pens}


def test_kmeans_is_seeded_and_writes_a_loadable_palette(blobs, tmp_path):
    a = separate(blobs, "kmeans:4", rng=5)
    b = separate(blobs, "kmeans:4", rng=5)
    assert a.pens == b.pens
    assert np.array_equal(a.channels, b.channels)
    assert a.mode == "kmeans"
    assert len(a.pens) == 4
    p = tmp_path / "palette.toml"
    p.write_text(a.palette_toml)
    assert load_palette(p).pens == a.pens
    again = separate(blobs, p)
    np.testing.assert_allclose(again.channels, a.channels)


def test_kmeans_never_makes_a_paper_pen(blobs):
    pens, shares = kmeans_palette(blobs, 8, rng=0)
    assert abs(sum(shares) - 1) < 1e-9
    for pen in pens:
        assert min(pen.rgb) < 0.8  # every pen is an ink, none is the white background


def test_kmeans_on_two_inks_finds_them_and_not_the_paper():
    img = np.ones((30, 30, 3))
    red, blue = np.array([0.8, 0.1, 0.1]), np.array([0.1, 0.2, 0.7])
    img[:10, :10] = red
    img[20:, 5:25] = blue
    sep = separate(img, "kmeans:3", rng=0)
    assert len(sep.pens) == 2  # two inks; the white paper is background, never a pen
    got = sorted((p.rgb for p in sep.pens), key=lambda c: c[0])
    np.testing.assert_allclose(got[0], blue, atol=1.5 / 255)
    np.testing.assert_allclose(got[1], red, atol=1.5 / 255)
    # and each patch is drawn with its own pen alone
    k_red = int(np.argmax([p.rgb[0] for p in sep.pens]))
    assert sep.channels[k_red, :10, :10].min() > 0.98
    assert sep.channels[1 - k_red, :10, :10].max() < 0.02
    assert sep.channels[:, 12:18].max() == 0.0


def test_palette_file_overrides_reach_the_separation(tmp_path):
    p = tmp_path / "pens.toml"
    p.write_text('[[pen]]\nname = "k"\ncolor = "#000000"\npoints = 321\n'
                 '[[pen]]\nname = "r"\ncolor = "#cc2222"\n')
    sep = separate(np.full((6, 6, 3), 0.4), p)
    assert sep.overrides == {"k": 321}
    assert sep.mode == "ink"
    assert allocate_points(sep, 1000)[0] == 321


def test_reconstruction_error_drops_as_palette_grows(blobs):
    err = {k: separation_fidelity(blobs, separate(blobs, f"kmeans:{k}", rng=1), sigma_px=1.0)
           for k in (1, 2, 6)}
    assert err[6]["delta_e_mean"] < err[2]["delta_e_mean"] < err[1]["delta_e_mean"]
    assert err[6]["delta_e_p95"] < err[2]["delta_e_p95"]
    # a rich pen set beats two pens of it
    rich = load_palette("stabilo88").pens
    two = [p for p in rich if p.name in ("blue", "black")]
    e_two = separation_fidelity(blobs, separate(blobs, two), sigma_px=1.0)
    e_all = separation_fidelity(blobs, separate(blobs, rich), sigma_px=1.0)
    assert e_all["delta_e_mean"] < 0.5 * e_two["delta_e_mean"]


def test_blank_paper_kmeans():
    with pytest.raises(InputError, match="blank paper"):
        separate(np.ones((8, 8, 3)), "kmeans:3")


@pytest.mark.parametrize("palette,err,match", [
    ("kmeans:x", ParameterError, "whole number"),
    ("kmeans:0", ParameterError, "between 1 and"),
    ("nosuchpreset", ParameterError, "unknown palette preset"),
    ([], ParameterError, "non-empty"),
    ([Pen("a", "#000000"), Pen("a", "#ff0000")], ParameterError, "duplicate"),
])
def test_bad_palettes(palette, err, match):
    with pytest.raises(err, match=match):
        separate(np.zeros((2, 2, 3)), palette)


def test_bad_image():
    with pytest.raises(ParameterError, match="shape"):
        separate(np.zeros((4, 4)))
    with pytest.raises(ParameterError, match=r"\[0, 1\]"):
        separate(np.full((4, 4, 3), 255.0))


# --- point budget -----------------------------------------------------------------------------------


def _sep(masses, overrides=None):
    pens = [Pen(f"p{i}", "#000000") for i in range(len(masses))]
    ch = np.zeros((len(masses), 10, 10))
    for i, m in enumerate(masses):
        ch[i].flat[:] = m / 100.0
    return Separation(pens=pens, channels=ch, overrides=dict(overrides or {}))


@settings(max_examples=40, deadline=None)
@given(masses=st.lists(st.floats(1.0, 100.0), min_size=1, max_size=6), n=st.integers(0, 100000))
@example(masses=[99.0, 100.0], n=102)  # 51 each: the tie broke towards the lighter pen
def test_allocation_sums_and_is_proportional(masses, n):
    sep = _sep(masses)
    counts = allocate_points(sep, n)
    kept = [i for i, c in enumerate(counts) if c > 0]
    dropped = {d["pen"] for d in sep.dropped}
    assert sum(counts) == n
    # the heaviest pen gets the most points (a tie with a nearly as heavy pen is allowed)
    assert n == 0 or counts[int(np.argmax(masses))] == max(counts)
    if kept:
        w = np.array(masses)[kept]
        np.testing.assert_allclose(np.array(counts)[kept], w / w.sum() * n, atol=1.0)
    assert all(sep.pens[i].name not in dropped for i in kept)
    assert all(c == 0 for p, c in zip(sep.pens, counts, strict=True) if p.name in dropped)


def test_light_pen_is_reported_not_given_points():
    # yellow on white at a small budget: almost no ink
    img = np.ones((20, 20, 3))
    img[:, :10] = load_palette("cmy+k").pens[3].rgb  # the black pen's own colour
    img[0, 15] = [1.0, 1.0, 0.8]
    sep = separate(img, "cmy+k")
    counts = allocate_points(sep, 2000)
    names = [p.name for p in sep.pens]
    assert counts[names.index("black")] == 2000
    for name in ("yellow", "cyan", "magenta"):
        assert counts[names.index(name)] == 0
    reported = {d["pen"] for d in sep.dropped}
    assert {"yellow", "cyan", "magenta"} <= reported
    assert all(d["reason"] for d in sep.dropped)
    allocate_points(sep, 2000)  # reporting twice does not duplicate
    assert len(sep.dropped) == len({d["pen"] for d in sep.dropped})


def test_overrides_are_honoured(tmp_path):
    sep = _sep([10, 30, 60], overrides={"p0": 777})
    counts = allocate_points(sep, 10000)
    assert counts[0] == 777
    assert sum(counts) == 10000
    assert abs(counts[2] / counts[1] - 2.0) < 0.01
    with pytest.raises(ParameterError, match="add up to 777"):
        allocate_points(sep, 500)
    # from a palette file
    pal = parse_palette({"pen": [{"name": "k", "color": "#000000", "points": 123},
                                 {"name": "r", "color": "#ff0000"}]})
    s2 = separate(np.full((4, 4, 3), 0.5), pal.pens)
    s2.overrides = pal.overrides
    assert allocate_points(s2, 1000)[0] == 123


def test_spacing_mode():
    sep = _sep([50, 50])
    counts = allocate_points(sep, spacing=1.0)
    assert counts == [50, 50]
    with pytest.raises(ParameterError, match="exactly one"):
        allocate_points(sep, 10, spacing=1.0)


# --- fidelity ------------------------------------------------------------------------------------------


def test_color_fidelity_properties(blobs):
    assert color_fidelity(blobs, blobs, sigma_px=2.0) == {"delta_e_mean": 0.0, "delta_e_p95": 0.0}
    noisy = np.clip(blobs + np.random.default_rng(0).normal(0, 0.1, blobs.shape), 0, 1)
    sharp = color_fidelity(blobs, noisy, sigma_px=0.0)
    soft = color_fidelity(blobs, noisy, sigma_px=3.0)
    assert soft["delta_e_mean"] < sharp["delta_e_mean"]
    assert sharp["delta_e_p95"] >= sharp["delta_e_mean"]
    with pytest.raises(ParameterError, match="shape"):
        color_fidelity(blobs, blobs[:-1], sigma_px=1)
    assert stipple_spacing((100, 100), 10000) == 1.0


def test_gcr_cmyk_fidelity_is_measured_with_the_ink_model(blobs):
    sep = separate(blobs, "cmyk")
    f = separation_fidelity(blobs, sep, sigma_px=1.0)
    expect = color_fidelity(blobs, reconstruct(sep.pens, sep.channels), sigma_px=1.0)
    assert f == expect
    assert f["delta_e_mean"] > 0
