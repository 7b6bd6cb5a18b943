"""Weighted LBG and weighted Voronoi stippling on the raster (implementation of
:mod:`tspbot.stipple`)."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from numbers import Integral
from typing import Any

import numpy as np

from tspbot.errors import ParameterError
from tspbot.stipple import _raster

METHODS = ("lbg", "wvs")
#: below this many non-white pixels per point, cells are measured on 2x2 sub-samples or finer.
#: Measured on astro1024 (PSNR1 / lrho_avg, 2x2 against none): 70 px/pt -0.5 dB / +0.010,
#: 42 px/pt +0.4 dB / +0.014, 21 px/pt +0.2 dB / +0.027 (and 1 % closer to the count)
SUPERSAMPLE_BELOW_PX_PER_POINT = 50.0
#: finer factors are chosen to give each point at least this many sub-samples
MIN_SAMPLES_PER_POINT = 20.0
MAX_SUPERSAMPLE = 8
#: bucket side relative to the mean point spacing (0.5-1.0 measured about equal)
_CELL_FACTOR = 0.7
#: rows per band of the moment pass; bands are summed in a fixed order, so threads never change
#: the results
_BAND_ROWS = 32
_N_CHUNKS = 4
#: raster tile side relative to the mean point spacing (0.6-1.2 measured; 0.8 fastest)
_TILE_FACTOR = 0.8
#: LBG with the default hysteresis schedule settles ~3 % above the count its target mass implies
#: (measured on grey, ramp, astronaut and camera at 2k-100k points); the target is raised to match
_TARGET_BIAS = 1.03

RngLike = None | int | np.random.Generator | np.random.SeedSequence


@dataclass
class StippleResult:
    """Points placed by :func:`stipple`.

    Attributes
    ----------
    points : ndarray, shape (N, 2), float64
        Point positions in pixels: x right, y down, pixel (i, j) centred at (j + .5, i + .5); all
        inside ``[0, W] x [0, H]``.
    iterations : int
        Iterations run (0 for an all-white channel).
    seconds : float
        Wall-clock time of the call in seconds.
    method : str
        ``"lbg"`` or ``"wvs"``.
    stats : dict
        ``requested``, ``final_count``, ``supersample``, ``converged``, ``threads``, and per
        iteration ``counts`` (points after it), for LBG ``splits``/``removals``/``hysteresis``, for
        WVS ``rms_shift_px``.
    """

    points: np.ndarray
    iterations: int
    seconds: float
    method: str
    stats: dict[str, Any] = field(default_factory=dict)


def available_threads() -> int:
    """Number of CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _as_generator(rng: RngLike) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (
        isinstance(rng, (Integral, np.random.SeedSequence)) and not isinstance(rng, bool)
    ):
        if isinstance(rng, Integral) and int(rng) < 0:
            raise ParameterError(f"rng seed must be a non-negative integer, got {rng}")
        return np.random.default_rng(rng)
    raise ParameterError(
        f"rng must be None, a non-negative int or a numpy Generator, got {type(rng).__name__}"
    )


def _check_darkness(darkness: Any) -> np.ndarray:
    d = np.asarray(darkness)
    if d.ndim != 2:
        raise ParameterError(f"darkness must be a 2-D (H, W) array, got shape {d.shape}")
    if d.size == 0:
        raise ParameterError(f"darkness is empty (shape {d.shape}); give at least a 1x1 image")
    if not np.issubdtype(d.dtype, np.number) or np.issubdtype(d.dtype, np.complexfloating):
        raise ParameterError(f"darkness must be real numbers, got dtype {d.dtype}")
    d = np.ascontiguousarray(d, dtype=np.float64)
    if not np.all(np.isfinite(d)):
        raise ParameterError("darkness contains NaN or infinite values; clean the channel first")
    lo, hi = float(d.min()), float(d.max())
    if lo < -1e-6 or hi > 1.0 + 1e-6:  # float32 rounding is tolerated, then clipped
        raise ParameterError(f"darkness must lie in [0, 1], got values in [{lo:.4g}, {hi:.4g}]")
    return np.clip(d, 0.0, 1.0)


