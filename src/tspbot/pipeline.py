"""The whole art pipeline, image -> :class:`~tspbot.drawing.Drawing`, with a stage cache.

``art`` runs colour separation, stippling, the TSP tour and path optimisation for every pen and returns
the drawing with its report (the paper's Table I fields and more). ``write_art`` puts the outputs of
``tspbot art`` into a directory. Only this module, ``export/`` and the CLI touch the filesystem.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import __version__, fsutil
from tspbot._memory import release_memory
from tspbot.drawing import MAX_CANVAS_MM, Drawing, Layer, Stroke
from tspbot.errors import InputError, ParameterError, ValidationError

__all__ = [
    "ArtOptions",
    "ArtResult",
    "PlanResult",
    "StageCache",
    "StageEvent",
    "art",
    "fit_image_to_canvas",
    "plan",
    "plan_drawing",
    "write_art",
]

Progress = Callable[[str], None]

#: Share of the planned drawing that the simulated pens must ink for a plan to be exported.
MIN_COVERAGE = 0.995
#: Most stipples without ``allow_huge`` (``--allow-huge``), and with it.
MAX_POINTS = 1_000_000
MAX_POINTS_HUGE = 5_000_000
#: Curvature bounds the path stage represents (1/mm): a 10 mm turn radius down to 1 um.
MIN_KAPPA_EPS = 0.1
MAX_KAPPA_EPS = 1000.0
#: Canvas sides accepted (mm).
MIN_CANVAS_MM = 1.0
#: Longest TSP time budget (s).
MAX_TSP_TIME_S = 86_400.0
#: Slowest speed scale a plan is made at, and the longest plan per arm (s) written out.
MIN_SPEED_SCALE = 0.01
MAX_PLAN_S = 48 * 3600.0


@dataclass
class ArtOptions:
    """Parameters of the art pipeline.

    Attributes
    ----------
    palette : str
        ``"cmyk"``, ``"kmeans:K"``, a preset name or the path of a palette TOML file.
    points : int or "auto"
        Total number of stipples. ``"auto"`` (default): as many as each pen's lines need for the darkest
        tone of its channel (see :mod:`tspbot.colour.tone`), at most ``max_auto_points``. A number:
        shared between the pens (``tone="drawn"``: by what their tones need, the tone curve compressed to
        fit; ``tone="legacy"``: in proportion to their ink).
    stippler : str
        ``"lbg"`` (weighted Linde-Buzo-Gray, default) or ``"wvs"`` (weighted Voronoi).
    canvas_mm : (float, float) or None
        Canvas (width, height) in mm; the image is fitted inside, centred, keeping its aspect.
        ``None``: the image's aspect fitted inside 315 x 250 mm (the paper's Starry Night canvas).
    seed : int
        Seed of every random choice.
    tsp_time : float or None
        Total TSP time budget in seconds over all pens. ``None`` (default): a fixed amount of search
        work, ``tsp_kicks_per_point`` kicks per point, so the same seed gives the same tour on any
        machine; a time budget gives a tour that depends on the machine's speed.
    tsp_kicks_per_point : float
        Search work of the default (deterministic) TSP budget. Starry Night's tours (81,273
        points, seed 1): 4 gave 130.057 m in 14.9-17.2 s (5: 130.027 m in 19.0 s); the earlier
        engine (depth 3) needed 10 for 130.100 m in 15.4 s.
    d_eps : float
        RDP simplification tolerance in mm on the canvas.
    kappa_eps : float
        Curvature bound of the Bézier spline in 1/mm on the canvas.
    closed : bool
        Draw each pen's tour as a closed loop (the classic TSP art); otherwise an open path.
    max_work_pixels : int
        Images are stippled at no more than this many pixels (downscaled beforehand).
    allow_huge : bool
        Accept images above the reader's size guard (a decompression-bomb check).
    tone : str
        ``"drawn"`` (default): stipple densities chosen so that the *drawn* lines' coverage follows each
        pen's target, in a separation solved for what lines can reach (:mod:`tspbot.colour.tone`).
        ``"legacy"``: stipple density proportional to the separation's channel (before issue 25).
    gamma, contrast : float
        The input's tone curve on darkness ``d``: ``0.5 + contrast * (d ** gamma - 0.5)``
        (:func:`tspbot.colour.tone.apply_tone_curve`); 1 and 1 leave it as it is.
    white : float
        ``tone="drawn"``: pixels lighter than this darkness stay paper white (no pen).
    max_auto_points : int
        Cap of ``points="auto"``.
    workers : int or None
        Tours solved at once, one pen per worker process (:mod:`tspbot.tour.distribute`); the
        tours are the same for any number. ``None``: one per pen up to the cores, for drawings of
        at least :data:`PARALLEL_TOUR_POINTS` points on :data:`PARALLEL_TOUR_CORES` cores or more
        (below that, starting workers costs more than it saves); 1: one after the other.
    scheduler : str or None
        Solve the tours on Dask instead: ``"local"`` (a cluster of ``workers`` processes here) or
        a scheduler's address (``tcp://host:8786``), for walls beyond one machine.
    """

    palette: str = "cmyk"
    points: int | str = "auto"
    stippler: str = "lbg"
    canvas_mm: tuple[float, float] | None = None
    seed: int = 0
    tsp_time: float | None = None
    tsp_kicks_per_point: float = 4.0
    d_eps: float = 0.5
    kappa_eps: float = 2.0
    closed: bool = True
    max_work_pixels: int = 1_500_000
    allow_huge: bool = False
    tone: str = "drawn"
    gamma: float = 1.0
    contrast: float = 1.0
    white: float = 0.04
    max_auto_points: int = 400_000
    workers: int | None = None
    scheduler: str | None = None

    def check(self) -> None:
        """Raise :class:`ParameterError` for impossible values (numbers are made floats first)."""
        for name, what in (("d_eps", "--d-eps"), ("kappa_eps", "--kappa-eps"), ("tsp_time", "--tsp-time"),
                           ("tsp_kicks_per_point", "tsp_kicks_per_point"), ("gamma", "--gamma"),
                           ("contrast", "--contrast"), ("white", "--white")):
            v = getattr(self, name)
            if v is not None or name != "tsp_time":
                setattr(self, name, _real(v, what))
        if self.canvas_mm is not None:
            if not isinstance(self.canvas_mm, (tuple, list)) or len(self.canvas_mm) != 2:
                raise ParameterError(f"canvas must be (width, height) in mm, got {self.canvas_mm!r}")
            self.canvas_mm = (_real(self.canvas_mm[0], "canvas width"),
                              _real(self.canvas_mm[1], "canvas height"))
        if self.points == "auto":
            pass
        elif isinstance(self.points, bool) or not isinstance(self.points, (int, np.integer)) \
                or self.points <= 0:
            raise ParameterError(f"--points must be a positive whole number or auto, got {self.points!r}")
        elif self.points > (MAX_POINTS_HUGE if self.allow_huge else MAX_POINTS):
            if self.allow_huge:
                raise ParameterError(f"--points {self.points:,} is more than {MAX_POINTS_HUGE:,}; no pen "
                                     "drawing needs that many — use fewer points")
            raise ParameterError(f"--points {self.points:,} is more than {MAX_POINTS:,} (hours of "
                                 "stippling and touring, and GBs of memory); use fewer points, or "
                                 f"--allow-huge for up to {MAX_POINTS_HUGE:,}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                or not 0 <= self.seed < 2**63:
            raise ParameterError(f"--seed must be a whole number from 0 to 2**63 - 1, got {self.seed!r}")
        if self.workers is not None and (isinstance(self.workers, bool)
                                         or not isinstance(self.workers, (int, np.integer))
                                         or not 1 <= self.workers <= 1024):
            raise ParameterError(f"--workers must be a whole number from 1 to 1024, got {self.workers!r}")
        if self.scheduler is not None and not (self.scheduler == "local" or (
                isinstance(self.scheduler, str) and "://" in self.scheduler)):
            raise ParameterError(f"--scheduler must be local or a Dask scheduler address such as "
                                 f"tcp://host:8786, got {self.scheduler!r}")
        if not (np.isfinite(self.kappa_eps) and MIN_KAPPA_EPS <= self.kappa_eps <= MAX_KAPPA_EPS):
            raise ParameterError(
                f"--kappa-eps must be a curvature from {MIN_KAPPA_EPS:g} to {MAX_KAPPA_EPS:g} per mm "
                f"(turn radius {1 / MIN_KAPPA_EPS:g} mm down to {1000 / MAX_KAPPA_EPS:g} um), got "
                f"{self.kappa_eps!r}; a smaller bound cannot turn at the stipples without leaving the "
                "tour by centimetres")
        if self.tsp_time is not None and np.isfinite(self.tsp_time) and self.tsp_time > MAX_TSP_TIME_S:
            raise ParameterError(f"--tsp-time {self.tsp_time:g} s is more than a day "
                                 f"({MAX_TSP_TIME_S:g} s); give a shorter budget")
        if self.stippler not in ("lbg", "wvs"):
            raise ParameterError(f"unknown stippler {self.stippler!r}; use lbg or wvs")
        if self.tsp_time is not None and not (self.tsp_time > 0 and np.isfinite(self.tsp_time)):
            raise ParameterError(f"--tsp-time must be a positive number of seconds, got {self.tsp_time}")
        if not (self.tsp_kicks_per_point >= 0 and np.isfinite(self.tsp_kicks_per_point)):
            raise ParameterError("tsp_kicks_per_point must be a non-negative number")
        if not (self.d_eps >= 0 and np.isfinite(self.d_eps)):
            raise ParameterError(f"d_eps must be a non-negative number of mm, got {self.d_eps}")
        if self.canvas_mm is not None:
            w, h = self.canvas_mm
            if not (w > 0 and h > 0 and np.isfinite(w) and np.isfinite(h)):
                raise ParameterError(f"canvas must be positive in both directions, got {w} x {h} mm")
            if not (min(w, h) >= MIN_CANVAS_MM and max(w, h) <= MAX_CANVAS_MM):
                raise ParameterError(f"canvas {w:g} x {h:g} mm is outside {MIN_CANVAS_MM:g} mm to "
                                     f"{MAX_CANVAS_MM / 1000:g} m per side; give a real canvas size")
        # Beyond a twentieth of the canvas the simplified path no longer follows the stipples at all.
        short = min(self.canvas_mm) if self.canvas_mm is not None else 250.0
        if np.isfinite(self.d_eps) and self.d_eps > short / 20.0:
            raise ParameterError(f"--d-eps {self.d_eps:g} mm is more than a twentieth of the canvas's "
                                 f"short side ({short / 20.0:.3g} mm): the path would cut straight "
                                 "across the drawing; use a smaller tolerance (0.1-2 mm)")
        if not 1 <= self.max_work_pixels <= MAX_WORK_PIXELS:
            raise ParameterError(f"--work-mp must be from 0.000001 to {MAX_WORK_PIXELS / 1e6:g} "
                                 f"megapixels, got {self.max_work_pixels / 1e6:g}")
        self.check_tone()

    def check_tone(self) -> None:
        """Raise :class:`ParameterError` for impossible tone settings (``tone``, ``gamma``, ...)."""
        if self.tone not in ("drawn", "legacy"):
            raise ParameterError(f"unknown tone model {self.tone!r}; use drawn or legacy")
        if self.points == "auto" and self.tone == "legacy":
            raise ParameterError("--points auto needs the drawn tone model; give --points N with "
                                 "--tone legacy")
        for name in ("gamma", "contrast"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
                raise ParameterError(f"--{name} must be a positive number (1 leaves the tones as they "
                                     f"are), got {v!r}")
        if isinstance(self.white, bool) or not isinstance(self.white, (int, float)) \
                or not (np.isfinite(self.white) and 0 <= self.white < 1):
            raise ParameterError(f"--white must be a darkness in [0, 1) (0 keeps every tone), "
                                 f"got {self.white!r}")
        if isinstance(self.max_auto_points, bool) or not isinstance(self.max_auto_points, (int, np.integer)) \
                or not (1 <= self.max_auto_points <= 5_000_000):
            raise ParameterError(f"max_auto_points must be a whole number in 1..5,000,000, got "
                                 f"{self.max_auto_points!r}")


def _real(value: Any, what: str) -> float:
    """``value`` as a float, or a ParameterError (text, booleans, and ints too large for a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{what} must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ParameterError(f"{what} {value} is too large a number") from None


@dataclass
class StageEvent:
    """A finished stage of :func:`art`, as handed to its ``on_stage`` callback.

    Attributes
    ----------
    stage : str
        ``"colour"``, ``"stipple"``, ``"tour"`` or ``"path"``.
    pen : Pen or None
        The pen the stage was for (None for the colour separation).
    separation : Separation
        The colour separation (``pens``, ``channels``).
    counts : list of int
        Points per pen of the separation (0: the pen is not drawn).
    canvas_mm : (float, float)
        Canvas size.
    stipples_px, tours_mm : list of ndarray
        The drawn pens' stipples (image pixels) and tours (canvas mm) finished so far, in order.
    layers : list of Layer
        The drawing's layers finished so far.
    """

    stage: str
    pen: Any
    separation: Any
    counts: list[int]
    canvas_mm: tuple[float, float]
    stipples_px: list[np.ndarray]
    tours_mm: list[np.ndarray]
    layers: list[Layer]


@dataclass
class ArtResult:
    """What :func:`art` returns: the drawing, its report and the intermediate stage outputs."""

    drawing: Drawing
    report: dict[str, Any]
    image: np.ndarray
    separation: Any
    stipples_px: list[np.ndarray] = field(default_factory=list)
    tours_mm: list[np.ndarray] = field(default_factory=list)
    scale_mm_per_px: float = 1.0
    offset_mm: tuple[float, float] = (0.0, 0.0)


def fit_image_to_canvas(
    image_hw: tuple[int, int], canvas_mm: tuple[float, float] | None
) -> tuple[tuple[float, float], float, tuple[float, float]]:
    """Canvas size, mm-per-pixel scale and offset that fit an image of ``(H, W)`` pixels, centred."""
    h, w = image_hw
    if canvas_mm is None:
        # The image's aspect, fitted inside the paper's 315 x 250 mm sheet.
        s = min(315.0 / w, 250.0 / h)
        canvas_mm = (w * s, h * s)
    cw, ch = canvas_mm
    scale = min(cw / w, ch / h)
    off = ((cw - w * scale) / 2.0, (ch - h * scale) / 2.0)
    return (float(cw), float(ch)), float(scale), (float(off[0]), float(off[1]))


#: Raised whenever a stage's code changes what it outputs for the same inputs (with ``__version__``
#: it is part of every cache key, so an upgraded engine never serves an old engine's results).
CACHE_REVISION = 3


class StageCache:
    """Finished stage outputs stored as ``.npz`` files keyed by a hash of their inputs and parameters.

    Rerunning an interrupted job resumes from the last finished stage instead of starting over.
    Every key also holds the package version and :data:`CACHE_REVISION`; an entry that cannot be
    read, or fails the caller's check, is deleted and recomputed, with a one-line ``note``.
    """

    def __init__(self, directory: Path | None, note: Progress | None = None):
        self.directory = directory
        self.note = note or (lambda _msg: None)

    @staticmethod
    def key(*parts: Any) -> str:
        h = hashlib.sha256(f"tspbot {__version__} cache {CACHE_REVISION}".encode())
        for p in parts:
            if isinstance(p, np.ndarray):
                h.update(str(p.shape).encode())
                h.update(str(p.dtype).encode())
                h.update(np.ascontiguousarray(p).tobytes())
            else:
                h.update(repr(p).encode())
            h.update(b"\x00")
        return h.hexdigest()[:24]

    def get(self, stage: str, key: str,
            check: Callable[[dict[str, np.ndarray]], bool] | None = None) -> dict[str, np.ndarray] | None:
        """The entry's arrays, or None when missing, unreadable or refused by ``check``."""
        if self.directory is None:
            return None
        path = self.directory / f"{stage}-{key}.npz"
        if not path.is_file():
            return None
        try:
            arrays = fsutil.read_npz(path)
            ok = check is None or bool(check(arrays))
        except (OSError, ValueError, EOFError, KeyError, TypeError, IndexError, zipfile.BadZipFile):
            ok = False
        if not ok:
            self.note(f"cache     {path.name} is damaged or invalid: discarded, recomputing")
            path.unlink(missing_ok=True)
            return None
        return arrays

    def put(self, stage: str, key: str, **arrays: np.ndarray) -> None:
        if self.directory is None:
            return
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        fsutil.write_bytes(self.directory / f"{stage}-{key}.npz", buf.getvalue())


def _stipples_ok(shape: tuple[int, ...], count: int) -> Callable[[dict[str, np.ndarray]], bool]:
    """Check of a cached stipple entry: finite points inside the channel, about ``count`` of them."""
    h, w = shape[:2]

    def check(a: dict[str, np.ndarray]) -> bool:
        p, sec = a["points"], a["seconds"]
        return (p.ndim == 2 and p.shape[1] == 2 and 0 < len(p) <= 2 * count + 16
                and np.issubdtype(p.dtype, np.floating) and bool(np.isfinite(p).all())
                and bool((p >= 0).all()) and bool((p[:, 0] <= w).all()) and bool((p[:, 1] <= h).all())
                and sec.shape == () and bool(np.isfinite(sec)))
    return check


def _tour_ok(n: int) -> Callable[[dict[str, np.ndarray]], bool]:
    """Check of a cached tour entry: a permutation of the ``n`` points."""
    def check(a: dict[str, np.ndarray]) -> bool:
        o = a["order"]
        return (o.shape == (n,) and np.issubdtype(o.dtype, np.integer)
                and bool(np.array_equal(np.sort(o), np.arange(n))) and a["seconds"].shape == ())
    return check


def _work_image(rgb: np.ndarray, max_pixels: int) -> np.ndarray:
    h, w = rgb.shape[:2]
    if h * w <= max_pixels:
        return rgb
    from skimage.transform import resize

    f = (max_pixels / (h * w)) ** 0.5
    shape = (max(1, int(h * f)), max(1, int(w * f)))
    return np.clip(resize(rgb, shape, order=1, anti_aliasing=True), 0.0, 1.0)


#: Mean ink layers a pen may lay over the canvas (0.7124 w sqrt(N / A), Beardwood-Halton-Hammersley).
MAX_MEAN_COVERAGE = 4.0


def _check_budget(counts: Any, sep: Any, canvas: tuple[float, float], opts: ArtOptions, *,
                  dark_max: float) -> None:
    """Refuse an empty drawing, and stipple counts far beyond what a pen's line can show."""
    if int(np.sum(counts)) <= 0:
        has_ink = dark_max > max(float(opts.white), 0.02) or any(
            np.max(c) > 0 for c in sep.channels if np.size(c))
        if has_ink:
            raise ParameterError(f"--points {opts.points} is too few for any pen to draw a line; give "
                                 "more points (or --points auto)")
        raise InputError("the image has no ink to draw: it is paper-white (or lighter than every pen) "
                         "throughout; use an image with darker areas, or raise its contrast")
    if opts.allow_huge:
        return
    area = float(canvas[0] * canvas[1])
    for pen, n in zip(sep.pens, counts, strict=True):
        n_max = int(area * (MAX_MEAN_COVERAGE / (0.7124 * pen.width_mm)) ** 2)
        if n > n_max:
            raise ParameterError(
                f"pen {pen.name!r}: {int(n):,} points on {canvas[0]:.0f} x {canvas[1]:.0f} mm would lay "
                f"its {pen.width_mm:g} mm line {MAX_MEAN_COVERAGE:g} times over the whole canvas (limit "
                f"{n_max:,} points); use fewer points or a larger canvas, or --allow-huge")


def _await_tour_kernels() -> None:
    """If a prewarm child is still compiling the tour kernels, compile the path's meanwhile, then wait."""
    from tspbot import _prewarm
    from tspbot.path.optimize import warm_up as warm_up_path

    pw = _prewarm.active()
    if pw is not None and pw.pending("tour"):
        warm_up_path()
        pw.wait("tour")


def _colour_stage(work: np.ndarray, opts: ArtOptions
                  ) -> tuple[Any, list[int], Any, tuple[float, float], float, Any, dict[str, Any]]:
    """The colour stage: the toned work image separated into pens, the points per pen and the channels
    to stipple (with ``tone="drawn"``, the densities that draw each tone after the path stage), the
    canvas (mm), its mm per pixel and offset, and the tone report."""
    from tspbot.colour import allocate_points, separate
    from tspbot.colour import tone as tone_mod

    toned = tone_mod.apply_tone_curve(work, gamma=opts.gamma, contrast=opts.contrast)
    sep = separate(toned, opts.palette, rng=opts.seed)
    canvas, scale, off = fit_image_to_canvas(work.shape[:2], opts.canvas_mm)
    tone_report: dict[str, Any] = {"model": opts.tone, "gamma": opts.gamma, "contrast": opts.contrast}
    if opts.tone == "drawn":
        # the darkest coverage each pen's lines reach after the path stage, the separation solved
        # within it, then the stipple densities (and their number) that draw it
        model = tone_mod.DEFAULT_MODEL
        caps = [model.peak(p.width_mm, opts.d_eps, opts.kappa_eps)[1] for p in sep.pens]
        sep, plan_t = tone_mod.drawable_plan(
            sep, toned, mm_per_px=scale, d_eps=opts.d_eps, kappa_eps=opts.kappa_eps,
            n_points=None if opts.points == "auto" else int(opts.points),
            max_points=opts.max_auto_points, white=opts.white, model=model)
        counts = plan_t.counts
        stipple_channels = plan_t.channels
        for pen, c in zip(sep.pens, counts, strict=True):
            if c == 0 and pen.name not in {d.get("pen") for d in sep.dropped}:
                sep.dropped.append({"pen": pen.name, "reason": "its tones need fewer than "
                                    f"{tone_mod.MIN_PEN_POINTS} points", "ink_share": 0.0})
        r_min = sep.stats["drawable"]["darkest_reflectance"]
        tone_report.update(
            white=opts.white, coverage_model=model.as_dict(),
            pen_coverage_knee={p.name: round(c, 4) for p, c in zip(sep.pens, caps, strict=True)},
            pen_coverage_max={k: round(v, 4) for k, v in sep.stats["drawable"]["caps"].items()},
            darkest_reflectance=round(r_min, 4),
            darkest_darkness=round(1.0 - float(tone_mod._ink.linear_to_srgb(np.array(r_min))), 4),
            points_full_tone=plan_t.stats["points_full_tone"],
            gamut_shrink=round(plan_t.stats["gamut_shrink"], 4),
            density_scale=round(plan_t.stats["density_scale"], 4),
            pens=plan_t.stats["pens"])
    else:
        counts = allocate_points(sep, int(opts.points))
        stipple_channels = sep.channels
    return sep, counts, stipple_channels, canvas, scale, off, tone_report


def _stipple_stage(cache: StageCache, opts: ArtOptions, img_key: str, counts: list[int],
                   stipple_channels: Any, child_seeds: list[int]
                   ) -> tuple[list[str], dict[int, tuple[np.ndarray, float, bool]], float]:
    """Every pen's stipples (points, seconds, from the cache): their cache keys, the stipples by pen
    index and the wall time."""
    from tspbot.stipple import stipple

    # Stipple every channel first, in parallel threads (the kernels release the GIL), from the cache
    # where a previous run finished them.
    # the channel itself is in the key: it carries the palette's content, the tone settings, the
    # coverage model and the path settings that shaped it
    skeys = [StageCache.key(img_key, opts.palette, k, int(c), opts.stippler, child_seeds[k],
                            opts.tone, np.asarray(stipple_channels[k], dtype=np.float64))
             for k, c in enumerate(counts)]
    stippled: dict[int, tuple[np.ndarray, float, bool]] = {}
    todo = []
    for k, c in enumerate(counts):
        if c <= 0:
            continue
        hit = cache.get("stipple", skeys[k], check=_stipples_ok(np.shape(stipple_channels[k]), int(c)))
        if hit is not None:
            stippled[k] = (hit["points"], float(hit["seconds"]), True)
        else:
            todo.append(k)

    def _run_stipple(k: int) -> tuple[int, np.ndarray, float]:
        t = time.perf_counter()
        res = stipple(stipple_channels[k], int(counts[k]), method=opts.stippler, rng=child_seeds[k])
        return k, res.points, time.perf_counter() - t

    t_stipple_wall = time.perf_counter()
    if todo:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=min(len(todo), os.cpu_count() or 1)) as pool:
            for k, pts, secs in pool.map(_run_stipple, todo):
                cache.put("stipple", skeys[k], points=pts, seconds=np.float64(secs))
                stippled[k] = (pts, secs, False)
    t_stipple_wall = time.perf_counter() - t_stipple_wall
    return skeys, stippled, t_stipple_wall


