"""Stippling: place N points whose density follows a darkness channel.

Two methods share one compiled raster kernel (:mod:`tspbot.stipple._raster`), which assigns every
pixel, or every sub-sample of a pixel, to its exact nearest point and accumulates each cell's mass,
centroid and second moments in the same pass:

- ``"lbg"`` (default), weighted Linde-Buzo-Gray stippling (Deussen, Spicker and Zheng, ACM TOG
  36(6), 2017): cells heavier than ``(1 + h/2)`` times the target mass split along their principal
  axis, cells lighter than ``(1 - h/2)`` times the target vanish, the others move to their
  centroids; the hysteresis ``h`` grows every iteration. The final count is close to, not exactly,
  ``n_points``.
- ``"wvs"``, weighted Voronoi stippling (Secord, NPAR 2002): weighted Lloyd iterations at fixed N.

Both start from points drawn in proportion to darkness, stratified along a Hilbert curve.
Coordinates are pixels, x right, y down, pixel (i, j) centred at (j + .5, i + .5).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tspbot.stipple._core import RngLike, StippleResult, stipple_channels_impl, stipple_impl

__all__ = ["StippleResult", "stipple", "stipple_channels"]


def stipple(
    darkness: np.ndarray,
    n_points: int,
    *,
    method: str = "lbg",
    rng: RngLike = None,
    supersample: str | int = "auto",
    max_iterations: int | None = None,
    hysteresis: float = 0.3,
    hysteresis_step: float = 0.02,
    tol: float | None = None,
) -> StippleResult:
    """Stipple one darkness channel.

    Parameters
    ----------
    darkness : ndarray, shape (H, W)
        Ink coverage in [0, 1] (0 = white paper, 1 = full ink), one value per pixel.
    n_points : int
        Points wanted (> 0). LBG returns close to this many (typically within a few per cent); WVS
        exactly.
    method : {"lbg", "wvs"}
        Weighted LBG (default) or weighted Voronoi (Lloyd) stippling.
    rng : None, int or numpy.random.Generator
        Seed of the darkness-proportional start; the same seed gives the same points.
    supersample : "auto" or int in 1..8
        Sub-samples per pixel side used to measure cells. ``"auto"`` uses 1 while there are at least
        50 non-white pixels per point, otherwise the least factor >= 2 that gives 20 sub-samples per
        point.
    max_iterations : int, optional
        Iteration cap (default 60 for LBG, 50 for WVS).
    hysteresis, hysteresis_step : float
        LBG only: initial hysteresis ``h`` and its growth per iteration.
    tol : float, optional
        Stopping rule. LBG: stop once splits + removals <= ``tol * n_points`` (default 1e-3). WVS:
        stop once the rms point shift of an iteration is below ``tol`` times the mean spacing
        (default 1e-2).

    Returns
    -------
    StippleResult
        ``points`` (N, 2) float64 in pixels, inside ``[0, W] x [0, H]``; ``iterations``; ``seconds``
        (wall clock); ``method``; ``stats`` (per-iteration counts, splits and removals, final count,
        supersample factor, convergence). An all-white channel gives zero points.

    Raises
    ------
    ParameterError
        ``n_points <= 0``, darkness not a finite (H, W) array in [0, 1], a bad option, or more
        points than the channel's non-white sub-samples can hold.

    Examples
    --------
    >>> import numpy as np
    >>> ramp = np.tile(np.linspace(0, 1, 64), (32, 1))
    >>> res = stipple(ramp, 200, rng=1)
    >>> res.points.shape[1], abs(res.points.shape[0] - 200) <= 20
    (2, True)
    """
    return stipple_impl(
        darkness,
        n_points,
        method=method,
        rng=rng,
        supersample=supersample,
        max_iterations=max_iterations,
        hysteresis=hysteresis,
        hysteresis_step=hysteresis_step,
        tol=tol,
    )


def stipple_channels(
    channels: np.ndarray,
    counts: Sequence[int],
    *,
    method: str = "lbg",
    rng: RngLike = None,
    **options: Any,
) -> list[StippleResult]:
    """Stipple several channels, in parallel threads where cores allow.

    Parameters
    ----------
    channels : ndarray, shape (K, H, W)
        One darkness channel in [0, 1] per pen.
    counts : sequence of K ints
        Points per channel; 0 gives an empty result for that channel.
    method : {"lbg", "wvs"}
    rng : None, int or numpy.random.Generator
        Split into K independent child seeds (``SeedSequence.spawn``), so results do not depend on
        thread scheduling or on the number of cores.
    **options
        Passed to :func:`stipple` (``supersample``, ``max_iterations``, ``hysteresis``, ...).

    Returns
    -------
    list of StippleResult
        One per channel, in channel order.
    """
    return stipple_channels_impl(channels, counts, method=method, rng=rng, **options)