def _check_count(n_points: Any) -> int:
    if isinstance(n_points, bool) or not isinstance(n_points, Integral):
        raise ParameterError(f"n_points must be an integer, got {n_points!r}")
    n = int(n_points)
    if n <= 0:
        raise ParameterError(f"n_points must be positive, got {n}")
    return n


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (Integral, float, np.floating)):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {v}")
    return v


def choose_supersample(n_nonzero: int, n_points: int, supersample: Any) -> int:
    """Sub-samples per pixel side: 1 while there are >= 50 non-white pixels per point, else the
    least factor >= 2 that gives 20 sub-samples per point (at most 8).

    Raises ``ParameterError`` when ``n_points`` cannot get one non-white sub-sample each.
    """
    if supersample == "auto":
        ratio = n_nonzero / n_points
        s = 1
        if ratio < SUPERSAMPLE_BELOW_PX_PER_POINT:
            s = 2
            while s < MAX_SUPERSAMPLE and s * s * ratio < MIN_SAMPLES_PER_POINT:
                s += 1
    elif isinstance(supersample, Integral) and not isinstance(supersample, bool):
        s = int(supersample)
        if not 1 <= s <= MAX_SUPERSAMPLE:
            raise ParameterError(
                f"supersample must be 'auto' or an integer in 1..{MAX_SUPERSAMPLE}, got {s}"
            )
    else:
        raise ParameterError(f"supersample must be 'auto' or an integer, got {supersample!r}")
    if s * s * n_nonzero < n_points:
        hint = "" if supersample == "auto" else " or use supersample='auto'"
        raise ParameterError(
            f"cannot place {n_points} points: the channel has only {n_nonzero} non-white pixels "
            f"({s * s * n_nonzero} sub-samples at supersample={s}); ask for fewer points{hint}"
        )
    return s