def _tour_jobs(cache: StageCache, opts: ArtOptions, counts: list[int],
               stippled: dict[int, tuple[np.ndarray, float, bool]], skeys: list[str], child_seeds: list[int],
               canvas: tuple[float, float], scale: float, off: Any) -> tuple[dict[int, dict[str, Any]], list]:
    """Per pen: its stipples in pixels and on the canvas, its tour's cache key and cached tour, and its
    job among the tours still to solve (``TourJob`` list, solved together by the workers)."""
    from tspbot.tour.distribute import TourJob

    n_total = max(1, int(sum(counts)))
    tsp_total = opts.tsp_time
    # Every pen's stipples on the canvas, and its tour from the cache or from the workers, which
    # solve the missing ones at once (the same tours as one after the other).
    edge = min(2.0 * opts.d_eps, 0.25 * min(canvas))
    lo_px = (edge - np.asarray(off)) / scale
    hi_px = (np.asarray(canvas) - edge - np.asarray(off)) / scale
    prep: dict[int, dict[str, Any]] = {}
    jobs: list[TourJob] = []
    for k, count in enumerate(counts):
        if count <= 0:
            continue
        # Stipples within the path stage's deviation bound (2 d_eps) of the canvas edge are moved in
        # to it, so that the smoothed curve, which may swing out by that much, stays on the paper.
        pts_px = np.clip(stippled[k][0], np.minimum(lo_px, hi_px), np.maximum(lo_px, hi_px))
        pts_mm = pts_px * scale + np.asarray(off)
        if tsp_total is not None:
            budget: float | None = tsp_total * len(pts_px) / n_total
            kicks = None
        else:
            budget, kicks = None, round(float(opts.tsp_kicks_per_point) * len(pts_px))
        tkey = StageCache.key(skeys[k], budget, kicks, opts.closed, child_seeds[k])
        hit = cache.get("tour", tkey, check=_tour_ok(len(pts_mm))) if len(pts_px) else None
        prep[k] = {"px": pts_px, "mm": pts_mm, "key": tkey, "hit": hit, "job": -1}
        if len(pts_px) and hit is None:
            prep[k]["job"] = len(jobs)
            jobs.append(TourJob(pts_mm, time_limit=budget, max_kicks=kicks, seed=child_seeds[k],
                                closed=opts.closed))
    return prep, jobs


