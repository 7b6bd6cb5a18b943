"""The subtractive ink model: coverages of given pens for an image, and the image they make.

Optical densities add (Beer-Lambert): a pixel covered by pens ``k`` with coverages ``x_k`` in [0, 1]
reflects, per linear-light channel ``c``, ``paper_c * prod_k T_{k,c} ** x_k``, where ``T_k`` is pen
``k``'s sRGB colour linearised (its reflectance at full coverage on white paper, at least 0.01).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tspbot.colour import _inkmodel as _ink
from tspbot.drawing import Pen
from tspbot.errors import ParameterError

__all__ = ["hex_to_rgb", "ink_coverages", "reconstruct"]


def hex_to_rgb(color: str) -> np.ndarray:
    """``"#rrggbb"`` to sRGB floats in [0, 1], shape (3,)."""
    h = color.lstrip("#")
    if len(h) != 6:
        raise ParameterError(f"colour {color!r} is not of the form #rrggbb")
    return np.array([int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4)])


def _pen_matrix(pens: Sequence[Pen]) -> np.ndarray:
    if len(pens) == 0:
        raise ParameterError("need at least one pen")
    return _ink.pen_densities(np.array([hex_to_rgb(p.color) for p in pens]))


def check_rgb(rgb: np.ndarray) -> np.ndarray:
    """Validate an sRGB image (H, W, 3) with values in [0, 1]; return it as float64."""
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ParameterError(f"expected an sRGB image of shape (H, W, 3), got shape {a.shape}; "
                             "load images with tspbot.imageio.load_image")
    a = a.astype(np.float64, copy=False)
    if not np.all(np.isfinite(a)) or a.min() < 0.0 or a.max() > 1.0:
        raise ParameterError("image values must be finite sRGB floats in [0, 1]; "
                             "load images with tspbot.imageio.load_image")
    return a


def ink_coverages(rgb: np.ndarray, pens: Sequence[Pen], *, paper: str = "#ffffff",
                  economy: float = _ink.ECONOMY) -> np.ndarray:
    """Per-pixel coverages of ``pens`` that best reproduce ``rgb`` under the ink model.

    Solves, for every pixel at once, ``min |A x - d|^2 + ridge |x|^2 + 2 economy sum_k |a_k| x_k`` over
    ``0 <= x <= 1`` (``d`` the pixel's optical density over the paper, ``a_k`` the columns of ``A``, the
    pens' densities) with a compiled active-set method; see ``tspbot.colour._inkmodel``.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1].
    pens : sequence of Pen, length K
    paper : str
        Paper colour ``"#rrggbb"``.
    economy : float
        Weight of the ink used in the objective; a tie-breaker that prefers one matching pen over a mix
        (black over cyan + magenta + yellow).

    Returns
    -------
    ndarray, shape (K, H, W)
        Coverages in [0, 1].

    Notes
    -----
    A channel darker than the darkest pen (linear reflectance below 0.01 of the paper's) is matched only
    down to that floor, so that black areas get the black pen rather than every ink piled up; the
    fidelity lost there is the palette's gamut limit.
    """
    rgb = check_rgb(rgb)
    H, W, _ = rgb.shape
    A = _pen_matrix(pens)
    Q, _ = _ink.qp_terms(A, np.zeros((0, 3)), economy=economy)
    weights = economy * np.linalg.norm(A, axis=0)
    paper_lin = np.clip(_ink.srgb_to_linear(hex_to_rgb(paper)), _ink.T_MIN, 1.0)
    X = _ink.coverages_from_rgb(np.ascontiguousarray(rgb.reshape(-1, 3)), A, Q, weights, paper_lin)
    return X.reshape(len(pens), H, W)


def reconstruct(pens: Sequence[Pen], channels: np.ndarray, *, paper: str = "#ffffff") -> np.ndarray:
    """The image that coverages ``channels`` of ``pens`` make on ``paper`` under the ink model.

    Parameters
    ----------
    pens : sequence of Pen, length K
    channels : ndarray, shape (K, H, W)
        Coverages in [0, 1].
    paper : str
        Paper colour ``"#rrggbb"``.

    Returns
    -------
    ndarray, shape (H, W, 3)
        sRGB in [0, 1].
    """
    ch = np.asarray(channels, dtype=np.float64)
    if ch.ndim != 3 or ch.shape[0] != len(pens):
        raise ParameterError(f"channels must have shape (K, H, W) with K = {len(pens)} pens, "
                             f"got {ch.shape}")
    A = _pen_matrix(pens)
    K, H, W = ch.shape
    x = np.clip(ch.reshape(K, -1).T, 0.0, 1.0)
    lin = _ink.reconstruct_linear(A, x, hex_to_rgb(paper))
    return _ink.linear_to_srgb(lin).reshape(H, W, 3)
