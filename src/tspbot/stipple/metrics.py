"""Stippling quality metrics, exactly as ``BENCHMARKS.md`` (section "Stippling") defines them.

Notation: darkness ``D`` (H, W) in [0, 1], points (N, 2) in pixels (x right, y down, pixel (i, j)
centred at (j + .5, i + .5)), mean spacing ``s = sqrt(H * W / N)`` in pixels.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

__all__ = [
    "all_metrics",
    "blue_noise_e_low",
    "count_error",
    "local_regularity",
    "splat_bilinear",
    "tone_fidelity",
    "tone_ramp",
    "tone_ramp_error",
]


def _points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    return p


def splat_bilinear(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Each point as a unit mass shared bilinearly between the four nearest pixel centres.

    Returns an (H, W) float64 array summing to N; mass beyond the outer pixel centres stays on the
    edge.
    """
    p = _points(points)
    h, w = shape
    u = np.clip(p[:, 0] - 0.5, 0.0, w - 1.0)
    v = np.clip(p[:, 1] - 0.5, 0.0, h - 1.0)
    j0 = np.minimum(np.floor(u).astype(np.int64), max(w - 2, 0))
    i0 = np.minimum(np.floor(v).astype(np.int64), max(h - 2, 0))
    fu = u - j0
    fv = v - i0
    j1 = np.minimum(j0 + 1, w - 1)
    i1 = np.minimum(i0 + 1, h - 1)
    out = np.zeros(h * w)
    for ii, jj, ww in (
        (i0, j0, (1 - fu) * (1 - fv)),
        (i0, j1, fu * (1 - fv)),
        (i1, j0, (1 - fu) * fv),
        (i1, j1, fu * fv),
    ):
        out += np.bincount(ii * w + jj, weights=ww, minlength=h * w)
    return out.reshape(h, w)


def _spacing(shape: tuple[int, int], n: int) -> float:
    return math.sqrt(shape[0] * shape[1] / n)


def tone_fidelity(
    points: np.ndarray, darkness: np.ndarray, *, sigma_scale: float = 1.0
) -> dict[str, float]:
    """PSNR (peak 1, dB) and SSIM of the blurred, rescaled point density vs the blurred darkness.

    ``sigma_scale = 1`` gives PSNR1/SSIM1 (blur sigma = s), 2 gives PSNR2/SSIM2.
    Returns ``{"psnr": dB, "ssim": [-1, 1]}``.
    """
    from skimage.metrics import structural_similarity

    d = np.asarray(darkness, dtype=np.float64)
    p = _points(points)
    n = p.shape[0]
    if n == 0:
        return {"psnr": float("nan"), "ssim": float("nan")}
    sigma = sigma_scale * _spacing(d.shape, n)
    target = ndimage.gaussian_filter(d, sigma=sigma, mode="reflect")
    est = ndimage.gaussian_filter(splat_bilinear(p, d.shape), sigma=sigma, mode="reflect")
    est *= d.sum() / n
    mse = float(np.mean((target - est) ** 2))
    psnr = float("inf") if mse == 0 else 10.0 * math.log10(1.0 / mse)
    ssim = float(structural_similarity(target, est, data_range=1.0))
    return {"psnr": psnr, "ssim": ssim}


def count_error(n: int, n_requested: int) -> float:
    """``(N - N_requested) / N_requested`` (a fraction, not per cent)."""
    return (n - n_requested) / n_requested


def local_regularity(
    points: np.ndarray, darkness: np.ndarray, *, min_density: float = 0.1
) -> float:
    """lrho_avg: nearest-neighbour distance over the local hexagonal spacing, averaged where Db >=
    0.1.

    The hexagonal spacing is ``sqrt(2 / (sqrt(3) * rho))`` with ``rho = N * Db / sum(D)`` points per
    px² and ``Db`` the darkness blurred with sigma = s. Poisson points give about 0.47, ideal about
    0.9-1.0.
    """
    d = np.asarray(darkness, dtype=np.float64)
    p = _points(points)
    n = p.shape[0]
    if n < 2:
        return float("nan")
    db = ndimage.gaussian_filter(d, sigma=_spacing(d.shape, n), mode="reflect")
    dist, _ = cKDTree(p).query(p, k=2)
    nn = dist[:, 1]
    j = np.clip(p[:, 0].astype(np.int64), 0, d.shape[1] - 1)
    i = np.clip(p[:, 1].astype(np.int64), 0, d.shape[0] - 1)
    dbp = db[i, j]
    keep = dbp >= min_density
    if not np.any(keep):
        return float("nan")
    rho = n * dbp[keep] / d.sum()
    hexa = np.sqrt(2.0 / (math.sqrt(3.0) * rho))
    return float(np.mean(nn[keep] / hexa))


