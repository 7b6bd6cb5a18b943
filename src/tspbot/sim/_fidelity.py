"""Tone and colour fidelity of a rendered result against a reference image."""

from __future__ import annotations

import numpy as np

from tspbot.errors import ParameterError


def _as_float_rgb(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] < 3:
        raise ParameterError(f"expected an (H, W, 3) image, got shape {a.shape}")
    a = a[..., :3]
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    a = a.astype(np.float64)
    if a.min() < -1e-6 or a.max() > 1 + 1e-6:
        raise ParameterError("float images must hold sRGB values in [0, 1]")
    return np.clip(a, 0.0, 1.0)


def fidelity(reference: np.ndarray, result: np.ndarray, *, sigma_px: float) -> dict[str, float]:
    """Compare ``result`` with ``reference`` after the same Gaussian blur (the eye's view from afar).

    The reference is resized (bilinear) to the result's size. Returns ``psnr_tone`` (dB, darkness
    ``1 - luminance`` with peak 1), ``ssim_tone``, ``delta_e_mean`` and ``delta_e_p95`` (CIEDE2000).
    """
    from scipy.ndimage import gaussian_filter
    from skimage.color import deltaE_ciede2000, rgb2lab
    from skimage.metrics import structural_similarity
    from skimage.transform import resize

    if not (np.isfinite(sigma_px) and sigma_px > 0):
        raise ParameterError(f"sigma_px must be positive, got {sigma_px!r}")
    res = _as_float_rgb(result)
    ref = _as_float_rgb(reference)
    if ref.shape[:2] != res.shape[:2]:
        ref = np.clip(resize(ref, res.shape[:2] + (3,), order=1, anti_aliasing=True), 0, 1)
    blur = [gaussian_filter(x, sigma=(sigma_px, sigma_px, 0), mode="reflect") for x in (ref, res)]
    w = np.array([0.299, 0.587, 0.114])
    d_ref, d_res = (1.0 - b @ w for b in blur)
    mse = float(np.mean((d_ref - d_res) ** 2))
    psnr = float("inf") if mse == 0 else float(10 * np.log10(1.0 / mse))
    win = min(7, min(d_ref.shape) - (1 - min(d_ref.shape) % 2))  # odd, within the image
    if win < 3:
        raise ParameterError(f"images of {d_ref.shape} px are too small to compare")
    ssim = float(structural_similarity(d_ref, d_res, data_range=1.0, win_size=win))
    de = deltaE_ciede2000(rgb2lab(blur[0]), rgb2lab(blur[1]))
    return {
        "psnr_tone": psnr,
        "ssim_tone": ssim,
        "delta_e_mean": float(np.mean(de)),
        "delta_e_p95": float(np.percentile(de, 95)),
        "sigma_px": float(sigma_px),
    }
