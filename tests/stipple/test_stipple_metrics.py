"""The stippling metrics behave as BENCHMARKS.md defines them."""

from __future__ import annotations

import numpy as np
import pytest

from tspbot.stipple import metrics


def test_splat_conserves_mass_and_places_centres() -> None:
    rng = np.random.default_rng(0)
    p = rng.random((500, 2)) * [30, 20]
    s = metrics.splat_bilinear(p, (20, 30))
    assert s.sum() == pytest.approx(500)
    one = metrics.splat_bilinear(np.array([[3.5, 2.5]]), (5, 6))
    assert one[2, 3] == pytest.approx(1.0)
    half = metrics.splat_bilinear(np.array([[4.0, 2.5]]), (5, 6))
    assert half[2, 3] == pytest.approx(0.5)
    assert half[2, 4] == pytest.approx(0.5)


def test_tone_fidelity_ranks_grid_above_random() -> None:
    d = np.full((64, 64), 0.5)
    g = (np.mgrid[0:32, 0:32].reshape(2, -1).T * 2 + 1.0)[:, ::-1]  # a regular grid, 1 per 4 px
    rnd = np.random.default_rng(1).random((1024, 2)) * 64
    tg = metrics.tone_fidelity(g, d)
    tr = metrics.tone_fidelity(rnd, d)
    assert tg["psnr"] > tr["psnr"] + 10
    assert tg["ssim"] > tr["ssim"]


def test_local_regularity_hex_and_poisson() -> None:
    d = np.full((200, 200), 0.6)
    # a hexagonal lattice is the ideal: ratio ~1
    a = 4.0
    pts = [((i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2) for i in range(50) for j in range(58)]
    hexa = np.array(pts) + 0.5
    hexa = hexa[(hexa[:, 0] < 200) & (hexa[:, 1] < 200)]
    assert metrics.local_regularity(hexa, d) == pytest.approx(1.0, abs=0.05)
    rnd = np.random.default_rng(2).random((hexa.shape[0], 2)) * 200
    assert metrics.local_regularity(rnd, d) == pytest.approx(0.5, abs=0.06)


def test_e_low_poisson_is_one() -> None:
    rnd = np.random.default_rng(3).random((4000, 2)) * 128
    assert metrics.blue_noise_e_low(rnd, (128, 128)) == pytest.approx(1.0, abs=0.25)


def test_tone_ramp_error() -> None:
    ramp = metrics.tone_ramp(32, 160)
    assert ramp[0, 0] == 0.0
    assert ramp[0, -1] == 1.0
    # points placed exactly at the darkness share per band give zero error
    col = ramp.sum(axis=0)
    pts = []
    for j, c in enumerate(col):
        pts += [(j + 0.5, 1.0)] * int(np.rint(c))
    assert metrics.tone_ramp_error(np.array(pts), ramp) < 0.02
    uniform = np.random.default_rng(4).random((3000, 2)) * [160, 32]
    assert metrics.tone_ramp_error(uniform, ramp) > 0.5


def test_count_error() -> None:
    assert metrics.count_error(103, 100) == pytest.approx(0.03)
