"""Measuring what a drawn tour covers: the renders the coverage model of :mod:`tspbot.colour.tone` is fitted to.

:func:`measure_patch_coverage` stipples a flat patch at a given density, solves its tour, runs the path
stage and renders the result like the preview; the ink coverage in the patch's interior (in linear light,
as the fidelity figures average it) is one sample. :func:`fit_coverage_model` fits the model's constants
to such samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tspbot.colour.tone import DEFAULT_MODEL, CoverageModel
from tspbot.errors import ParameterError

__all__ = ["CoverageSample", "draw_channel", "fit_coverage_model", "measure_patch_coverage"]


@dataclass(frozen=True)
class CoverageSample:
    """One measured patch: its settings, density (points per mm²) and rendered coverage."""

    density: float
    width_mm: float
    d_eps: float
    kappa_eps: float
    coverage: float
    tour_length_per_mm2: float


def draw_channel(channel: np.ndarray, n_points: int, *, mm_per_px: float, width_mm: float = 0.3,
                 d_eps: float = 0.5, kappa_eps: float = 2.0, seed: int = 0,
                 kicks_per_point: float = 2.0):
    """Stipple ``channel``, tour and smooth it like ``art`` does; returns ``(Drawing, tour_length_mm)``.

    Parameters
    ----------
    channel : ndarray, shape (H, W)
        Stipple density in [0, 1].
    n_points : int
        Stipples.
    mm_per_px : float
        Canvas size of a channel pixel.
    width_mm, d_eps, kappa_eps : float
        Pen width and the path stage's settings.
    seed : int
        Seed of the stippling and the tour.
    kicks_per_point : float
        TSP search effort.
    """
    from tspbot.drawing import Drawing, Layer, Pen, Stroke
    from tspbot.path import optimize_path
    from tspbot.stipple import stipple
    from tspbot.tour import solve_tour

    ch = np.asarray(channel, dtype=np.float64)
    pts = stipple(ch, int(n_points), rng=seed).points * float(mm_per_px)
    tour = solve_tour(pts, max_kicks=int(kicks_per_point * len(pts)), seed=seed, closed=True)
    tp = pts[tour.order]
    length = float(np.hypot(*np.diff(np.vstack([tp, tp[:1]]), axis=0).T).sum())
    path = optimize_path(tp, d_eps=d_eps, kappa_eps=kappa_eps, closed=True, measure=False)
    h, w = ch.shape
    drawing = Drawing(w * mm_per_px, h * mm_per_px,
                      [Layer(Pen("black", "#000000", width_mm),
                             [Stroke(path.points, path.beziers, closed=True)])])
    return drawing, length


def measure_patch_coverage(density: float, *, width_mm: float = 0.3, d_eps: float = 0.5,
                           kappa_eps: float = 2.0, side_mm: float = 24.0, margin_mm: float = 3.0,
                           seed: int = 1) -> CoverageSample:
    """Rendered ink coverage of a flat patch stippled at ``density`` points per mm².

    The patch is ``side_mm`` square, rendered at the preview's 150 dpi; the coverage is ``1 - mean
    linear reflectance`` over the patch less a ``margin_mm`` border (where the tour turns back).
    """
    from tspbot.colour._inkmodel import srgb_to_linear
    from tspbot.sim.render import render_drawing

    if not (np.isfinite(density) and density > 0):
        raise ParameterError(f"density must be a positive number of points per mm², got {density!r}")
    if not (side_mm > 2 * margin_mm >= 0):
        raise ParameterError("the patch must be wider than twice its margin")
    px = max(8, round(side_mm * 2))
    n = max(3, round(density * side_mm ** 2))
    drawing, length = draw_channel(np.ones((px, px)), n, mm_per_px=side_mm / px, width_mm=width_mm,
                                   d_eps=d_eps, kappa_eps=kappa_eps, seed=seed)
    img = render_drawing(drawing)
    m = round(margin_mm * img.shape[0] / side_mm)
    inner = img[m:img.shape[0] - m, m:img.shape[1] - m, 0].astype(np.float64) / 255.0
    cov = 1.0 - float(srgb_to_linear(inner).mean())
    return CoverageSample(n / side_mm ** 2, width_mm, d_eps, kappa_eps, cov, length / side_mm ** 2)


def fit_coverage_model(samples: Sequence[CoverageSample], *,
                       start: CoverageModel = DEFAULT_MODEL) -> tuple[CoverageModel, dict[str, float]]:
    """Least-squares fit of the model's constants to measured samples.

    ``tour_constant`` is the median measured tour length per area over ``sqrt(density)``; the other
    constants (gain, turn and simplify lengths, both exponents) are fitted to the coverages. Returns the
    model and ``{"rms", "max_abs", "n"}`` of its residuals.
    """
    from scipy.optimize import least_squares

    if len(samples) < 6:
        raise ParameterError(f"fitting needs at least 6 samples, got {len(samples)}")
    rho = np.array([s.density for s in samples])
    beta = float(np.median([s.tour_length_per_mm2 / np.sqrt(s.density) for s in samples]))
    cov = np.array([s.coverage for s in samples])

    def model_of(p: np.ndarray) -> CoverageModel:
        return CoverageModel(gain=p[0], tour_constant=beta, turn_length=p[1], simplify_length=p[2],
                             retention_exponent=p[3], overlap_exponent=p[4], knee=start.knee)

    def resid(p: np.ndarray) -> np.ndarray:
        m = model_of(p)
        return np.array([m.coverage(r, s.width_mm, s.d_eps, s.kappa_eps) for r, s in zip(rho, samples, strict=True)]) - cov

    p0 = [start.gain, start.turn_length, start.simplify_length, start.retention_exponent,
          start.overlap_exponent]
    res = least_squares(resid, p0, bounds=([0.5, 0, 0, 0.5, 1], [3, 5, 5, 8, 20]))
    r = res.fun
    return model_of(res.x), {"rms": float(np.sqrt(np.mean(r ** 2))), "max_abs": float(np.abs(r).max()),
                             "n": len(samples)}