def _tour_workers(opts: ArtOptions, jobs: list) -> int | None:
    """Worker processes for the tours to solve: one (in process) for small batches or few cores unless
    the options ask otherwise."""
    if opts.workers is None and opts.scheduler is None and (
            sum(len(j.points) for j in jobs) < PARALLEL_TOUR_POINTS or (os.cpu_count() or 1) < PARALLEL_TOUR_CORES):
        return 1
    return opts.workers


def _tour_result(entry: dict[str, Any], batch: Any, cache: StageCache) -> tuple[np.ndarray, float]:
    """A pen's tour (visiting order) and seconds: from the cache, else from the workers (then cached)."""
    hit = entry["hit"]
    if hit is not None:
        return hit["order"], float(hit["seconds"])
    order, tsp_s = batch.result(entry["job"])
    cache.put("tour", entry["key"], order=order, seconds=np.float64(tsp_s))
    return order, tsp_s


def _path_stage(tour_pts: np.ndarray, opts: ArtOptions, canvas: tuple[float, float]
                ) -> tuple[Stroke, Any, float, float]:
    """One pen's path stage: its stroke, the path result, seconds and the length drawn (mm)."""
    from tspbot.geometry import stroke_polyline
    from tspbot.path import optimize_path

    t0 = time.perf_counter()
    # the curve stays on the canvas (its control polygon inside it): any drawing that fits plans
    path = optimize_path(tour_pts, d_eps=opts.d_eps, kappa_eps=opts.kappa_eps, closed=opts.closed,
                         bounds=(0.0, 0.0, float(canvas[0]), float(canvas[1])))
    path_s = time.perf_counter() - t0
    stroke = Stroke(path.points, path.beziers, closed=opts.closed)
    # line length the path stage drew against the tour's: the tone it gave up (or added)
    drawn = stroke_polyline(stroke, 0.02)
    drawn_len = float(np.hypot(*np.diff(drawn, axis=0).T).sum()) if len(drawn) > 1 else 0.0
    return stroke, path, path_s, drawn_len


