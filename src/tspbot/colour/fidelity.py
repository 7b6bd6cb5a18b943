"""Colour fidelity: CIEDE2000 between two images seen at the stipple spacing."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import gaussian_filter
from skimage.color import deltaE_ciede2000, rgb2lab

from tspbot.colour import _inkmodel as _ink
from tspbot.colour.ink import check_rgb, reconstruct
from tspbot.errors import ParameterError

if TYPE_CHECKING:
    from tspbot.colour.separate import Separation

__all__ = ["color_fidelity", "separation_fidelity", "stipple_spacing"]


def stipple_spacing(shape: tuple[int, ...], n_points: int) -> float:
    """Mean spacing ``sqrt(H * W / N)`` in pixels of ``n_points`` points over an image of ``shape``."""
    if n_points <= 0:
        raise ParameterError(f"n_points must be positive, got {n_points}")
    return float(np.sqrt(shape[0] * shape[1] / n_points))


def _blur(rgb: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return rgb
    # average light, not encoded values: what the eye does with dots closer than it resolves
    lin = _ink.srgb_to_linear(rgb)
    return _ink.linear_to_srgb(gaussian_filter(lin, sigma=(sigma, sigma, 0), mode="reflect"))


def color_fidelity(reference_rgb: np.ndarray, test_rgb: np.ndarray, *,
                   sigma_px: float) -> dict[str, float]:
    """Mean and 95th-percentile CIEDE2000 between two images blurred at ``sigma_px``.

    Both images are blurred in linear light with a Gaussian of ``sigma_px`` pixels (use the stipple
    spacing, :func:`stipple_spacing`), then compared pixel by pixel in CIELAB (D65).

    Parameters
    ----------
    reference_rgb, test_rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1], same shape.
    sigma_px : float
        Blur in pixels, >= 0.

    Returns
    -------
    dict
        ``{"delta_e_mean": float, "delta_e_p95": float}`` (ΔE00 units; ~1 is a just-noticeable
        difference, >10 a different colour).
    """
    a, b = check_rgb(reference_rgb), check_rgb(test_rgb)
    if a.shape != b.shape:
        raise ParameterError(f"images differ in shape: {a.shape} vs {b.shape}; resize one first")
    if not np.isfinite(sigma_px) or sigma_px < 0:
        raise ParameterError(f"sigma_px must be >= 0, got {sigma_px!r}")
    de = deltaE_ciede2000(rgb2lab(_blur(a, sigma_px)), rgb2lab(_blur(b, sigma_px)))
    return {"delta_e_mean": float(de.mean()), "delta_e_p95": float(np.percentile(de, 95))}


def separation_fidelity(rgb: np.ndarray, separation: Separation, *, sigma_px: float) -> dict[str, float]:
    """:func:`color_fidelity` of the image the separation's channels rebuild with the ink model."""
    test = reconstruct(separation.pens, separation.channels, paper=separation.paper)
    return color_fidelity(rgb, test, sigma_px=sigma_px)
