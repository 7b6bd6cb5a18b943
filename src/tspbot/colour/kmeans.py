"""A palette clustered from the image's own colours (``--palette kmeans:K``).

The image's pixels (a seeded subsample) are clustered in CIELAB with k-means++ and Lloyd iterations
(``scipy.cluster.vq.kmeans2``). Pixels within ΔE76 < :data:`PAPER_DELTA_E` of the paper are background and
are left out: white paper is never a pen. Each cluster becomes one pen whose hue is the cluster's mean
optical-density direction and whose strength reaches the cluster's darkest pixels (the 95th percentile
of their density along that direction), so that a pixel of the cluster is a coverage <= 1 of its pen.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.cluster.vq import kmeans2
from skimage.color import rgb2lab

from tspbot.colour import _inkmodel as _ink
from tspbot.colour.ink import check_rgb, hex_to_rgb
from tspbot.colour.palette import MIN_PEN_DENSITY
from tspbot.drawing import Pen
from tspbot.errors import InputError, ParameterError

__all__ = ["MAX_K", "PAPER_DELTA_E", "kmeans_palette"]

PAPER_DELTA_E = 8.0
MAX_K = 32


def kmeans_palette(rgb: np.ndarray, k: int, *, rng: int | np.random.Generator | None = None,
                   paper: str = "#ffffff", sample: int = 20000,
                   width_mm: float = 0.3) -> tuple[list[Pen], list[float]]:
    """Cluster the image's ink colours into at most ``k`` pens.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1].
    k : int
        Number of pens wanted, 1 to :data:`MAX_K`. Fewer come back when the image has fewer distinct ink
        colours.
    rng : int or Generator, optional
        Seed for the subsample and the k-means++ start; same seed, same palette.
    paper : str
        Paper colour ``"#rrggbb"``.
    sample : int
        Pixels clustered (a random subsample when the image has more).
    width_mm : float
        Width given to each pen.

    Returns
    -------
    pens : list of Pen
        Named ``ink1``, ``ink2``, ... from the lightest to the darkest.
    shares : list of float
        Fraction of the non-paper pixels in each pen's cluster.

    Raises
    ------
    ParameterError
        ``k`` out of range.
    InputError
        The image is blank paper.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= MAX_K:
        raise ParameterError(f"kmeans:K needs K between 1 and {MAX_K}, got {k!r}")
    rgb = check_rgb(rgb)
    gen = np.random.default_rng(rng)
    flat = rgb.reshape(-1, 3)
    if len(flat) > sample:
        flat = flat[np.sort(gen.choice(len(flat), size=sample, replace=False))]
    lab = rgb2lab(flat[None])[0]
    paper_lab = rgb2lab(hex_to_rgb(paper)[None, None])[0, 0]
    ink = np.linalg.norm(lab - paper_lab, axis=1) >= PAPER_DELTA_E
    if not ink.any():
        raise InputError("the image is blank paper: no pixel differs from the paper colour, so there is "
                         "nothing to draw")
    lab, flat = lab[ink], flat[ink]
    k_eff = int(min(k, len(np.unique(np.round(lab, 1), axis=0))))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # empty clusters are dropped below
        try:
            centres, labels = kmeans2(lab, k_eff, iter=30, minit="++", rng=gen)
        except TypeError:  # SciPy < 1.15 names it seed
            centres, labels = kmeans2(lab, k_eff, iter=30, minit="++", seed=gen)
    dens = _ink.image_densities(flat[None], hex_to_rgb(paper))
    d_max = -np.log(_ink.T_MIN)
    found = []
    for c in range(k_eff):
        m = labels == c
        if not m.any():
            continue
        mean = dens[m].mean(axis=0)
        norm = np.linalg.norm(mean)
        if norm <= 0:
            continue
        u = mean / norm
        strength = float(np.quantile(dens[m] @ u, 0.95))
        pen_d = np.minimum(u * strength, d_max)
        if pen_d.max() < MIN_PEN_DENSITY:
            continue
        srgb = _ink.linear_to_srgb(np.exp(-pen_d))  # a pen's colour is its ink on white paper
        hexc = "#" + "".join(f"{round(v * 255):02x}" for v in srgb)
        found.append((float(centres[c, 0]), hexc, float(m.mean())))
    if not found:
        raise InputError("the image's colours are all too close to the paper to be drawn")
    found.sort(key=lambda t: -t[0])  # lightest first, the usual drawing order
    pens, shares, seen = [], [], set()
    for _, hexc, share in found:
        if hexc in seen:  # two clusters that became the same pen
            continue
        seen.add(hexc)
        pens.append(Pen(name=f"ink{len(pens) + 1}", color=hexc, width_mm=width_mm))
        shares.append(share)
    return pens, shares