def _art_report(opts: ArtOptions, drawing: Drawing, rgb: np.ndarray, work: np.ndarray, sep: Any,
                canvas: tuple[float, float], counts: list[int], layer_reports: list[dict[str, Any]],
                tone_report: dict[str, Any], seconds: dict[str, float]) -> dict[str, Any]:
    """``report.json`` of an art run (``seconds``: ``colour_s``, ``stipple_wall_s`` and ``t_all``, the
    ``perf_counter`` at its start)."""
    t_colour, t_stipple_wall, t_all = seconds["colour_s"], seconds["stipple_wall_s"], seconds["t_all"]
    tsp_total = opts.tsp_time
    totals = {
        "points": int(sum(r.get("points", 0) for r in layer_reports)),
        "stipple_s": round(sum(r.get("stipple_s", 0.0) for r in layer_reports), 4),
        "tsp_s": round(sum(r.get("tsp_s", 0.0) for r in layer_reports), 4),
        "tour_length_mm": round(sum(r.get("tour_length_mm", 0.0) for r in layer_reports), 3),
        "points_after_simplify": int(sum(r.get("points_after_simplify", 0) for r in layer_reports)),
        "colour_s": round(t_colour, 4),
        "stipple_wall_s": round(t_stipple_wall, 4),
        "wall_s": round(time.perf_counter() - t_all, 4),
    }
    params = asdict(opts)
    if params.get("canvas_mm") is not None:
        params["canvas_mm"] = list(params["canvas_mm"])
    params["tsp_time_total_s"] = tsp_total
    report: dict[str, Any] = {
        "version": __version__,
        "input": {
            "image": drawing.metadata["source"],
            "size_px": [int(rgb.shape[1]), int(rgb.shape[0])],
            "work_size_px": [int(work.shape[1]), int(work.shape[0])],
        },
        "parameters": params,
        "palette": {"mode": sep.mode, "pens": [asdict(p) for p in sep.pens],
                    "dropped": list(getattr(sep, "dropped", []) or [])},
        "canvas_mm": [canvas[0], canvas[1]],
        "layers": layer_reports,
        "totals": totals,
        "tone": tone_report,
    }
    if opts.tone == "drawn":
        n_req = int(sum(counts))
        tone_report["points_planned"] = n_req
        tone_report["points_capped"] = bool(opts.points == "auto"
                                            and tone_report["points_full_tone"] > n_req)
        # the length the path stage gave up, as drawn coverage (line area per canvas area)
        lost = [r.get("length_lost_share", 0.0) for r in layer_reports if r.get("points", 0)]
        tone_report["length_lost_share_max"] = max(lost) if lost else 0.0
    return report


