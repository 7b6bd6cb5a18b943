"""Tone-true line density: what a drawn tour covers, and the stipple density that draws a given tone.

A pen's tour through stipples of density ``rho`` (points per mm²) has a length per area of about
``beta * sqrt(rho)`` (``beta`` ~ 0.98 for LBG stipples; 1.07 for a hexagonal lattice, 0.71 for random
points). A line ``w`` mm wide therefore covers ``x = w * beta * sqrt(rho)`` of the paper while the lines
stay apart, and less once they touch. The path stage (RDP within ``d_eps``, Bézier turns of radius at least
``1 / kappa_eps``) cannot follow a tour whose spacing is below a few tenths of a millimetre: it cuts the
corners, so the drawn length per area stops growing and eventually falls as the density rises. The
:class:`CoverageModel` writes this as ::

    ell  = a / kappa_eps + b * d_eps                      (mm: spacing the path stage cannot resolve)
    eta  = 1 / (1 + (sqrt(rho) * ell) ** q)               (share of the tour's length that is drawn)
    x    = g * w * beta * sqrt(rho) * eta                 (drawn line area per area, ignoring overlaps)
    cov  = x / (1 + x ** p) ** (1 / p)                    (a soft min(x, 1): lines that touch)

with ``g`` the pen's effective width in our renders (anti-aliased edges, averaged in linear light, make a
150 dpi line look ~1.2 times its width). The constants were fitted to renders of flat patches
(``python -m benchmarks fidelity --fit``; docs/tone.md lists the data). Coverage here is *area*
coverage, as a viewer averages light: a region whose share ``c`` is under black ink reflects ``1 - c``.

:func:`drawable_separation` turns a separation into such area coverages: layers combine as overlapping
inks (a pixel under pens ``k`` with area coverages ``a_k`` reflects ``paper * prod_k (1 - a_k (1 - T_k))``
in linear light) and every pen stays within the coverage its lines can reach (the drawable gamut).
:func:`priced_coverages` does the same with every point paid for (the pipeline's separation, through
:func:`drawable_plan`): since a pen's coverage grows only with ``sqrt(density)`` and a black line darkens
every channel, a budget is spent where it buys most tone (black in the darks, colours for hue), and a
fixed number of points is met by the price of a point that takes just that many.
:func:`plan_tone` then inverts the model: per pixel, the stipple density whose drawn coverage is the
target, and the number of points that takes.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tspbot.colour import _inkmodel as _ink
from tspbot.colour.ink import check_rgb, hex_to_rgb
from tspbot.drawing import Pen
from tspbot.errors import ParameterError

__all__ = [
    "AUTO_PRICE",
    "DEFAULT_MODEL",
    "CoverageModel",
    "TonePlan",
    "apply_tone_curve",
    "black_point",
    "darkest_reflectance",
    "drawable_coverages",
    "drawable_plan",
    "drawable_separation",
    "plan_tone",
    "priced_coverages",
    "reconstruct_area",
]

#: A pen with fewer points than this is not drawn (a few scattered lines read as noise).
MIN_PEN_POINTS = 50


@dataclass(frozen=True)
class CoverageModel:
    """Drawn ink coverage of a pen's tour as a function of stipple density (see the module docstring).

    Attributes
    ----------
    gain : float
        Effective width of a rendered line over its nominal width (``g``).
    tour_constant : float
        Tour length per area over ``sqrt(density)`` (``beta``), mm per mm² per sqrt(points / mm²).
    turn_length : float
        ``a``: the path stage loses length where the spacing nears ``a / kappa_eps`` mm.
    simplify_length : float
        ``b``: ... or ``b * d_eps`` mm.
    retention_exponent : float
        ``q``: how sharply the drawn length falls off beyond that spacing (above 1 it falls, not only
        saturates).
    overlap_exponent : float
        ``p``: how sharply coverage saturates as lines touch.
    knee : float
        The darkest tone worth drawing is where one more point per area adds less than ``knee`` times
        the coverage it adds on white paper (the last few per cent of coverage cost many more points and
        are the least reliable part of the fit).
    """

    gain: float = 1.219
    tour_constant: float = 0.98
    turn_length: float = 0.863
    simplify_length: float = 0.166
    retention_exponent: float = 1.801
    overlap_exponent: float = 5.11
    knee: float = 0.2

    def as_dict(self) -> dict[str, float]:
        """The constants by name (for reports and cache keys)."""
        return {k: float(getattr(self, k)) for k in ("gain", "tour_constant", "turn_length",
                                                     "simplify_length", "retention_exponent",
                                                     "overlap_exponent", "knee")}

    @staticmethod
    def _check(width_mm: float, d_eps: float, kappa_eps: float) -> None:
        if not (np.isfinite(width_mm) and width_mm > 0):
            raise ParameterError(f"pen width must be a positive number of mm, got {width_mm!r}")
        if not (np.isfinite(d_eps) and d_eps >= 0):
            raise ParameterError(f"d_eps must be a non-negative number of mm, got {d_eps!r}")
        if not (np.isfinite(kappa_eps) and kappa_eps > 0):
            raise ParameterError(f"kappa_eps must be a positive curvature in 1/mm, got {kappa_eps!r}")

    def coverage(self, density: np.ndarray | float, width_mm: float, d_eps: float,
                 kappa_eps: float) -> np.ndarray:
        """Drawn area coverage in [0, 1] of stipples at ``density`` points per mm².

        Parameters
        ----------
        density : array_like
            Points per mm², >= 0.
        width_mm : float
            Pen width, mm.
        d_eps, kappa_eps : float
            The path stage's RDP tolerance (mm) and curvature bound (1/mm).

        Returns
        -------
        ndarray
            Same shape as ``density``.
        """
        self._check(width_mm, d_eps, kappa_eps)
        s = np.sqrt(np.maximum(np.asarray(density, dtype=np.float64), 0.0))
        ell = self.turn_length / kappa_eps + self.simplify_length * d_eps
        eta = 1.0 / (1.0 + (s * ell) ** self.retention_exponent)
        x = self.gain * width_mm * self.tour_constant * s * eta
        p = self.overlap_exponent
        return x / (1.0 + x ** p) ** (1.0 / p)

    def _table(self, width_mm: float, d_eps: float, kappa_eps: float) -> tuple[np.ndarray, np.ndarray]:
        # the rising branch of coverage(density), on a log grid up to its knee (read-only arrays,
        # computed once per pen and path settings: the priced solves and the plan ask for it often)
        self._check(width_mm, d_eps, kappa_eps)
        return _knee_table(self, float(width_mm), float(d_eps), float(kappa_eps))

    def _compute_table(self, width_mm: float, d_eps: float, kappa_eps: float
                       ) -> tuple[np.ndarray, np.ndarray]:
        rho = np.geomspace(1e-5, 1e4, 3000)
        cov = self.coverage(rho, width_mm, d_eps, kappa_eps)
        slope = np.gradient(cov, np.sqrt(rho))
        flat = np.flatnonzero(slope < self.knee * slope[0])
        top = int(flat[0]) if len(flat) else int(np.argmax(cov))
        rho, cov = rho[: top + 1], cov[: top + 1]
        rho, cov = np.concatenate([[0.0], rho]), np.concatenate([[0.0], cov])
        rho.setflags(write=False)
        cov.setflags(write=False)
        return rho, cov

    def peak(self, width_mm: float, d_eps: float, kappa_eps: float) -> tuple[float, float]:
        """``(density, coverage)`` of the darkest tone worth drawing with these lines (the knee, see
        :attr:`knee`; the path stage's losses bring it down at small ``kappa_eps`` or large ``d_eps``)."""
        rho, cov = self._table(width_mm, d_eps, kappa_eps)
        return float(rho[-1]), float(cov[-1])

    def slope(self, root_density: np.ndarray | float, width_mm: float, d_eps: float,
              kappa_eps: float) -> np.ndarray:
        """Derivative of :meth:`coverage` with respect to ``sqrt(density)`` (mm), at ``root_density``
        (the square root of points per mm²): what one more "unit of line" adds. Used by the priced
        separation (:func:`priced_coverages`), whose variables are these roots."""
        self._check(width_mm, d_eps, kappa_eps)
        s = np.maximum(np.asarray(root_density, dtype=np.float64), 0.0)
        ell = self.turn_length / kappa_eps + self.simplify_length * d_eps
        u = (s * ell) ** self.retention_exponent
        eta = 1.0 / (1.0 + u)
        gw = self.gain * width_mm * self.tour_constant
        x = gw * s * eta
        p = self.overlap_exponent
        # d(s eta)/ds = eta (1 - q u eta); d cov / dx = (1 + x^p)^(-1 - 1/p)
        return (1.0 + x ** p) ** (-1.0 - 1.0 / p) * gw * eta * (1.0 - self.retention_exponent * u * eta)

    def density(self, coverage: np.ndarray | float, width_mm: float, d_eps: float,
                kappa_eps: float) -> np.ndarray:
        """Stipple density (points per mm²) whose drawn coverage is ``coverage``: the inverse of
        :meth:`coverage` on its rising branch; coverages above :meth:`peak` give the knee's density."""
        rho, cov = self._table(width_mm, d_eps, kappa_eps)
        c = np.asarray(coverage, dtype=np.float64)
        # interpolate sqrt(density), which is close to linear in coverage below the knee
        return np.interp(c, cov, np.sqrt(rho)) ** 2


@functools.lru_cache(maxsize=64)
def _knee_table(model: CoverageModel, width_mm: float, d_eps: float, kappa_eps: float
                ) -> tuple[np.ndarray, np.ndarray]:
    return model._compute_table(width_mm, d_eps, kappa_eps)


#: The model fitted to our renders (150 dpi previews, LBG stipples, the default tour effort).
DEFAULT_MODEL = CoverageModel()


def apply_tone_curve(rgb: np.ndarray, *, gamma: float = 1.0, contrast: float = 1.0) -> np.ndarray:
    """The image's tone curve, applied to the darkness ``1 - v`` of each sRGB value ``v``.

    ``d' = clip(0.5 + contrast * (d ** gamma - 0.5), 0, 1)``: ``gamma`` below 1 darkens the mid-tones
    (0.5 -> 0.5 ** gamma), above 1 lightens them; ``contrast`` above 1 spreads the tones away from
    mid-grey (blacks blacker, lights lighter), below 1 flattens them. Paper white (``d = 0``) stays white
    unless ``contrast`` < 1. The identity at ``gamma = contrast = 1``.
    """
    for name, v in (("gamma", gamma), ("contrast", contrast)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not np.isfinite(v) \
                or v <= 0:
            raise ParameterError(f"--{name} must be a positive number (1 leaves the tones as they are), "
                                 f"got {v!r}")
    a = check_rgb(rgb)
    if gamma == 1.0 and contrast == 1.0:
        return a
    d = (1.0 - a) ** float(gamma)
    d = np.clip(0.5 + float(contrast) * (d - 0.5), 0.0, 1.0)
    return 1.0 - d


def _pen_transmittance(pens: Sequence[Pen], paper: str) -> np.ndarray:
    """Linear transmittance (K, 3) of each pen's ink on the paper (its colour over the paper's)."""
    paper_lin = np.clip(_ink.srgb_to_linear(hex_to_rgb(paper)), _ink.T_MIN, 1.0)
    lin = np.array([_ink.srgb_to_linear(hex_to_rgb(p.color)) for p in pens])
    return np.clip(lin / paper_lin[None, :], _ink.T_MIN, 1.0)


def _projected_step(x: np.ndarray, g: np.ndarray, H: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Gauss-Newton step per row for ``x`` (N, K) boxed in [0, ``upper``], from its gradient ``g``
    (N, K) and damped normal matrix ``H`` (N, K, K): variables at a bound the gradient pushes
    against stay where they are."""
    K = x.shape[1]
    eye = np.eye(K)
    fixed = ((x <= 0.0) & (g > 0)) | ((x >= upper) & (g < 0))
    free = ~fixed
    H = H * (free[:, :, None] & free[:, None, :]) + eye * fixed[:, :, None]
    g = np.where(fixed, 0.0, g)
    return np.linalg.solve(H, -g[..., None])[..., 0]


def _backtrack(x: np.ndarray, step: np.ndarray, obj: np.ndarray, objective: Any, upper: np.ndarray,
               halvings: int) -> tuple[np.ndarray, np.ndarray]:
    """Backtracking per row: the step halved until the row's ``objective`` falls (at most
    ``halvings`` times; the full Gauss-Newton step overshoots where the layers saturate). Returns the
    best rows and their objective values."""
    alpha = np.ones(len(x))
    best, best_obj = x, obj
    for _half in range(halvings):
        trial = np.clip(x + alpha[:, None] * step, 0.0, upper)
        t_obj = objective(trial)
        better = t_obj < best_obj
        best = np.where(better[:, None], trial, best)
        best_obj = np.where(better, t_obj, best_obj)
        alpha = np.where(better | (best_obj < obj), 0.0, 0.5 * alpha)
        if not alpha.any():
            break
    return best, best_obj


def drawable_coverages(rgb: np.ndarray, pens: Sequence[Pen], *, paper: str = "#ffffff",
                       caps: Sequence[float] | None = None, init: np.ndarray | None = None,
                       iterations: int = 12, economy: float = _ink.ECONOMY) -> np.ndarray:
    """Area coverages of ``pens`` that best reproduce ``rgb`` as overlapping line layers.

    Per pixel, minimises ``|D(a) - d|^2 + 2 economy sum_k |A_k| a_k`` over ``0 <= a_k <= caps[k]``, where
    ``d`` is the pixel's optical density over the paper (natural log, per linear channel),
    ``D_c(a) = -sum_k ln(1 - a_k (1 - T_kc))`` that of layers of independent lines, ``T_k`` pen ``k``'s
    transmittance and ``A_k = -ln T_k``; by projected Gauss-Newton steps (``D`` is convex in ``a``).

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1].
    pens : sequence of Pen, length K
    paper : str
        Paper colour ``"#rrggbb"``.
    caps : sequence of float, optional
        Largest coverage each pen's lines reach (:meth:`CoverageModel.peak`); default 1.
    init : ndarray, shape (K, H, W), optional
        Starting coverages (e.g. a separation's own); default none.
    iterations : int
        Gauss-Newton steps.
    economy : float
        Weight of the ink used (a tie-breaker: one matching pen over a mix).

    Returns
    -------
    ndarray, shape (K, H, W)
        Area coverages, ``0 <= a_k <= caps[k]``.
    """
    a_rgb = check_rgb(rgb)
    H, W, _ = a_rgb.shape
    K = len(pens)
    if K == 0:
        raise ParameterError("need at least one pen")
    u = np.ones(K) if caps is None else np.asarray(caps, dtype=np.float64)
    if u.shape != (K,) or not np.all(np.isfinite(u)) or np.any(u < 0) or np.any(u > 1):
        raise ParameterError(f"caps must be {K} coverages in [0, 1], got {caps!r}")
    T = _pen_transmittance(pens, paper)                      # (K, 3)
    B = 1.0 - T                                              # absorbed share per channel
    wk = economy * np.linalg.norm(-np.log(T), axis=1)        # (K,)
    paper_lin = np.clip(_ink.srgb_to_linear(hex_to_rgb(paper)), _ink.T_MIN, 1.0)
    d = -np.log(np.clip(_ink.srgb_to_linear(a_rgb.reshape(-1, 3)) / paper_lin, _ink.T_MIN, 1.0))
    if init is None:
        a = np.zeros((H * W, K))
    else:
        x = np.asarray(init, dtype=np.float64)
        if x.shape != (K, H, W):
            raise ParameterError(f"init must have shape {(K, H, W)}, got {x.shape}")
        a = np.clip(x.reshape(K, -1).T, 0.0, 1.0)
    a = np.minimum(a, u)
    eye = np.eye(K)

    def objective(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = np.maximum(1.0 - x[:, :, None] * B[None], 1e-9)  # (N, K, 3)
        r = -np.log(f).sum(axis=1) - d                       # (N, 3)
        return 0.5 * (r * r).sum(axis=1) + x @ wk, f, r

    obj, f, r = objective(a)
    for _ in range(int(iterations)):
        J = B[None] / f                                      # (N, K, 3): dD_c / da_k
        g = np.einsum("nkc,nc->nk", J, r) + wk
        # Levenberg-Marquardt damping: more pens than colour channels leave directions along which only
        # the tiny economy term pulls, and an undamped step along them would be huge
        step = _projected_step(a, g, np.einsum("nkc,njc->nkj", J, J) + 1e-2 * eye, u)
        a, _ = _backtrack(a, step, obj, lambda x: objective(x)[0], u, 8)
        obj, f, r = objective(a)
    return np.ascontiguousarray(a.T.reshape(K, H, W))


def darkest_reflectance(pens: Sequence[Pen], caps: Sequence[float], paper: str = "#ffffff") -> float:
    """Linear reflectance (relative to the paper) of the darkest grey the pens reach with every pen at its
    cap: the largest over the colour channels of ``prod_k (1 - caps_k (1 - T_kc))``."""
    T = _pen_transmittance(pens, paper)
    u = np.asarray(caps, dtype=np.float64)[:, None]
    return float(np.prod(1.0 - u * (1.0 - T), axis=0).max())


def black_point(y: np.ndarray, r: float) -> np.ndarray:
    """Black-point compensation in linear light: ``r + (1 - r) y`` maps [0, 1] onto [r, 1].

    Paper stays paper, black becomes the darkest drawable grey ``r``, and every tone keeps its order and
    its contrast ratio to the others (the ICC black-point compensation; it gave a lower ΔE00 and a
    higher SSIM on Starry Night than a soft shoulder that kept the light tones and crushed the darks).
    """
    y = np.clip(np.asarray(y, dtype=np.float64), 0.0, 1.0)
    r = float(np.clip(r, 0.0, 1.0))
    return r + (1.0 - r) * y


def drawable_separation(separation: Any, rgb: np.ndarray, caps: Sequence[float], *,
                        white: float = 0.0, levels: int = 64) -> Any:
    """A copy of ``separation`` whose channels are drawable area coverages (:func:`drawable_coverages`).

    The image's light is first mapped into the range the pens reach with :func:`black_point` at
    ``r_min`` (:func:`darkest_reflectance`) per linear channel: paper stays paper, black becomes the
    darkest drawable grey, and the tones between keep their order. The separation's own coverages
    (Beer-Lambert ink amounts, or CMYK with grey-component replacement) seed the solve, so that its
    choices (black for greys, one pen over a mix) carry over. The solve runs once per colour of the
    input quantised to ``levels`` steps per channel (a step of 1/63 is well below what a drawing
    shows).

    Parameters
    ----------
    separation : Separation
    rgb : ndarray, shape (H, W, 3)
        The image it separates, sRGB in [0, 1].
    caps : sequence of float
        The largest coverage of each pen (:meth:`CoverageModel.peak`).
    white : float
        Pixels whose darkness ``1 - (0.299 R + 0.587 G + 0.114 B)`` is below this stay paper (no pen).
    levels : int
        Quantisation of the colours solved for, per channel.
    """
    if not (np.isfinite(white) and 0.0 <= white < 1.0):
        raise ParameterError(f"--white must be a darkness in [0, 1), got {white!r}")
    a_rgb = check_rgb(rgb)
    pens = separation.pens
    K = len(pens)
    H, W, _ = a_rgb.shape
    T = _pen_transmittance(pens, separation.paper)
    r_min = darkest_reflectance(pens, caps, separation.paper)
    # an ink amount x darkens a pen's strongest channel by T ** x; as area coverage that is
    # (1 - T ** x) / (1 - T)
    t = T.min(axis=1)[:, None]
    x = np.clip(separation.channels.reshape(K, -1), 0.0, 1.0)
    init = (1.0 - t ** x) / np.maximum(1.0 - t, 1e-9)
    # quantise the input (not the mapped colours, which a small gamut crowds next to white)
    q = np.rint(a_rgb.reshape(-1, 3) * (levels - 1)).astype(np.int64)
    code = (q[:, 0] * levels + q[:, 1]) * levels + q[:, 2]
    uniq, first, back = np.unique(code, return_index=True, return_inverse=True)
    lin = _ink.srgb_to_linear(q[first] / (levels - 1.0))
    colours = _ink.linear_to_srgb(black_point(lin, r_min)).reshape(1, -1, 3)
    sol = drawable_coverages(colours, pens, paper=separation.paper, caps=caps,
                             init=init[:, first].reshape(K, 1, -1))
    cov = sol.reshape(K, -1)[:, back.ravel()].reshape(K, H, W)
    if white > 0:
        from tspbot.colour.fidelity import grey_darkness

        cov[:, grey_darkness(a_rgb) < white] = 0.0
    out = replace(separation, channels=np.ascontiguousarray(cov), dropped=list(separation.dropped),
                  stats=dict(separation.stats))
    out.stats["drawable"] = {"caps": {p.name: float(c) for p, c in zip(pens, caps, strict=True)},
                             "darkest_reflectance": r_min, "colours_solved": len(uniq),
                             "white": float(white)}
    return out


@dataclass
class TonePlan:
    """What :func:`plan_tone` returns.

    Attributes
    ----------
    channels : ndarray, shape (K, H, W)
        The stippling channel of each pen: its stipple density over the pen's largest, in [0, 1].
    targets : ndarray, shape (K, H, W)
        The area coverage each pen is planned to draw (after any tone compression).
    counts : list of int
        Points per pen (0: not drawn).
    auto_counts : list of int
        Points per pen that would draw the full target (``--points auto``, before the cap).
    density_max : list of float
        Points per mm² at channel value 1, per pen.
    density_scale : float
        The factor every free pen's densities were multiplied by to fit the budget (1: drawn as
        planned; see :func:`drawable_plan` for a budget met by a smaller gamut instead).
    stats : dict
        Per-pen figures for the report.
    """

    channels: np.ndarray
    targets: np.ndarray
    counts: list[int]
    auto_counts: list[int]
    density_max: list[float]
    density_scale: float
    stats: dict[str, Any] = field(default_factory=dict)


def plan_tone(coverages: np.ndarray, pens: Sequence[Pen], *, mm_per_px: float, d_eps: float,
              kappa_eps: float, n_points: int | None = None, max_points: int = 400_000,
              model: CoverageModel = DEFAULT_MODEL, overrides: dict[str, int] | None = None) -> TonePlan:
    """Stipple densities whose drawn lines reach the target coverages, and the points they take.

    Parameters
    ----------
    coverages : ndarray, shape (K, H, W)
        Target area coverage per pen (:func:`drawable_separation`).
    pens : sequence of Pen, length K
    mm_per_px : float
        Size of an image pixel on the canvas, mm.
    d_eps, kappa_eps : float
        The path stage's settings (they bound the darkest drawable tone; see :class:`CoverageModel`).
    n_points : int, optional
        A fixed budget over all pens. ``None``: as many as the targets need (``auto``), at most
        ``max_points``.
    max_points : int
        Cap of the automatic budget.
    model : CoverageModel
    overrides : dict, optional
        Per-pen point counts from the palette file (kept as given; the pen's tone follows from them).

    Returns
    -------
    TonePlan

    Notes
    -----
    A budget other than what the targets need multiplies every free pen's densities by the same
    factor (the drawn tones follow :meth:`CoverageModel.coverage` at the scaled density: lighter or
    darker, in order). :func:`drawable_plan` first shrinks the gamut to fit a smaller budget, so the
    factor stays near 1.
    """
    cov = np.clip(np.asarray(coverages, dtype=np.float64), 0.0, 1.0)
    K = len(pens)
    if cov.ndim != 3 or cov.shape[0] != K:
        raise ParameterError(f"coverages must have shape (K, H, W) with K = {K} pens, got {cov.shape}")
    return _plan_tone(cov, pens, mm_per_px=mm_per_px, d_eps=d_eps, kappa_eps=kappa_eps,
                      n_points=n_points, max_points=max_points, model=model, overrides=overrides)


def _plan_tone(cov: np.ndarray, pens: Sequence[Pen], *, mm_per_px: float, d_eps: float,
               kappa_eps: float, n_points: int | None, max_points: int, model: CoverageModel,
               overrides: dict[str, int] | None, index: np.ndarray | None = None,
               shape: tuple[int, int] | None = None) -> TonePlan:
    """:func:`plan_tone` of coverages in [0, 1]: ``cov`` (K, H, W), or with ``index`` (H * W,) and
    ``shape`` (H, W) the coverages (K, M) of M colours and each pixel's colour (the per-pixel model
    is then evaluated once per colour; the sums still run over the pixels, in the same order)."""
    if index is None:
        def px(v: np.ndarray) -> np.ndarray:
            return v
    else:
        def px(v: np.ndarray) -> np.ndarray:
            return v[index].reshape(shape)
    if not (np.isfinite(mm_per_px) and mm_per_px > 0):
        raise ParameterError(f"mm_per_px must be positive, got {mm_per_px!r}")
    if n_points is not None and (isinstance(n_points, bool) or int(n_points) != n_points or n_points <= 0):
        raise ParameterError(f"the number of points must be a positive whole number or 'auto', got "
                             f"{n_points!r}")
    overrides = dict(overrides or {})
    area = float(mm_per_px) ** 2
    dens_c = [model.density(cov[k], p.width_mm, d_eps, kappa_eps) for k, p in enumerate(pens)]
    dens = [px(r) for r in dens_c]
    need = np.array([float(r.sum()) * area for r in dens])
    auto_counts = [round(v) for v in need]
    free = np.array([p.name not in overrides for p in pens])
    fixed = sum(int(overrides[p.name]) for p in pens if p.name in overrides)
    if n_points is None:
        budget = min(float(need[free].sum()), max(0.0, float(max_points) - fixed))
    else:
        if fixed > n_points:
            raise ParameterError(f"the palette's per-pen points add up to {fixed}, more than the "
                                 f"{n_points} points asked for; raise --points or lower the overrides")
        budget = float(n_points - fixed)
    cov = cov if index is None else np.stack([px(c) for c in cov])
    targets = cov
    have = float(need[free].sum())
    scale = np.where(free, budget / have if have > 0 else 1.0, 1.0)
    if have > 0 and abs(budget - have) > 1e-9 * have:
        # every density in proportion: the drawn coverage of each pixel follows the model at s * rho
        targets = np.stack([px(model.coverage(dens_c[k] * scale[k], p.width_mm, d_eps, kappa_eps))
                            for k, p in enumerate(pens)])
    raw = np.array([float(overrides[p.name]) if p.name in overrides else need[k] * scale[k]
                    for k, p in enumerate(pens)])
    # pens too light to draw give their points to the others; the pen that needs most always draws
    keep = free & (raw >= MIN_PEN_POINTS)
    if free.any() and not keep.any() and need[free].max() > 0 and raw[free].sum() >= MIN_PEN_POINTS:
        keep[int(np.argmax(np.where(free, need, -1.0)))] = True
    spare = float(raw[free & ~keep].sum())
    if spare > 0 and keep.any():
        raw[keep] += spare * need[keep] / need[keep].sum()
    counts = []
    channels = np.zeros_like(cov)
    dmax = []
    from tspbot.stipple._core import MAX_SUPERSAMPLE

    for k, p in enumerate(pens):
        n_k = int(overrides[p.name]) if p.name in overrides else (round(raw[k]) if keep[k] else 0)
        # no more points than the stippler's finest sub-samples of the pen's inked pixels
        n_k = min(n_k, MAX_SUPERSAMPLE ** 2 * int(np.count_nonzero(dens[k])))
        top = float(dens[k].max())
        if top > 0:
            channels[k] = dens[k] / top
        dmax.append(top * (n_k / need[k] if need[k] > 0 else 0.0))
        counts.append(n_k if top > 0 else 0)
    stats = {
        "pens": [{"pen": p.name, "points_auto": auto_counts[k], "points": counts[k],
                  "target_coverage_max": float(cov[k].max()),
                  "coverage_max": float(targets[k].max()),
                  "density_max_per_mm2": dmax[k]} for k, p in enumerate(pens)],
        "density_scale": float(scale.max()),
    }
    return TonePlan(channels, targets, counts, auto_counts, dmax, float(scale.max()), stats)


#: Price of a point (per mm² of stipple density, in the priced separation's objective) for
#: ``--points auto``: small enough that every tone the pens' lines reach is drawn (the full tone, at
#: most ``max_points``), large enough to stop where the last points would buy almost nothing (at the
#: knee, where the coverage model flattens). On Starry Night (cmyk, κ_eps 2/mm, d_eps 0.5 mm) it plans
#: 315k points (planned ΔE00 37.3); prices of 1e-3 and 1e-2 planned about 250k and 120k points for a
#: ΔE00 about 1 and 5 higher (docs/tone.md).
AUTO_PRICE = 1e-5
#: Weight of a coloured pen's hue in the priced separation (see :func:`priced_coverages`): at the
#: stipple spacing its lines read as coloured lines, so a grey is drawn in black alone rather than
#: with a little of every colour mixed in (which the point price alone would favour).
HUE_COST = 0.005


#: How much more a hue error counts than a lightness error of the same size in the priced
#: separation (as CIELAB's a*, b* outweigh L*): without it a red drawn in black lines (darker, grey)
#: would cost about as much as one drawn in magenta and yellow.
CHROMA_WEIGHT = 3.0


def _opponent(chroma: float) -> np.ndarray:
    # orthonormal lightness / red-green / yellow-blue axes of cube-root RGB, the hue axes scaled
    u = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0], [1.0, 1.0, -2.0]])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * np.array([1.0, chroma, chroma])[:, None]


_OPPONENT = _opponent(CHROMA_WEIGHT)


#: Reflectance below which the priced objective's cube root is not followed (its slope grows without
#: bound at 0).
_PRICED_FLOOR = 1e-4


def _priced_setup(colours: np.ndarray, pens: Sequence[Pen], *, paper: str, model: CoverageModel,
                  d_eps: float, kappa_eps: float, hue_cost: float | None,
                  init: np.ndarray | None) -> tuple[np.ndarray, ...]:
    """The priced solve's data: the start ``s`` (N, K), the targets ``t`` on the opponent axes (N, 3),
    the pens' absorbed light ``B`` (K, 3), hue weights (K,) and knee root densities (K,)."""
    K = len(pens)
    N = len(colours)
    T = _pen_transmittance(pens, paper)
    B = 1.0 - T                                              # (K, 3): light each pen's ink absorbs
    # a coloured pen's lines are seen as coloured lines at the stipple spacing, not as a mixed tone:
    # each costs its hue (the spread of its cube-root light over the channels; 0 for black or grey)
    hue = float(HUE_COST if hue_cost is None else hue_cost) * np.ptp(np.cbrt(T), axis=1)  # (K,)
    smax = np.sqrt([model.peak(p.width_mm, d_eps, kappa_eps)[0] for p in pens])
    paper_lin = np.clip(_ink.srgb_to_linear(hex_to_rgb(paper)), _ink.T_MIN, 1.0)
    t = np.cbrt(np.clip(_ink.srgb_to_linear(colours) / paper_lin, _PRICED_FLOOR, 1.0)) @ _OPPONENT.T
    s = np.zeros((N, K)) if init is None else np.clip(np.asarray(init, dtype=np.float64), 0.0, smax)
    return s, t, B, hue, smax


def _priced_solve(colours: np.ndarray, pens: Sequence[Pen], *, paper: str, model: CoverageModel,
                  d_eps: float, kappa_eps: float, price: float, init: np.ndarray | None = None,
                  iterations: int = 20, hue_cost: float | None = None) -> np.ndarray:
    """Square roots of the stipple densities (N, K) for target sRGB ``colours`` (N, 3); see
    :func:`priced_coverages`. The compiled kernel (:mod:`tspbot.colour._tone_kernels`): the same
    steps as :func:`_priced_solve_reference`, one row at a time."""
    from tspbot.colour import _tone_kernels

    # (model.peak, in _priced_setup, checks the widths and the path settings)
    s, t, B, hue, smax = _priced_setup(colours, pens, paper=paper, model=model, d_eps=d_eps,
                                       kappa_eps=kappa_eps, hue_cost=hue_cost, init=init)
    s = np.ascontiguousarray(s)
    gw = np.array([model.gain * p.width_mm * model.tour_constant for p in pens])
    ell = model.turn_length / kappa_eps + model.simplify_length * d_eps
    _tone_kernels.priced_solve(s, np.ascontiguousarray(t), np.ascontiguousarray(B), hue, smax, gw,
                               float(ell), float(model.retention_exponent),
                               float(model.overlap_exponent), _OPPONENT, float(price),
                               _PRICED_FLOOR, int(iterations))
    return s


def _priced_solve_reference(colours: np.ndarray, pens: Sequence[Pen], *, paper: str,
                            model: CoverageModel, d_eps: float, kappa_eps: float, price: float,
                            init: np.ndarray | None = None, iterations: int = 20,
                            hue_cost: float | None = None) -> np.ndarray:
    """:func:`_priced_solve` in numpy, every row at once (the reference the kernel is tested
    against)."""
    s, t, B, hue, smax = _priced_setup(colours, pens, paper=paper, model=model, d_eps=d_eps,
                                       kappa_eps=kappa_eps, hue_cost=hue_cost, init=init)
    K = len(pens)
    widths = [p.width_mm for p in pens]
    floor = _PRICED_FLOOR
    eye = np.eye(K)

    def evaluate(x: np.ndarray, slopes: bool = True) -> tuple[np.ndarray, ...]:
        a = np.empty_like(x)
        da = np.empty_like(x)
        for k, w in enumerate(widths):
            a[:, k] = model.coverage(x[:, k] ** 2, w, d_eps, kappa_eps)
            if slopes:  # the backtracking's trials need the objective only
                da[:, k] = model.slope(x[:, k], w, d_eps, kappa_eps)
        f = np.maximum(1.0 - a[:, :, None] * B[None], 1e-9)  # (N, K, 3)
        R = np.maximum(np.prod(f, axis=1), floor)            # (N, 3)
        e = np.cbrt(R) @ _OPPONENT.T - t
        return (e * e).sum(axis=1) + price * (x * x).sum(axis=1) + a @ hue, da, f, R, e

    obj, da, f, R, e = evaluate(s)
    for _ in range(int(iterations)):
        # d e_c / d s_k = (1/3) R_c^(-2/3) * dR_c/da_k * da_k/ds_k, with dR_c/da_k = -B_kc R_c / f_kc
        J = (-B[None] * (R[:, None, :] / f)) * ((R ** (-2.0 / 3.0)) / 3.0)[:, None, :] * da[:, :, None]
        J = J @ _OPPONENT.T
        g = np.einsum("nkc,nc->nk", J, e) + price * s + 0.5 * hue[None] * da
        # Levenberg-Marquardt damping: more pens than colour channels leave directions (black against
        # cyan + magenta + yellow) along which only the price and the hue pull
        step = _projected_step(s, g, np.einsum("nkc,njc->nkj", J, J) + (price + 1e-3) * eye, smax)
        best, best_obj = _backtrack(s, step, obj, lambda x: evaluate(x, slopes=False)[0], smax, 10)
        if np.all(obj - best_obj <= 1e-10 * (1.0 + obj)):
            s = best
            break
        s = best
        obj, da, f, R, e = evaluate(s)
    return s


def priced_coverages(rgb: np.ndarray, pens: Sequence[Pen], *, d_eps: float, kappa_eps: float,
                     price: float, paper: str = "#ffffff", model: CoverageModel = DEFAULT_MODEL,
                     iterations: int = 20) -> np.ndarray:
    """Area coverages of ``pens`` that reproduce ``rgb`` as line layers, each point paid for.

    Per pixel, over the square roots ``s_k`` of the pens' stipple densities (points per mm²), up to
    each pen's knee (:meth:`CoverageModel.peak`), minimises ::

        sum_c (R_c(a)^(1/3) - t_c^(1/3))^2 + price * sum_k s_k^2 + HUE_COST * sum_k hue_k a_k

    with ``a_k = coverage_k(s_k^2)`` and ``hue_k`` the spread of pen ``k``'s cube-root light over the
    channels (0 for black: greys are drawn in black alone, see :data:`HUE_COST`),

    ``t`` the pixel's linear light over the paper's, ``R_c(a) = prod_k (1 - a_k (1 - T_kc))``
    the light of overlapping layers of lines and the cube root (as in CIE L*) weighs a step in the
    darks as the eye does. ``sum_k s_k^2`` is the pixel's points per mm², so ``price`` is what a point
    must buy. Because a pen's coverage grows only with ``sqrt(density)``, the cheapest way to a dark
    grey is the pen that absorbs every channel (black) with the colours only where they add hue, and
    a point goes where it darkens most; for a fixed budget the price is the Lagrange multiplier
    (:func:`drawable_plan` finds it). Solved by projected Gauss-Newton with backtracking.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        Target sRGB in [0, 1].
    pens : sequence of Pen, length K
    d_eps, kappa_eps : float
        The path stage's settings (through the coverage model).
    price : float
        Weight of a point per mm², > 0.
    paper : str
    model : CoverageModel
    iterations : int

    Returns
    -------
    ndarray, shape (K, H, W)
        Area coverages, each at most its pen's knee coverage.
    """
    a_rgb = check_rgb(rgb)
    if not (np.isfinite(price) and price > 0):
        raise ParameterError(f"price must be a positive number, got {price!r}")
    if not pens:
        raise ParameterError("need at least one pen")
    H, W, _ = a_rgb.shape
    s = _priced_solve(a_rgb.reshape(-1, 3), pens, paper=paper, model=model, d_eps=d_eps,
                      kappa_eps=kappa_eps, price=float(price), iterations=iterations)
    cov = np.stack([model.coverage(s[:, k] ** 2, p.width_mm, d_eps, kappa_eps)
                    for k, p in enumerate(pens)])
    return np.ascontiguousarray(cov.reshape(len(pens), H, W))


def _unique_codes(code: np.ndarray, n_codes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unique(code, return_inverse=True, return_counts=True)`` for codes in ``[0, n_codes)``,
    by counting rather than sorting where the codes are few against the pixels."""
    if n_codes > 4 * len(code) + 4096:
        return np.unique(code, return_inverse=True, return_counts=True)
    counts = np.bincount(code, minlength=n_codes)
    uniq = np.flatnonzero(counts)
    rank = np.zeros(n_codes, dtype=np.int64)
    rank[uniq] = np.arange(len(uniq))
    return uniq, rank[code], counts[uniq]


def drawable_plan(separation: Any, rgb: np.ndarray, *, mm_per_px: float, d_eps: float, kappa_eps: float,
                  n_points: int | None = None, max_points: int = 400_000, white: float = 0.04,
                  model: CoverageModel = DEFAULT_MODEL, price: float = AUTO_PRICE,
                  levels: int = 64) -> tuple[Any, TonePlan]:
    """The drawable separation and its stipple plan for a point budget (or ``auto``).

    The image is first mapped into the pens' drawable gamut (:func:`black_point` at the darkest grey
    their knees reach), then separated by :func:`priced_coverages`: ``auto`` at :data:`AUTO_PRICE`
    (at most ``max_points`` points, the price raised until they suffice), a budget ``n_points`` at the
    price whose plan takes just that many points (bisection on its logarithm). Each point is spent
    where it buys the most tone, over the pens and over the image: the darks go to the black pen,
    light and mid tones are kept, and the darkest tones meet the floor the budget allows. Solved once
    per colour of the input quantised to ``levels`` steps per channel.

    Returns
    -------
    (Separation, TonePlan)
        The separation's channels are the planned area coverages. ``plan.stats`` adds
        ``points_full_tone`` (the points the plan at :data:`AUTO_PRICE` takes), ``price`` and
        ``gamut_shrink`` (the largest planned coverage over the pen's knee, the most of its lines'
        reach the plan uses).
    """
    if not (np.isfinite(white) and 0.0 <= white < 1.0):
        raise ParameterError(f"--white must be a darkness in [0, 1), got {white!r}")
    if not (np.isfinite(price) and price > 0):
        raise ParameterError(f"price must be a positive number, got {price!r}")
    from tspbot.colour.fidelity import grey_darkness

    a_rgb = check_rgb(rgb)
    pens = separation.pens
    K = len(pens)
    H, W, _ = a_rgb.shape
    paper = separation.paper
    caps0 = np.array([model.peak(p.width_mm, d_eps, kappa_eps)[1] for p in pens])
    r_min = darkest_reflectance(pens, caps0, paper)
    ov = separation.overrides
    free = np.array([p.name not in ov for p in pens])
    fixed = sum(int(v) for v in ov.values())

    def quantised(n_levels: int) -> tuple[np.ndarray, ...]:
        # the input's colours at n_levels steps per channel; those at least `white` dark, mapped into
        # the gamut, with their canvas area (mm²)
        q = np.rint(a_rgb.reshape(-1, 3) * (n_levels - 1)).astype(np.int64)
        code = (q[:, 0] * n_levels + q[:, 1]) * n_levels + q[:, 2]
        uniq, back, cnt = _unique_codes(code, n_levels ** 3)
        cols = np.stack([uniq // n_levels ** 2, uniq // n_levels % n_levels, uniq % n_levels],
                        axis=1) / (n_levels - 1.0)
        inked = grey_darkness(cols) >= white  # lighter colours stay paper
        target = _ink.linear_to_srgb(black_point(_ink.srgb_to_linear(cols[inked]), r_min))
        return cols, back.ravel(), inked, target, cnt[inked].astype(np.float64) * float(mm_per_px) ** 2

    def solve(target: np.ndarray, lam: float, init: np.ndarray | None, iterations: int) -> np.ndarray:
        return _priced_solve(target, pens, paper=paper, model=model, d_eps=d_eps, kappa_eps=kappa_eps,
                             price=lam, init=init, iterations=iterations)

    def points(x: np.ndarray, weight: np.ndarray) -> float:
        return float((x[:, free] ** 2 * weight[:, None]).sum())

    # The price is searched on a coarser quantisation (a point count is an area sum, and an eighth of
    # the colours gives it within a fraction of a per cent); only the result is solved in full.
    _, _, _, t_s, w_s = quantised(max(8, levels // 2))
    s_c = solve(t_s, price, None, 20)
    need = points(s_c, w_s)
    budget = float((max_points if n_points is None else int(n_points)) - fixed)
    lam = price
    if budget > 0 and free.any() and (need > budget or (n_points is not None and need < budget)):
        # the number of points falls as the price rises: bracket the budget by factors of 4, then
        # bisect on log(price), each solve starting from the last
        up = need > budget
        # (more points than the full tone takes: a few steps down, then plan_tone spreads the rest)
        for _ in range(30 if up else 6):
            lam *= 4.0 if up else 0.25
            s_c = solve(t_s, lam, s_c, 10)
            if (points(s_c, w_s) <= budget) == up:
                break
        lo_l, hi_l = sorted((lam, lam * (0.25 if up else 4.0)))
        for _ in range(8):
            mid = float(np.sqrt(lo_l * hi_l))
            s_c = solve(t_s, mid, s_c, 8)
            lo_l, hi_l = (mid, hi_l) if points(s_c, w_s) > budget else (lo_l, mid)
        lam = hi_l if up else lo_l
    cols, back, inked, target, _w = quantised(levels)
    s = solve(target, lam, None, 25)
    cov_c = np.zeros((K, len(cols)))
    for k, p in enumerate(pens):
        cov_c[k, inked] = model.coverage(s[:, k] ** 2, p.width_mm, d_eps, kappa_eps)
    # plan_tone of the pixels' coverages, its model evaluated once per colour
    plan = _plan_tone(np.clip(cov_c, 0.0, 1.0), pens, mm_per_px=mm_per_px, d_eps=d_eps,
                      kappa_eps=kappa_eps, n_points=n_points, max_points=max_points, model=model,
                      overrides=ov, index=back, shape=(H, W))
    for k, c in enumerate(plan.counts):
        if c == 0:  # a pen left out (too few points) draws nothing: the plan says so
            plan.targets[k] = 0.0
    top = plan.targets.reshape(K, -1).max(axis=1)
    plan.stats["points_full_tone"] = round(need + fixed)
    plan.stats["price"] = float(lam)
    plan.stats["gamut_shrink"] = float(np.max(top / np.maximum(caps0, 1e-12)))
    out = replace(separation, channels=plan.targets, dropped=list(separation.dropped),
                  stats=dict(separation.stats))
    out.stats["drawable"] = {"caps": {p.name: float(c) for p, c in zip(pens, top, strict=True)},
                             "knee": {p.name: float(c) for p, c in zip(pens, caps0, strict=True)},
                             "darkest_reflectance": darkest_reflectance(pens, top, paper),
                             "colours_solved": int(inked.sum()), "white": float(white),
                             "price": float(lam)}
    return out, plan


def reconstruct_area(pens: Sequence[Pen], coverages: np.ndarray, *, paper: str = "#ffffff") -> np.ndarray:
    """The image that *area* coverages ``(K, H, W)`` of ``pens`` make as overlapping line layers, sRGB
    ``(H, W, 3)`` (the model of :func:`drawable_coverages` and of the renderer; compare
    :func:`tspbot.colour.reconstruct`, whose channels are Beer-Lambert ink amounts)."""
    a = np.clip(np.asarray(coverages, dtype=np.float64), 0.0, 1.0)
    if a.ndim != 3 or a.shape[0] != len(pens):
        raise ParameterError(f"coverages must have shape (K, H, W) with K = {len(pens)} pens, got {a.shape}")
    T = _pen_transmittance(pens, paper)
    paper_lin = np.clip(_ink.srgb_to_linear(hex_to_rgb(paper)), _ink.T_MIN, 1.0)
    lin = np.prod(1.0 - a.transpose(1, 2, 0)[..., None] * (1.0 - T)[None, None], axis=2) * paper_lin
    return _ink.linear_to_srgb(lin)
