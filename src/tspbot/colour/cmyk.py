"""sRGB to CMYK with grey-component replacement (black generation).

With ``C0, M0, Y0 = 1 - R, 1 - G, 1 - B`` (sRGB-encoded values) and the grey component
``g = min(C0, M0, Y0)``, black is generated linearly, ``K = gcr * g`` (``gcr`` in [0, 1]: 0 is plain
CMY with no black, the naive conversion; 1 is full GCR, where the grey component is printed in black
alone), and removed from the colours by under-colour removal ``C = (C0 - K) / (1 - K)`` (and the same
for M, Y), which keeps ``(1 - C)(1 - K) = 1 - C0``. A neutral grey therefore maps to black alone under
full GCR.
"""

from __future__ import annotations

import numpy as np

from tspbot.colour.ink import check_rgb
from tspbot.errors import ParameterError

__all__ = ["rgb_to_cmyk"]


def rgb_to_cmyk(rgb: np.ndarray, *, gcr: float = 1.0) -> np.ndarray:
    """CMYK channels of an sRGB image.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1].
    gcr : float
        Grey-component replacement strength in [0, 1] (see the module docstring).

    Returns
    -------
    ndarray, shape (4, H, W)
        Cyan, magenta, yellow, black coverages in [0, 1].
    """
    if not (0.0 <= float(gcr) <= 1.0):
        raise ParameterError(f"gcr must lie in [0, 1], got {gcr!r}")
    rgb = check_rgb(rgb)
    cmy0 = 1.0 - np.moveaxis(rgb, 2, 0)
    k = float(gcr) * cmy0.min(axis=0)
    denom = 1.0 - k
    safe = denom > 1e-12
    cmy = np.where(safe, (cmy0 - k) / np.where(safe, denom, 1.0), 0.0)
    return np.clip(np.concatenate([cmy, k[None]], axis=0), 0.0, 1.0)