def art(
    image: str | Path | np.ndarray,
    options: ArtOptions | None = None,
    *,
    cache_dir: str | Path | None = None,
    progress: Progress | None = None,
    on_stage: Callable[[StageEvent], None] | None = None,
) -> ArtResult:
    """Turn an image into a multi-pen TSP drawing.

    Parameters
    ----------
    image : path or ndarray
        The input image (any format Pillow reads) or an RGB(A)/grey array.
    options : ArtOptions
        Pipeline parameters.
    cache_dir : path, optional
        Where finished stages are cached; ``None`` disables the cache.
    progress : callable, optional
        Called with one line of text per finished stage.
    on_stage : callable, optional
        Called with a :class:`StageEvent` after each stage line (the colour separation, and each
        pen's stipples, tour and path), with the outputs finished so far (e.g. for live pictures).

    Returns
    -------
    ArtResult
    """
    from tspbot.imageio import darkness, load_image
    from tspbot.tour.distribute import TourBatch

    opts = options or ArtOptions()
    opts.check()
    say = progress or (lambda _msg: None)
    cache = StageCache(Path(cache_dir) if cache_dir is not None else None, note=say)
    t_all = time.perf_counter()

    t0 = time.perf_counter()
    rgb = load_image(image, allow_huge=opts.allow_huge)
    work = _work_image(rgb, opts.max_work_pixels)
    if work.shape[:2] != rgb.shape[:2]:
        say(f"input     {rgb.shape[1]} x {rgb.shape[0]} px stippled at {work.shape[1]} x "
            f"{work.shape[0]} px (--work-mp {opts.max_work_pixels / 1e6:g})")
    img_key = StageCache.key(work)
    sep, counts, stipple_channels, canvas, scale, off, tone_report = _colour_stage(work, opts)
    t_colour = time.perf_counter() - t0
    say(f"colour    {sep.mode}: {len(sep.pens)} pen(s) "
        f"[{', '.join(p.name for p in sep.pens)}] in {t_colour:.2f} s")
    for d in getattr(sep, "dropped", []) or []:
        say(f"          pen {d.get('pen')!r} left out: {d.get('reason')}")

    def emit(stage: str, pen: Any = None) -> None:
        if on_stage is not None:
            on_stage(StageEvent(stage, pen, sep, [int(c) for c in counts], canvas,
                                list(stipples_px), list(tours_mm), list(layers)))

    _check_budget(counts, sep, canvas, opts, dark_max=float(darkness(work).max()))

    layers: list[Layer] = []
    layer_reports: list[dict[str, Any]] = []
    stipples_px: list[np.ndarray] = []
    tours_mm: list[np.ndarray] = []
    emit("colour")
    ss = np.random.SeedSequence(opts.seed)
    child_seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(max(1, len(sep.pens)))]
    skeys, stippled, t_stipple_wall = _stipple_stage(cache, opts, img_key, counts, stipple_channels,
                                                     child_seeds)

    prep, jobs = _tour_jobs(cache, opts, counts, stippled, skeys, child_seeds, canvas, scale, off)
    if jobs:
        _await_tour_kernels()  # workers load the compiled kernels from the cache, not compile them
    with TourBatch(jobs, workers=_tour_workers(opts, jobs), scheduler=opts.scheduler) as batch:
        for k, (pen, count) in enumerate(zip(sep.pens, counts, strict=True)):
            rep: dict[str, Any] = {"pen": pen.name, "color": pen.color, "width_mm": pen.width_mm,
                                   "points_requested": int(count)}
            if count <= 0:
                rep.update(points=0, stipple_s=0.0, tsp_s=0.0, tour_length_mm=0.0,
                           points_after_simplify=0)
                layer_reports.append(rep)
                continue
            _pts, stipple_s, cached = stippled[k]
            pts_px, pts_mm, hit = prep[k]["px"], prep[k]["mm"], prep[k]["hit"]
            stipples_px.append(pts_px)
            say(f"stipple   {pen.name}: {len(pts_px):,} points in {stipple_s:.2f} s"
                + (" (cached)" if cached else ""))
            emit("stipple", pen)
            if len(pts_px) == 0:
                rep.update(points=0, stipple_s=stipple_s, tsp_s=0.0, tour_length_mm=0.0,
                           points_after_simplify=0)
                layer_reports.append(rep)
                continue
            order, tsp_s = _tour_result(prep[k], batch, cache)
            tour_pts = pts_mm[order]
            tours_mm.append(tour_pts)
            seg = np.diff(np.vstack([tour_pts, tour_pts[:1]]) if opts.closed else tour_pts, axis=0)
            tour_len = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
            say(f"tour      {pen.name}: {tour_len / 1000:.2f} m in {tsp_s:.2f} s"
                + (" (cached)" if hit is not None else ""))
            emit("tour", pen)

            stroke, path, path_s, drawn_len = _path_stage(tour_pts, opts, canvas)
            layers.append(Layer(pen, [stroke]))
            pstats = dict(path.stats)
            say(f"path      {pen.name}: {len(pts_px):,} -> {len(path.points):,} points, "
                f"max curvature {pstats.get('max_curvature_per_mm', float('nan')):.2f}/mm "
                f"in {path_s:.2f} s")
            emit("path", pen)
            rep.update(
                points=len(pts_px),
                stipple_s=round(stipple_s, 4),
                tsp_s=round(tsp_s, 4),
                tour_length_mm=round(tour_len, 3),
                points_after_simplify=len(path.points),
                path_s=round(path_s, 4),
                path=pstats,
                drawn_length_mm=round(drawn_len, 3),
                length_lost_share=round(1.0 - drawn_len / tour_len, 4) if tour_len > 0 else 0.0,
            )
            layer_reports.append(rep)

    drawing = Drawing(canvas[0], canvas[1], layers, metadata={
        "source": str(image) if not isinstance(image, np.ndarray) else "<array>",
        "tspbot_version": __version__,
        "image_px": [int(work.shape[1]), int(work.shape[0])],
        "mm_per_px": scale,
        "offset_mm": list(off),
    })
    if sep.pen_lengths:  # the palette's max_length_m, read by the plotter exports
        drawing.metadata["pen_max_length_m"] = dict(sep.pen_lengths)
    report = _art_report(opts, drawing, rgb, work, sep, canvas, counts, layer_reports, tone_report,
                         {"colour_s": t_colour, "stipple_wall_s": t_stipple_wall, "t_all": t_all})
    # the drawing's fidelity needs its render: write_art measures it on the preview
    # (report.json color_fidelity.drawing), tspbot.sim._fidelity.art_fidelity on an ArtResult
    return ArtResult(drawing, report, work, sep, stipples_px, tours_mm, scale, off)


#: Points over the tours to solve, and cores, from which art() solves the pens' tours in worker
#: processes by default. Starting a worker and loading the compiled kernels takes a few seconds, and
#: one tour already keeps two cores busy (its kick batches run in parallel): on 2 cores, Starry Night
#: at 81,591 points took 39.3 / 43.6 s serially and 41.1 / 48.9 s with 2 workers.
PARALLEL_TOUR_POINTS = 60_000
PARALLEL_TOUR_CORES = 4

#: The largest image the stipple stage works on (``--work-mp``), as the image reader's own limit.
MAX_WORK_PIXELS = 50_000_000
#: The preview is rendered at 150 dpi, or at the dpi that keeps it within this many pixels.
PREVIEW_MAX_PIXELS = 16_000_000

#: The plotter whose time estimate goes into the art report (``report.json`` ``plotter``).
PLOTTER_PROFILE = "generic-z"

ART_OUTPUTS = ("drawing.json", "drawing.npz", "art.svg", "preview.png", "input.png", "channels.png",
               "stipples.png", "tours.png", "palette.toml", "report.html", "report.json")


