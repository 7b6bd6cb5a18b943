"""Behaviour of stipple() and stipple_channels() that users rely on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.errors import ParameterError
from tspbot.stipple import StippleResult, metrics, stipple, stipple_channels
from tspbot.stipple._core import iid_points, stipple_impl, stratified_points


def _inside(res: StippleResult, shape: tuple[int, int]) -> bool:
    p = res.points
    h, w = shape
    return bool(
        np.all(np.isfinite(p))
        and np.all(p[:, 0] >= 0)
        and np.all(p[:, 0] <= w)
        and np.all(p[:, 1] >= 0)
        and np.all(p[:, 1] <= h)
    )


@pytest.fixture(scope="module")
def blobs() -> np.ndarray:
    y, x = np.mgrid[0:96, 0:128]
    d = 0.8 * np.exp(-((x - 40) ** 2 + (y - 50) ** 2) / 500.0) + 0.15 * (x / 128.0)
    d[:, 120:] = 0.0  # a white strip
    return np.clip(d, 0, 1)


@pytest.mark.parametrize("method", ["lbg", "wvs"])
def test_count_and_bounds(blobs: np.ndarray, method: str) -> None:
    res = stipple(blobs, 600, method=method, rng=3)
    assert res.method == method
    assert res.points.shape[1] == 2
    assert res.points.dtype == np.float64
    assert _inside(res, blobs.shape)
    n = res.points.shape[0]
    assert res.stats["final_count"] == n
    if method == "wvs":
        assert n == 600
    else:
        assert abs(n - 600) <= 0.05 * 600
    assert res.iterations >= 1
    assert res.seconds >= 0
    # no point lands in the white strip (it has no mass, so no cell centroid can be there)
    assert np.all(res.points[:, 0] <= 120.0 + 1e-9)


def test_lbg_converges_and_records_history(blobs: np.ndarray) -> None:
    res = stipple(blobs, 600, rng=1)
    st_ = res.stats
    assert st_["converged"]
    assert len(st_["splits"]) == len(st_["removals"]) == res.iterations == len(st_["counts"])
    assert st_["splits"][-1] + st_["removals"][-1] <= 0.001 * 600
    assert st_["hysteresis"][0] == pytest.approx(0.3)
    assert st_["hysteresis"][1] == pytest.approx(0.32)


@pytest.mark.parametrize("method", ["lbg", "wvs"])
def test_density_follows_tone_ramp(method: str) -> None:
    ramp = metrics.tone_ramp(48, 192)
    n = 1500
    res = stipple(ramp, n, method=method, rng=0)
    err = metrics.tone_ramp_error(res.points, ramp)
    iid = metrics.tone_ramp_error(iid_points(ramp, n, np.random.default_rng(0)), ramp)
    assert err < 0.15
    assert err < iid
    # the right half holds three quarters of the ink
    right = np.mean(res.points[:, 0] > 96)
    assert right == pytest.approx(0.75, abs=0.03)


def test_more_regular_than_random(blobs: np.ndarray) -> None:
    res = stipple(blobs, 800, rng=2)
    lr = metrics.local_regularity(res.points, blobs)
    lr_iid = metrics.local_regularity(iid_points(blobs, 800, np.random.default_rng(2)), blobs)
    assert lr > 0.75 > lr_iid


def test_blue_noise_on_grey() -> None:
    grey = np.full((128, 128), 0.5)
    res = stipple(grey, 1000, rng=4)
    e = metrics.blue_noise_e_low(res.points, grey.shape)
    e_iid = metrics.blue_noise_e_low(iid_points(grey, 1000, np.random.default_rng(4)), grey.shape)
    assert e < 0.3
    assert 0.6 < e_iid < 1.5  # Poisson points sit near 1 by construction of the metric


@pytest.mark.parametrize("method", ["lbg", "wvs"])
def test_same_seed_same_points(blobs: np.ndarray, method: str) -> None:
    a = stipple(blobs, 300, method=method, rng=42)
    b = stipple(blobs, 300, method=method, rng=np.random.default_rng(42))
    c = stipple(blobs, 300, method=method, rng=43)
    np.testing.assert_array_equal(a.points, b.points)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)


def test_threads_do_not_change_points(blobs: np.ndarray) -> None:
    big = np.tile(blobs, (3, 1))  # enough rows for several bands
    a = stipple_impl(big, 900, rng=5, threads=1)
    b = stipple_impl(big, 900, rng=5, threads=2)
    np.testing.assert_array_equal(a.points, b.points)


@pytest.mark.parametrize("method", ["lbg", "wvs"])
def test_all_white_gives_zero_points(method: str) -> None:
    res = stipple(np.zeros((20, 30)), 100, method=method, rng=0)
    assert res.points.shape == (0, 2)
    assert res.iterations == 0
    assert res.stats["final_count"] == 0


@pytest.mark.parametrize("n", [1, 3])
def test_one_dark_pixel(n: int) -> None:
    d = np.zeros((15, 20))
    d[6, 11] = 0.7
    res = stipple(d, n, rng=0)
    assert res.points.shape[0] == n
    # all the mass sits in pixel (6, 11): [11, 12] x [6, 7]
    assert np.all((res.points[:, 0] >= 11) & (res.points[:, 0] <= 12))
    assert np.all((res.points[:, 1] >= 6) & (res.points[:, 1] <= 7))
    if n == 1:
        np.testing.assert_allclose(res.points[0], [11.5, 6.5], atol=1e-12)
    else:
        assert res.stats["supersample"] > 1
        assert len(np.unique(res.points.round(6), axis=0)) == n


@pytest.mark.parametrize("shape", [(1, 1), (2, 3), (3, 2)])
@pytest.mark.parametrize("method", ["lbg", "wvs"])
def test_tiny_images(shape: tuple[int, int], method: str) -> None:
    d = np.full(shape, 0.5)
    res = stipple(d, 1, method=method, rng=0)
    assert res.points.shape == (1, 2)
    np.testing.assert_allclose(res.points[0], [shape[1] / 2, shape[0] / 2], atol=1e-12)
    res = stipple(d, 4, method=method, rng=0)
    assert _inside(res, shape)
    assert abs(res.points.shape[0] - 4) <= 1


def test_more_points_than_pixels_supersamples() -> None:
    d = np.tile(np.linspace(0.2, 1.0, 6), (5, 1))  # 30 pixels
    res = stipple(d, 90, rng=0)
    assert res.stats["supersample"] >= 2
    assert abs(res.points.shape[0] - 90) <= 0.05 * 90
    assert _inside(res, d.shape)
    # more points than pixels but supersampling switched off: a clear error
    with pytest.raises(ParameterError, match="supersample"):
        stipple(d, 90, supersample=1, rng=0)
    # more points than even the finest sub-sample grid holds
    with pytest.raises(ParameterError, match="fewer points"):
        stipple(d, 30 * 64 + 1, rng=0)


def test_supersample_rule() -> None:
    d = np.full((100, 100), 0.5)
    assert stipple(d, 150, rng=0).stats["supersample"] == 1  # 67 px per point
    assert stipple(d, 400, rng=0).stats["supersample"] == 2  # 25 px per point
    assert stipple(d, 1000, rng=0).stats["supersample"] == 2  # 10 px per point
    assert stipple(d, 3000, rng=0).stats["supersample"] == 3  # 3.3 px per point


@pytest.mark.parametrize(
    "darkness,n,kw",
    [
        (np.full((4, 4), 0.5), 0, {}),
        (np.full((4, 4), 0.5), -3, {}),
        (np.full((4, 4), 0.5), 2.5, {}),
        (np.full((4, 4), np.nan), 3, {}),
        (np.full((4, 4), np.inf), 3, {}),
        (np.full((4, 4), 1.5), 3, {}),
        (np.full((4, 4), -0.5), 3, {}),
        (np.zeros((4, 4, 3)), 3, {}),
        (np.zeros((0, 4)), 3, {}),
        (np.full((4, 4), 0.5), 3, {"method": "voronoi"}),
        (np.full((4, 4), 0.5), 3, {"supersample": 0}),
        (np.full((4, 4), 0.5), 3, {"supersample": "2"}),
        (np.full((4, 4), 0.5), 3, {"hysteresis": -0.1}),
        (np.full((4, 4), 0.5), 3, {"max_iterations": -1}),
        (np.full((4, 4), 0.5), 3, {"tol": float("nan")}),
        (np.full((4, 4), 0.5), 3, {"rng": "seed"}),
        (np.full((4, 4), 0.5), 3, {"rng": -1}),
        (np.full((4, 4), 0.5), 3, {"hysteresis": "0.3"}),
        (np.full((4, 4), 0.5), 3, {"hysteresis_step": -0.01}),
        (np.full((4, 4), True), 3, {}),
    ],
)
def test_bad_parameters(darkness: np.ndarray, n: object, kw: dict) -> None:
    with pytest.raises(ParameterError):
        stipple(darkness, n, **kw)  # type: ignore[arg-type]


def test_channels_parallel_and_deterministic(blobs: np.ndarray) -> None:
    ch = np.stack([blobs, blobs[::-1, ::-1], np.zeros_like(blobs)])
    counts = [400, 250, 100]
    a = stipple_channels(ch, counts, rng=9)
    b = stipple_channels(ch, counts, rng=9)
    assert [r.points.shape[0] for r in a][2] == 0  # white channel
    for ra, rb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ra.points, rb.points)
    # each channel equals a serial run with its spawned child seed
    seeds = np.random.SeedSequence(9).spawn(3)
    for k in range(2):
        solo = stipple_impl(ch[k], counts[k], rng=seeds[k], threads=1)
        np.testing.assert_array_equal(a[k].points, solo.points)
    assert abs(a[0].points.shape[0] - 400) <= 20


def test_channels_zero_count_and_errors(blobs: np.ndarray) -> None:
    ch = np.stack([blobs, blobs])
    res = stipple_channels(ch, [0, 50], method="wvs", rng=1)
    assert res[0].points.shape == (0, 2)
    assert res[1].points.shape == (50, 2)
    with pytest.raises(ParameterError):
        stipple_channels(ch, [10], rng=1)
    with pytest.raises(ParameterError):
        stipple_channels(blobs, [10], rng=1)


@settings(max_examples=20, deadline=None)
@given(
    h=st.integers(1, 24),
    w=st.integers(1, 24),
    n=st.integers(1, 60),
    seed=st.integers(0, 2**32 - 1),
    method=st.sampled_from(["lbg", "wvs"]),
)
def test_random_images_property(h: int, w: int, n: int, seed: int, method: str) -> None:
    rng = np.random.default_rng(seed)
    d = rng.random((h, w)) * (rng.random((h, w)) < 0.6)
    nz = int(np.count_nonzero(d))
    if nz == 0:
        assert stipple(d, n, method=method, rng=seed).points.shape == (0, 2)
        return
    if 64 * nz < n:
        with pytest.raises(ParameterError):
            stipple(d, n, method=method, rng=seed)
        return
    res = stipple(d, n, method=method, rng=seed)
    assert _inside(res, (h, w))
    assert res.points.shape[0] >= 1
    if method == "wvs":
        assert res.points.shape[0] == n


@pytest.mark.parametrize("sampler", [stratified_points, iid_points])
def test_start_samplers_follow_darkness(sampler) -> None:  # type: ignore[no-untyped-def]
    d = np.zeros((40, 50))
    d[5:15, 5:20] = 0.25
    d[20:35, 30:45] = 1.0
    d[0, 49] = 1e-12  # a nearly white pixel at the very end of the mass
    n = 4000
    p = sampler(d, n, np.random.default_rng(0))
    i = p[:, 1].astype(int)
    j = p[:, 0].astype(int)
    assert np.all(d[i, j] > 0)
    share = np.mean(d[i, j] == 1.0)
    expect = d[20:35, 30:45].sum() / d.sum()
    tol = (
        0.002 if sampler is stratified_points else 0.03
    )  # stratification: one point per share of mass
    assert share == pytest.approx(expect, abs=tol)