def stratified_points(d: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points with density proportional to ``d``, stratified along a Hilbert curve, shape (n,
    2).

    Point k falls where the mass along the curve reaches ``(k + u_k) / n`` of the total (``u_k``
    uniform), so each point gets its own share of ink and nearby shares stay nearby in the image.
    """
    flat = d.ravel()
    order = np.argsort(_raster.hilbert_index(d.shape[0], d.shape[1]), kind="stable")
    cdf = np.cumsum(flat[order])
    u = (np.arange(n) + rng.random(n)) * (cdf[-1] / n)
    idx = order[_inverse_cdf(cdf, flat[order], u)]
    i, j = np.divmod(idx, d.shape[1])
    jit = rng.random((n, 2))
    return np.column_stack((j + jit[:, 0], i + jit[:, 1])).astype(np.float64)


def iid_points(d: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` i.i.d. points with density proportional to ``d`` (uniform within each pixel), shape
    (n, 2).

    The baseline of the benchmarks; :func:`stipple` starts from :func:`stratified_points`.
    """
    flat = d.ravel()
    cdf = np.cumsum(flat)
    u = rng.random(n) * cdf[-1]
    idx = _inverse_cdf(cdf, flat, u)
    i, j = np.divmod(idx, d.shape[1])
    jit = rng.random((n, 2))
    return np.column_stack((j + jit[:, 0], i + jit[:, 1])).astype(np.float64)


def _inverse_cdf(cdf: np.ndarray, mass: np.ndarray, u: np.ndarray) -> np.ndarray:
    # side="right" never lands on a zero-mass entry, except past the end through rounding
    last = int(np.flatnonzero(mass > 0)[-1])
    return np.minimum(np.searchsorted(cdf, u, side="right"), last)


class _MomentPass:
    """Runs the compiled moment kernel over fixed row bands, in threads when more than one is
    allowed."""

    def __init__(self, d: np.ndarray, sub: int, threads: int) -> None:
        self.d = d
        self.sub = sub
        h = d.shape[0]
        rows = [r for r in range(0, h, _BAND_ROWS)]
        # skip bands with no mass at all
        self.bands = [(r, min(r + _BAND_ROWS, h)) for r in rows if d[r : r + _BAND_ROWS].any()]
        # interleave bands so that dark and light parts of the image are shared evenly
        self.chunks = [c for c in (self.bands[i::_N_CHUNKS] for i in range(_N_CHUNKS)) if c]
        self.threads = max(1, min(threads, len(self.chunks)))
        self.pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self.area = float(np.count_nonzero(d))

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()

    def __call__(self, sites: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sort ``sites`` by bucket and return ``(sorted_sites, moments (n, 6))``."""
        h, w = self.d.shape
        n = sites.shape[0]
        cell = max(_CELL_FACTOR * math.sqrt(max(self.area, 1.0) / n), 0.5)
        gw = max(1, math.ceil(w / cell))
        gh = max(1, math.ceil(h / cell))
        start, order = _raster.build_grid(sites, cell, gw, gh)
        sites = np.ascontiguousarray(sites[order])

        # a fixed number of chunks, each with its own accumulator, summed in chunk order: the
        # result does not depend on the number of threads or on their scheduling
        if self.pool is None:
            parts = [
                _run_chunk(self.d, c, self.sub, sites, start, cell, gw, gh) for c in self.chunks
            ]
        else:
            futs = [
                self.pool.submit(_run_chunk, self.d, c, self.sub, sites, start, cell, gw, gh)
                for c in self.chunks
            ]
            parts = [f.result() for f in futs]
        if not parts:  # an all-white raster: every cell is empty
            return sites, np.zeros((n, _raster.N_MOMENTS))
        acc = parts[0]
        for p in parts[1:]:
            acc += p
        return sites, acc


def _run_chunk(
    d: np.ndarray,
    bands: list[tuple[int, int]],
    sub: int,
    sites: np.ndarray,
    start: np.ndarray,
    cell: float,
    gw: int,
    gh: int,
) -> np.ndarray:
    acc = np.zeros((sites.shape[0], _raster.N_MOMENTS))
    tile = max(1, round(_TILE_FACTOR * cell / _CELL_FACTOR))
    for r0, r1 in bands:
        _raster.accumulate_band(d, r0, r1, sub, sites, start, cell, gw, gh, tile, acc)
    return acc


def _empty(method: str, requested: int, seconds: float) -> StippleResult:
    stats = {"requested": requested, "counts": [], "final_count": 0, "supersample": 0}
    stats.update(converged=True, threads=0)
    return StippleResult(np.zeros((0, 2)), 0, seconds, method, stats)


def stipple_impl(
    darkness: Any,
    n_points: Any,
    *,
    method: str = "lbg",
    rng: RngLike = None,
    supersample: Any = "auto",
    max_iterations: int | None = None,
    hysteresis: float = 0.3,
    hysteresis_step: float = 0.02,
    tol: float | None = None,
    threads: int | None = None,
) -> StippleResult:
    t0 = time.perf_counter()
    if method not in METHODS:
        raise ParameterError(f"method must be one of {METHODS}, got {method!r}")
    d = _check_darkness(darkness)
    n = _check_count(n_points)
    if max_iterations is None:
        max_iterations = 60 if method == "lbg" else 50
    if (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, Integral)
        or max_iterations < 0
    ):
        raise ParameterError(
            f"max_iterations must be a non-negative integer, got {max_iterations!r}"
        )
    if tol is None:
        tol = 1e-3 if method == "lbg" else 1e-2
    tol = _number("tol", tol)
    hysteresis = _number("hysteresis", hysteresis)
    hysteresis_step = _number("hysteresis_step", hysteresis_step)
    if tol < 0:
        raise ParameterError(f"tol must be >= 0, got {tol}")
    if not 0 <= hysteresis < 2:
        raise ParameterError(f"hysteresis must lie in [0, 2), got {hysteresis}")
    if hysteresis_step < 0:
        raise ParameterError(f"hysteresis_step must be >= 0, got {hysteresis_step}")
    if threads is None:
        threads = available_threads()
    gen = _as_generator(rng)
    h_px, w_px = d.shape
    stats: dict[str, Any] = {"requested": n, "counts": []}
    n_nonzero = int(np.count_nonzero(d))
    if n_nonzero == 0:
        return _empty(method, n, time.perf_counter() - t0)
    sub = choose_supersample(n_nonzero, n, supersample)
    # a stratified start matters for WVS (Lloyd hardly moves mass between regions): +6-10 dB PSNR1
    pts = stratified_points(d, n, gen)
    moments = _MomentPass(d, sub, threads)
    stats.update(supersample=sub, threads=moments.threads)
    total = float(d.sum())
    converged = False
    it = 0
    try:
        if method == "lbg":
            target = total / n * _TARGET_BIAS
            splits: list[int] = []
            removals: list[int] = []
            hs: list[float] = []
            h = float(hysteresis)
            while it < max_iterations:
                pts, acc = moments(pts)
                pts, ns, nr = _raster.lbg_update(
                    pts, acc, target, min(h, 1.999), sub, float(w_px), float(h_px)
                )
                it += 1
                splits.append(int(ns))
                removals.append(int(nr))
                hs.append(h)
                stats["counts"].append(int(pts.shape[0]))
                h += hysteresis_step
                if pts.shape[0] == 0:
                    # every cell fell below the band (only with absurd settings): start again
                    pts = stratified_points(d, n, gen)
                    continue
                if ns + nr <= tol * n:
                    converged = True
                    break
            stats.update(splits=splits, removals=removals, hysteresis=hs)
        else:
            shifts: list[float] = []
            while it < max_iterations:
                pts, acc = moments(pts)
                pts, shift = _raster.lloyd_update(pts, acc)
                it += 1
                shifts.append(float(shift))
                stats["counts"].append(int(pts.shape[0]))
                # stop once points move (rms) less than tol times the mean spacing
                if shift <= tol * math.sqrt(n_nonzero / n):
                    converged = True
                    break
            stats.update(rms_shift_px=shifts)
    finally:
        moments.close()
    np.clip(pts[:, 0], 0.0, float(w_px), out=pts[:, 0])
    np.clip(pts[:, 1], 0.0, float(h_px), out=pts[:, 1])
    stats.update(final_count=int(pts.shape[0]), converged=converged)
    return StippleResult(pts, it, time.perf_counter() - t0, method, stats)


def stipple_channels_impl(
    channels: Any,
    counts: Sequence[int],
    *,
    method: str = "lbg",
    rng: RngLike = None,
    **options: Any,
) -> list[StippleResult]:
    ch = np.asarray(channels)
    if ch.ndim != 3:
        raise ParameterError(f"channels must be a (K, H, W) array, got shape {ch.shape}")
    counts = list(counts)
    if len(counts) != ch.shape[0]:
        raise ParameterError(
            f"got {ch.shape[0]} channels but {len(counts)} point counts; give one per channel"
        )
    if isinstance(rng, np.random.Generator):
        seeds: list[Any] = list(rng.spawn(len(counts)))
    elif isinstance(rng, np.random.SeedSequence):
        seeds = list(rng.spawn(len(counts)))
    else:
        if rng is not None and (
            isinstance(rng, bool) or not isinstance(rng, Integral) or int(rng) < 0
        ):
            raise ParameterError(
                f"rng must be None, a non-negative int or a numpy Generator, got {rng!r}"
            )
        seeds = list(np.random.SeedSequence(rng).spawn(len(counts)))
    # a zero count means "no points for this pen", unlike stipple() where it is an error
    jobs = [
        k
        for k, c in enumerate(counts)
        if not (isinstance(c, Integral) and not isinstance(c, bool) and c == 0)
    ]
    cores = available_threads()
    per = max(1, cores // max(1, len(jobs)))
    results: list[StippleResult | None] = [None] * len(counts)
    for k in range(len(counts)):
        if k not in jobs:
            results[k] = _empty(method, 0, 0.0)

    def one(k: int) -> StippleResult:
        return stipple_impl(ch[k], counts[k], method=method, rng=seeds[k], threads=per, **options)

    if len(jobs) > 1 and cores > 1:
        with ThreadPoolExecutor(min(cores, len(jobs))) as pool:
            for k, res in zip(jobs, pool.map(one, jobs), strict=True):
                results[k] = res
    else:
        for k in jobs:
            results[k] = one(k)
    return [r for r in results if r is not None]