def preview_dpi(size_mm: tuple[float, float]) -> float:
    """150 dpi, or less for a canvas whose preview would exceed :data:`PREVIEW_MAX_PIXELS`."""
    area_in2 = size_mm[0] * size_mm[1] / 25.4**2
    return float(min(150.0, (PREVIEW_MAX_PIXELS / area_in2) ** 0.5))


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, MB (0 where the platform does not say)."""
    try:
        import resource
    except ImportError:  # not on Windows
        return 0.0
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(kb / (1024.0 if sys.platform != "darwin" else 1024.0**2), 1)


def write_art(result: ArtResult, out_dir: str | Path, *, progress: Progress | None = None,
              force: bool = False, protect_files: tuple[str | Path, ...] = ()) -> dict[str, Path]:
    """Write ``art.svg``, ``preview.png``, ``drawing.json``/``.npz``, ``report.json``, ``report.html``
    and the stage pictures (and ``palette.toml`` for a clustered palette) into ``out_dir``.

    Everything is built in a hidden staging folder first and moved in at the end, ``report.json``
    last: an interrupted or failed write leaves the previous outputs (or none) and never a mixture.
    The folder must be new, empty or tspbot's own (see :func:`tspbot.fsutil.output_dir`; ``force``
    writes beside foreign files without touching them); ``protect_files`` (the input image) are
    never overwritten. Returns the paths by name.

    What does not depend on the preview (the drawing, the SVG, the stage pictures, ``pens.png``,
    the separation's colour fidelity) is made on threads (``TSPBOT_THREADS``; 1 makes it in turn)
    while the preview is rendered, and the preview's PNG while it is measured: zlib, Pillow, Agg
    and numpy release the GIL. Each file is the one a single thread writes, and the report the same,
    its warnings in the same order.
    """
    from concurrent.futures import Future, ThreadPoolExecutor

    from tspbot._threads import thread_count
    from tspbot.colour import color_fidelity, reconstruct
    from tspbot.export.svg import write_svg
    from tspbot.sim.figures import write_art_figures
    from tspbot.sim.render import render_drawing, write_png
    from tspbot.sim.stages import write_stage_images

    say = progress or (lambda _msg: None)
    out = Path(out_dir)
    t0 = time.perf_counter()
    report = result.report
    names: dict[str, str] = {"drawing": "drawing.json", "svg": "art.svg", "preview": "preview.png",
                             "report": "report.json"}

    def picture(what: str, write: Callable[[], Any]) -> str | None:
        """Pictures for the report: a failed write (full disk, ...) is an error, anything else a
        warning (returned), never a reason to lose the drawing."""
        try:
            write()
        except OSError:
            raise
        except Exception as exc:
            return f"{what}: {type(exc).__name__}: {exc}"
        return None

    n_threads = thread_count()
    pool = ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="tspbot-write")

    def submit(fn: Callable[..., Any], *args: Any) -> Future[Any]:
        if n_threads > 1:
            return pool.submit(fn, *args)
        done: Future[Any] = Future()  # one thread: in turn, in the order submitted
        try:
            done.set_result(fn(*args))
        except Exception as exc:
            done.set_exception(exc)
        return done

    with fsutil.output_dir(out, "art", force=force, protect_files=protect_files,
                           legacy=ART_OUTPUTS) as tmp:
        try:
            def separation_fidelity() -> tuple[float, dict[str, Any]]:
                """The stipple spacing, and the colour fidelity of the separation itself (ink
                model): it needs no preview."""
                n = max(1, report["totals"]["points"])
                h, w = result.image.shape[:2]
                spacing_px = float(np.sqrt(h * w / n))
                paper = getattr(result.separation, "paper", "#ffffff")
                if (report.get("tone") or {}).get("model") == "drawn":
                    from tspbot.colour.tone import reconstruct_area

                    # the drawn model's channels are area coverages of line layers, not ink amounts
                    recon = reconstruct_area(result.separation.pens, result.separation.channels,
                                             paper=paper)
                else:
                    recon = reconstruct(result.separation.pens, result.separation.channels,
                                        paper=paper)
                return spacing_px, color_fidelity(result.image, recon, sigma_px=spacing_px)

            separation_job = submit(separation_fidelity)
            # the stipples are those of the pens with points requested (report layers: one a pen)
            pens = list(getattr(result.separation, "pens", None) or [])
            asked = [int(la.get("points_requested", 1)) for la in report.get("layers") or []]
            stipple_pens = ([p for p, k in zip(pens, asked, strict=True) if k > 0]
                            if len(asked) == len(pens) else None)
            stage_job = submit(picture, "stage images", lambda: write_stage_images(
                tmp, image=result.image, separation=result.separation,
                stipples_px=result.stipples_px, tours_mm=result.tours_mm, drawing=result.drawing,
                stipple_pens=stipple_pens))
            jobs = [submit(result.drawing.save, tmp), submit(write_svg, result.drawing, tmp / "art.svg")]
            # pens.png needs only the layers' report (a copy: the report still changes meanwhile)
            pens_job = submit(picture, "figures", lambda rep=dict(report): write_art_figures(
                tmp, rep, names=("pens",)))
            preview = render_drawing(result.drawing, dpi=preview_dpi(result.drawing.size_mm))
            jobs.append(submit(write_png, preview, tmp / "preview.png"))
            if getattr(result.separation, "palette_toml", None):
                fsutil.write_text(tmp / "palette.toml", result.separation.palette_toml)
                names["palette"] = "palette.toml"

            # Colour fidelity: of the separation itself (ink model), and of the rendered drawing.
            try:
                spacing_px, fid_separation = separation_job.result()
                fid: dict[str, Any] = {"separation": fid_separation, "spacing_px": spacing_px}
                fid["drawing"] = _drawing_fidelity(result, preview, spacing_px)
                fid["delta_e_mean"] = fid["drawing"]["delta_e_mean"]
                fid["delta_e_p95"] = fid["drawing"]["delta_e_p95"]
                report["color_fidelity"] = fid
            except OSError:
                raise
            except Exception as exc:  # fidelity is a measurement; it must not lose the drawing
                report["color_fidelity"] = {"error": f"{type(exc).__name__}: {exc}"}
            # tone.png, of the fidelity just measured
            tone_job = submit(picture, "figures", lambda rep=dict(report): write_art_figures(
                tmp, rep, names=("tone",)))
            # how long a pen plotter takes (the generic profile's machine; `tspbot export gcode`
            # prints it for the chosen profile)
            from tspbot.export.gcode import load_profile
            from tspbot.export.plotter_time import plot_time

            est = plot_time(result.drawing, load_profile(PLOTTER_PROFILE))
            for job in jobs:
                job.result()
            # the warnings in the order of the pictures, one for the figures (as when one call
            # drew both and stopped at the first error)
            figure_warnings = [w for w in (pens_job.result(), tone_job.result()) if w]
            for warning in [stage_job.result(), *figure_warnings[:1]]:
                if warning:
                    report.setdefault("warnings", []).append(warning)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)  # nothing writes once the folder goes
        report["plotter"] = {"profile": PLOTTER_PROFILE, **est.as_dict()}
        report["totals"]["plotter_min"] = report["plotter"]["plotter_min"]
        report["totals"]["write_s"] = round(time.perf_counter() - t0, 4)
        report["totals"]["preview_dpi"] = round(preview_dpi(result.drawing.size_mm), 1)
        report["totals"]["peak_rss_mb"] = peak_rss_mb()
        fsutil.write_json(tmp / "report.json", report)
        try:
            from tspbot.sim import write_report_html

            write_report_html(tmp / "report.html", run_dir=tmp)
            names["report_html"] = "report.html"
        except OSError:
            raise
        except Exception as exc:  # the page is a view of files already written
            say(f"warning   report.html not written: {type(exc).__name__}: {exc}")
    say(f"wrote     {out}")
    return {k: out / v for k, v in names.items()}


def _drawing_fidelity(result: ArtResult, preview: np.ndarray, spacing_px: float) -> dict[str, Any]:
    """Fidelity of the rendered drawing against the input: the one definition (docs/tone.md)."""
    from tspbot.sim._fidelity import drawing_fidelity

    return drawing_fidelity(result.image, preview, result.drawing.size_mm, result.scale_mm_per_px,
                            result.offset_mm, spacing_px)


# --- robot half ----------------------------------------------------------------------------------
#: What `tspbot plan` wrote before output folders had manifests (adopted, not refused, on a rerun).
PLAN_OUTPUTS = ("trajectories", "programs", "trajectories.bag", "rosbag2_plan", "ros2_goals", "sim.png",
                "reach.png", "animation.html", "report.json", "report.html", "drawn.npz",
                "run-checkpoint.json")


@dataclass
class PlanResult:
    """What :func:`plan_drawing` returns: placement, motion, validation, simulation and the report."""

    drawing: Drawing
    cell: Any
    placement: Any
    motion: Any
    validation: Any
    sim: Any
    report: dict[str, Any]
    #: The cell's reachability map that placement used (fixed cells; None for mobile ones), kept
    #: for ``reach.png`` so that the same grid of IK is not solved twice.
    reach: Any = None


def _canvas_reference(drawing: Drawing) -> np.ndarray | None:
    """The input image laid on the drawing's canvas (white around it), for the simulation's fidelity."""
    meta = drawing.metadata
    src = meta.get("source")
    if not src or src == "<array>" or not Path(src).is_file():
        return None
    from skimage.transform import resize

    from tspbot.imageio import load_image

    img = load_image(src)
    w_px, h_px = meta.get("image_px", [img.shape[1], img.shape[0]])
    scale = float(meta.get("mm_per_px", drawing.width_mm / w_px))
    ox, oy = meta.get("offset_mm", [0.0, 0.0])
    ppm = 1.0 / scale  # keep the image's own resolution on the canvas
    # float(): under numpy 1.x round() of a numpy scalar stays a float
    cw, ch = round(float(drawing.width_mm) * ppm), round(float(drawing.height_mm) * ppm)
    canvas = np.ones((max(1, ch), max(1, cw), 3))
    img = resize(img, (int(h_px), int(w_px)), order=1, anti_aliasing=True)
    r0, c0 = round(float(oy) * ppm), round(float(ox) * ppm)
    r1, c1 = min(ch, r0 + img.shape[0]), min(cw, c0 + img.shape[1])
    canvas[r0:r1, c0:c1] = img[: r1 - r0, : c1 - c0]
    return canvas


def warm_up(cell: Any = "dual-ur5e") -> None:
    """Load (or compile, on the very first run) the robot half's kernels by planning a tiny drawing
    (two pens, 60 x 40 mm of wavy loops) in ``cell`` (a name or a Cell): placement, motion,
    validation, simulation, and the number formatting of the plan's stream writers."""
    from tspbot.drawing import Pen
    from tspbot.export import _numfmt
    from tspbot.path import optimize_path

    _numfmt.warm_up()

    layers = []
    for k, (name, color) in enumerate((("cyan", "#00aeef"), ("black", "#000000"))):
        t = np.linspace(0.0, 2.0 * np.pi, 90, endpoint=False)
        r = 12.0 + 2.0 * np.sin(5.0 * t + k)
        pts = np.column_stack([30.0 + r * np.cos(t), 20.0 + 0.8 * r * np.sin(t)])
        res = optimize_path(pts, closed=True)
        layers.append(Layer(Pen(name, color), [Stroke(res.points, res.beziers, closed=True)]))
    plan_drawing(Drawing(60.0, 40.0, layers), cell, simulate=True)


def plan_drawing(
    drawing: Drawing,
    cell: Any,
    *,
    speed_scale: float = 0.2,
    mode: str = "shared",
    canvas: tuple[float, float] | str | None = "drawing",
    step_mm: float = 1.0,
    simulate: bool = True,
    progress: Progress | None = None,
    max_run_mm: float | None = None,
    pen_length_m: float | None = None,
    on_motion: Callable[[float], None] | None = None,
) -> PlanResult:
    """Place ``drawing`` in ``cell``, plan and time the robot motion, validate it and simulate it.

    Parameters
    ----------
    drawing : Drawing
        The art (canvas mm).
    cell : str or Cell
        A preset name (``dual-ur5e``, ``mobile-iiwa``), a cell TOML path or a loaded cell.
    speed_scale : float
        Share of each joint's maximum speed (the paper drew at 0.2).
    mode : {"shared", "split", "concurrent"}
        Dual-arm canvas: inside both arms' reach (the paper), split between them, or both arms
        drawing at once (see :func:`tspbot.cell.place` and :func:`tspbot.motion.coordinate.coordinate`).
    canvas : "drawing", "max", (w, h) mm or Rect
        Physical canvas size: the drawing's own size (default), the largest canvas of the drawing's
        aspect that the cell reaches (``"max"``; mobile cells: the drawing's size), a given size, or
        a :class:`tspbot.cell.Rect` that fixes where on the canvas plane too (a resumed plan's).
    step_mm : float
        Pose spacing along the strokes on the canvas (mm).
    simulate : bool
        Replay the trajectories through FK and render what the pen draws.
    max_run_mm : float, optional
        Cut every stroke into runs of at most this length on the drawing (mm), each drawn from
        rest to rest, the pen staying down between them (see :func:`tspbot.path.split.split_drawing`):
        the URScript parts for a pendant must end at rest every few thousand targets.
    pen_length_m : float, optional
        Metres of line a pen draws before it runs dry, for every pen the palette gives no
        ``max_length_m`` (kept in the drawing's metadata): the arm puts the worn pen back and takes
        a fresh one of the same colour, from a spare dock where the cell has one, else after a
        pause for the operator to put a fresh pen in the dock (a fixed tool: a pause to change it).
    on_motion : callable, optional
        Called with the motion planner's share of strokes done (0..1), e.g. for a progress bar.

    Raises
    ------
    ReachabilityError, IKError, ValidationError
        Nothing is returned for a plan that is not safe to run.
    """
    from tspbot import robot as robot_mod
    from tspbot.cell import Cell, Rect, load_cell, place
    from tspbot.motion import plan_motion, validate

    say = progress or (lambda _msg: None)
    if not (MIN_SPEED_SCALE <= speed_scale <= 1):
        raise ParameterError(f"--speed must be a share of the maximum joint speed from "
                             f"{MIN_SPEED_SCALE:g} to 1 (the paper drew at 0.2), got {speed_scale}")
    c = cell if isinstance(cell, Cell) else load_cell(cell)
    if max_run_mm is not None:
        from tspbot.path.split import split_drawing

        n0 = sum(len(la.strokes) for la in drawing.layers)
        drawing = split_drawing(drawing, _real(max_run_mm, "--max-run"))
        say(f"split     {n0} stroke(s) into {sum(len(la.strokes) for la in drawing.layers)} runs of at "
            f"most {max_run_mm:g} mm")
    from tspbot import _prewarm

    _prewarm.wait("plan")  # a prewarm child compiling the robot half's kernels: load them, not twice
    t0 = time.perf_counter()
    if canvas == "drawing":
        size: tuple[float, float] | None = drawing.size_mm
    elif canvas == "max" or canvas is None:
        size = None
    elif isinstance(canvas, str):
        raise ParameterError(f"canvas must be 'drawing', 'max' or a size in mm, got {canvas!r}")
    elif isinstance(canvas, Rect):
        size = canvas
    else:
        size = (_real(canvas[0], "canvas width"), _real(canvas[1], "canvas height"))
        if not (np.isfinite(size).all() and min(size) >= MIN_CANVAS_MM and max(size) <= MAX_CANVAS_MM):
            raise ParameterError(f"canvas {size[0]:g} x {size[1]:g} mm is outside {MIN_CANVAS_MM:g} mm "
                                 f"to {MAX_CANVAS_MM / 1000:g} m per side; give a real canvas size")
    from tspbot.export.plotter import pen_lengths

    if pen_length_m is not None:
        _real(pen_length_m, "--pen-length")
    reach = None
    if not c.is_mobile:  # what place() would compute itself, kept for reach.png
        from tspbot.cell import reachability_map

        reach = reachability_map(c)
    placement = place(drawing, c, canvas=size, mode=mode, step_mm=step_mm, reach=reach,
                      pen_lengths_m=pen_lengths(drawing, pen_length_m))
    t_place = time.perf_counter() - t0
    release_memory()
    rep_p = placement.report
    cw_mm, ch_mm = rep_p["canvas_mm"][-2:]
    say(f"place     {c.name}: canvas {cw_mm:.0f} x {ch_mm:.0f} mm, "
        f"{rep_p.get('n_regions', 1)} region(s), {rep_p.get('n_poses', 0):,} poses in {t_place:.2f} s")
    t0 = time.perf_counter()
    motion = plan_motion(placement, c, speed_scale=speed_scale, on_progress=on_motion)
    t_motion = time.perf_counter() - t0
    release_memory()
    say(f"motion    {len(motion.arms)} arm(s), {motion.total_min:.1f} min of drawing, planned in "
        f"{t_motion:.2f} s")
    longest = max((tr.duration for tr in motion.arms.values()), default=0.0)
    if longest > MAX_PLAN_S:
        raise ParameterError(f"the plan runs {longest / 3600:.1f} h on one arm, more than "
                             f"{MAX_PLAN_S / 3600:.0f} h; its trajectory files would hold hundreds of "
                             "millions of samples — raise --speed or draw fewer points")
    robots = {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in placement.arms}
    t0 = time.perf_counter()
    val = validate(motion, robots, cell=c)
    t_val = time.perf_counter() - t0
    release_memory()
    coll = val.collision or {}
    mins = ", ".join(f"{k} {v['min_mm']:.0f} mm" for k, v in (coll.get("classes") or {}).items() if v)
    say(f"validate  ok: limits, path, contact; collision margin {coll.get('margin_mm', 0):g} mm kept "
        f"(closest: {mins}) ({t_val:.2f} s)")
    sim = None
    t_sim = 0.0
    if simulate:
        from tspbot.sim import simulate as run_sim

        t0 = time.perf_counter()
        # at the preview's resolution: 150 dpi, less for a mural (a 3.6 m wall at 150 dpi is 50 MP)
        sim = run_sim(motion, c, drawing, placement=placement, reference_rgb=_canvas_reference(drawing),
                      dpi=preview_dpi(drawing.size_mm))
        t_sim = time.perf_counter() - t0
        release_memory()
        dev = sim.stats.get("deviation", {})
        say(f"simulate  max deviation {dev.get('max_deviation_mm', float('nan')):.3f} mm, "
            f"coverage {100 * dev.get('coverage', float('nan')):.2f} % ({t_sim:.2f} s)")
        # The replay is the last gate: a plan whose pens would not draw the whole drawing is refused.
        if dev.get("coverage", 1.0) < MIN_COVERAGE:
            raise ValidationError(
                f"the simulated robots draw only {100 * dev['coverage']:.1f} % of the drawing "
                f"(a planned point is up to {dev.get('max_missing_mm', float('nan')):.1f} mm from any ink); "
                "nothing was exported — try --mode shared or a smaller canvas")
    layers = []
    for layer in drawing.layers:
        layers.append({"pen": layer.pen.name, "color": layer.pen.color,
                       "drawing_min": round(float(motion.drawing_min.get(layer.pen.name, 0.0)), 3)})
    report = {
        "cell": c.name,
        "speed_scale": speed_scale,
        "mode": mode,
        "placement": rep_p,
        "canvas_mm": rep_p["canvas_mm"],
        "regions": rep_p.get("regions"),
        "regions_count": rep_p.get("n_regions", 1),
        "reachable_area_m2": rep_p.get("reachable_area_m2"),
        "layers": layers,
        "order": [list(o) for o in motion.order],
        "motion": dict(motion.stats),
        "validation": {"ok": bool(val.ok), "arms": val.arms, "tolerances": val.tolerances,
                       "collision": val.collision},
        "simulation": sim.stats if sim is not None else None,
        "totals": {
            "drawing_min": round(float(motion.total_min), 3),
            "layers_min": round(float(sum(motion.drawing_min.values())), 3),
            "other_min": round(float(motion.other_min), 3),
            "place_s": round(t_place, 4),
            "motion_s": round(t_motion, 4),
            "validate_s": round(t_val, 4),
            "simulate_s": round(t_sim, 4),
        },
    }
    return PlanResult(drawing, c, placement, motion, val, sim, report, reach)


def _resumed(drawing: Drawing, start: str) -> tuple[Drawing, Any]:
    """What is left of ``drawing`` from ``start`` (a stroke, a share, or a run checkpoint) on, and
    the canvas to draw it on (a checkpoint's plan's; None: as asked)."""
    from tspbot.path.resume import parse_from, position_at_length, position_at_stroke, total_length
    from tspbot.path.split import drawing_from

    if str(start).lower().endswith(".json"):
        from tspbot.cell import Rect
        from tspbot.export.checkpoint import remaining_drawing

        if not Path(start).is_file():
            raise InputError(f"--from {start}: no such run checkpoint (tspbot run writes "
                             "run-checkpoint.json into the plan folder it runs)")
        rest, (x, y, w, h) = remaining_drawing(start, drawing)
        if not any(layer.strokes for layer in rest.layers):
            raise ParameterError(f"--from {start}: that run drew everything; nothing is left to draw")
        return rest, Rect(x, y, w, h)
    fs = parse_from(start)
    if fs.kind == "stroke":
        pos = position_at_stroke(drawing, int(fs.value))
    elif fs.kind == "share":
        pos = position_at_length(drawing, fs.value * total_length(drawing))
    else:
        raise ParameterError(f"--from {start}: a robot plan resumes from a stroke (--from 120) or a "
                             "share of the pen-down length (--from 40%); times and G-code lines "
                             "are for plotter exports")
    rest = drawing_from(drawing, pos)
    if not any(layer.strokes for layer in rest.layers):
        raise ParameterError(f"--from {start} is at the end of the drawing: nothing is left to draw")
    return rest, None


def write_plan_outputs(res: PlanResult, tmp: Path, out: Path, *, formats: tuple[str, ...] = ("csv",),
                       bag_storage: str = "mcap", animate: bool = True) -> dict[str, Path]:
    """Write a plan's files (all but ``report.json`` and ``report.html``) into ``tmp``, the staging
    folder of the plan folder ``out``; returns their paths in ``out`` by kind (see :func:`plan`).

    The exporters share each arm's resampled stream (:func:`tspbot.export._traj.shared_streams`)
    and ``drawn.npz`` and the viewer reuse the replay's pen tips (``res.sim.replay.tips``, emptied
    once they are used): the files are those each writer makes on its own, computed once. The
    simulated image (``res.sim.image``) is written to ``sim.png`` first and then emptied too: on a
    mural it is as large as a stream, and the writers after it need their memory.
    """
    from tspbot.cell import reachability_map
    from tspbot.export._traj import drop_shared, shared_streams
    from tspbot.export.checkpoint import INDEX_NAME, drawn_index, write_drawn_index
    from tspbot.export.rosbag import write_goals, write_rosbag
    from tspbot.export.trajectories import write_trajectories
    from tspbot.export.urscript import write_urscript

    drawing = res.drawing
    paths: dict[str, Path] = {}
    if res.sim is not None:
        from tspbot.sim.figures import save_figure, sim_figure

        save_figure(sim_figure(res.sim, drawing, placement=res.placement), tmp / "sim.png", dpi=200)
        paths["sim"] = out / "sim.png"
        res.sim.image = np.zeros((0, 0, 3), np.uint8)
        release_memory()
    # then what reads the replay's pen tips (then dropped: they are as large as a stream), then the
    # streams, shared by their four writers
    tips = res.sim.replay.tips if res.sim is not None else None
    # what each arm draws when, so that a run that stops can resume where it stopped
    write_drawn_index(tmp / INDEX_NAME, drawn_index(res.motion, res.cell, res.placement, drawing,
                                                    tips=tips))
    if animate:
        from tspbot.sim import write_animation
        from tspbot.sim.report_html import run_name

        write_animation(tmp / "animation.html", res.motion, res.cell, drawing,
                        placement=res.placement, title=f"{run_name(out)}: 3D cell viewer", tips=tips)
    if res.sim is not None:
        res.sim.replay.tips = {}
    del tips
    release_memory()
    with shared_streams():
        # the URScript servo stream is rounded its own way from the resampled track, the other
        # three writers share the rounded stream: once both exist, the resampled one can go
        programs = write_urscript(res.motion, tmp / "programs", skip_unsplittable=True)
        write_trajectories(res.motion, tmp / "trajectories", formats=formats)
        drop_shared("prepare")
        paths["trajectories"] = out / "trajectories"
        if programs:
            paths["programs"] = out / "programs"
        write_rosbag(res.motion, tmp / "rosbag2_plan", storage=bag_storage)
        paths["rosbag"] = out / "rosbag2_plan"
        write_goals(res.motion, tmp / "ros2_goals")
        paths["ros2_goals"] = out / "ros2_goals"
    release_memory()
    try:
        from tspbot.sim.figures import write_plan_figures

        reach = res.reach if res.reach is not None else reachability_map(res.cell)
        for name in write_plan_figures(tmp, res.motion, res.cell, drawing=drawing,
                                       placement=res.placement, reach=reach):
            paths[name] = out / f"{name}.png"  # reach, timeline, joints
    except OSError:
        raise
    except Exception as exc:  # a picture, not a reason to lose the plan
        res.report["reach_image_error"] = f"{type(exc).__name__}: {exc}"
    if animate:
        paths["animation"] = out / "animation.html"
    release_memory()
    return paths


def plan(
    drawing_dir: str | Path,
    cell: Any,
    out_dir: str | Path,
    *,
    speed_scale: float = 0.2,
    mode: str = "shared",
    canvas: tuple[float, float] | str | None = "drawing",
    animate: bool = True,
    formats: tuple[str, ...] = ("csv",),
    progress: Progress | None = None,
    force: bool = False,
    bag_storage: str = "mcap",
    max_run_mm: float | None = None,
    start: str | None = None,
    pen_length_m: float | None = None,
    on_motion: Callable[[float], None] | None = None,
) -> dict[str, Path]:
    """Plan ``drawing_dir`` (the output of ``tspbot art``) in ``cell`` and write the plan directory.

    ``start`` resumes part-way (``tspbot plan --from``): a stroke index or a share of the pen-down
    length (:func:`tspbot.path.resume.parse_from`); only what is left is planned, each arm starting
    from its home pose with the pen up, so the approach to the first stroke is planned and checked
    like every other.

    Writes ``trajectories/<arm>.csv`` (uniform samples, 8 ms UR / 5 ms iiwa; columns ``t``, the
    joints, ``pen_down``, ``pen_name``) with its ``<arm>.csv-metadata.json`` (units, limits, events,
    sync points), or ``<arm>.csv.gz`` / ``<arm>.parquet`` and ``<arm>.json`` as ``formats`` asks
    (:func:`tspbot.export.write_trajectories`); ``programs/<arm>_pNNN.script`` (UR arms, split
    under the controller's program size, with ``RUN.txt``); ``rosbag2_plan/`` (ROS 2 bag, MCAP, the
    controllers' ``JointTrajectory`` topics) and ``ros2_goals/<arm>.json`` (``FollowJointTrajectory``
    goals); ``sim.png``, ``reach.png``, ``animation.html``, ``report.json`` (the art report merged
    with the plan's) and ``report.html``. Every exported stream is checked against the plan's
    limits after resampling and rounding. The directory appears
    only when everything is written: a plan that fails validation leaves nothing behind. The folder
    must be new, empty or an earlier plan's (``force``: write beside foreign files, never touching
    them), and not the art folder itself.
    """
    import json

    from tspbot.sim import write_report_html

    say = progress or (lambda _msg: None)
    if bag_storage not in ("mcap", "sqlite3"):
        raise ParameterError(f"bag storage must be mcap or sqlite3, got {bag_storage!r}")
    drawing = Drawing.load(drawing_dir)
    if start is not None:
        drawing, resume_canvas = _resumed(drawing, start)
        if resume_canvas is not None:
            canvas = resume_canvas
    # Refuse a folder we may not write before minutes of planning, not after.
    fsutil.claim_output(out_dir, "plan", force=force, protect=(drawing_dir,), legacy=PLAN_OUTPUTS)
    art_report: dict[str, Any] = {}
    rp = Path(drawing_dir) / "report.json"
    if rp.is_file():
        try:
            art_report = json.loads(rp.read_text(encoding="utf-8"))
        except ValueError:
            art_report = {}
    res = plan_drawing(drawing, cell, speed_scale=speed_scale, mode=mode, canvas=canvas,
                       progress=progress, max_run_mm=max_run_mm, pen_length_m=pen_length_m,
                       on_motion=on_motion)
    out = Path(out_dir)
    paths: dict[str, Path] = {}
    with fsutil.output_dir(out, "plan", force=force, protect=(drawing_dir,), legacy=PLAN_OUTPUTS) as tmp:
        t0 = time.perf_counter()
        paths.update(write_plan_outputs(res, tmp, out, formats=formats, bag_storage=bag_storage,
                                        animate=animate))
        res.report["totals"]["write_s"] = round(time.perf_counter() - t0, 4)
        merged = dict(art_report)
        merged.setdefault("layers", [])
        by_pen = {la["pen"]: la for la in res.report["layers"]}
        for la in merged["layers"]:
            if la.get("pen") in by_pen:
                la["drawing_min"] = by_pen[la["pen"]]["drawing_min"]
        merged.setdefault("totals", {})["drawing_min"] = res.report["totals"]["drawing_min"]
        rect = res.report["canvas_mm"]
        merged["canvas_mm"] = [float(rect[-2]), float(rect[-1])]  # the physical canvas, w x h
        merged["canvas_rect_mm"] = [float(v) for v in rect]  # where it lies on the cell's canvas plane
        merged["plan"] = res.report
        merged["plan"].setdefault("totals", {})["peak_rss_mb"] = peak_rss_mb()
        for key in ("cell", "regions", "reachable_area_m2"):
            merged[key] = res.report[key]
        fsutil.write_json(tmp / "report.json", merged)
        paths["report"] = out / "report.json"
        write_report_html(tmp / "report.html", run_dir=tmp, also=[Path(drawing_dir)])
        paths["report_html"] = out / "report.html"
    say(f"wrote     {out}")
    return paths