def blue_noise_e_low(
    points: np.ndarray, shape: tuple[int, int], *, band: tuple[float, float] = (0.1, 0.5)
) -> float:
    """Low-frequency power of points stippled on a constant grey, relative to Poisson points (= 1).

    The point counts per pixel, minus their mean, are windowed (2-D Hann), Fourier-transformed and
    normalised by the Poisson expectation ``lambda * sum(window²)``; the radially averaged power is
    then averaged over ``band[0] < f * s < band[1]`` (f in cycles per pixel).
    """
    p = _points(points)
    h, w = shape
    n = p.shape[0]
    j = np.clip(p[:, 0].astype(np.int64), 0, w - 1)
    i = np.clip(p[:, 1].astype(np.int64), 0, h - 1)
    c = np.bincount(i * w + j, minlength=h * w).reshape(h, w).astype(np.float64)
    lam = n / (h * w)
    win = np.outer(np.hanning(h), np.hanning(w))
    f = np.fft.fft2(win * (c - lam))
    power = np.abs(f) ** 2 / (lam * np.sum(win**2))
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    fr = np.sqrt(fx**2 + fy**2) * _spacing(shape, n)
    sel = (fr > band[0]) & (fr < band[1])
    # radial average: mean of ring means over fine radial bins inside the band
    bins = np.linspace(band[0], band[1], 17)
    idx = np.digitize(fr[sel], bins) - 1
    vals = power[sel]
    ring = [vals[idx == b].mean() for b in range(16) if np.any(idx == b)]
    return float(np.mean(ring))


def tone_ramp(height: int = 128, width: int = 512) -> np.ndarray:
    """The horizontal 255 -> 0 grey ramp as darkness (H, W): 0 at the left edge, 1 at the right
    edge."""
    gray = np.round(np.linspace(255.0, 0.0, width))
    return np.tile(1.0 - gray / 255.0, (height, 1))


def tone_ramp_error(points: np.ndarray, darkness: np.ndarray, *, bands: int = 16) -> float:
    """Mean absolute relative error between the share of points and the share of darkness in
    vertical bands."""
    d = np.asarray(darkness, dtype=np.float64)
    p = _points(points)
    w = d.shape[1]
    edges = np.linspace(0, w, bands + 1)
    col = d.sum(axis=0)
    cols = np.arange(w) + 0.5
    dark = np.array([col[(cols >= edges[b]) & (cols < edges[b + 1])].sum() for b in range(bands)])
    cnt, _ = np.histogram(p[:, 0], bins=edges)
    dshare = dark / dark.sum()
    pshare = cnt / max(p.shape[0], 1)
    ok = dshare > 0
    return float(np.mean(np.abs(pshare[ok] - dshare[ok]) / dshare[ok]))


def all_metrics(points: np.ndarray, darkness: np.ndarray, n_requested: int) -> dict[str, float]:
    """PSNR1, SSIM1, PSNR2, lrho_avg and count error of one stipple against its darkness."""
    t1 = tone_fidelity(points, darkness)
    t2 = tone_fidelity(points, darkness, sigma_scale=2.0)
    return {
        "n": int(np.asarray(points).shape[0]),
        "psnr1": t1["psnr"],
        "ssim1": t1["ssim"],
        "psnr2": t2["psnr"],
        "lrho_avg": local_regularity(points, darkness),
        "count_err": count_error(int(np.asarray(points).shape[0]), n_requested),
    }
