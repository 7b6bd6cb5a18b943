"""The whole art pipeline, image -> :class:`~tspbot.drawing.Drawing`, with a stage cache.

``art`` runs colour separation, stippling, the TSP tour and path optimisation for every pen and returns
the drawing with its report (the paper's Table I fields and more). ``write_art`` puts the outputs of
``tspbot art`` into a directory. Only this module, ``export/`` and the CLI touch the filesystem.
"""

from __future__ import annotations

import hashlib
import io
import os
import zipfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import __version__, fsutil
from tspbot.drawing import Drawing, Layer, Stroke
from tspbot.errors import ParameterError, ValidationError

__all__ = ["ArtOptions", "ArtResult", "art", "write_art", "fit_image_to_canvas", "StageCache",
           "PlanResult", "plan_drawing", "plan"]

Progress = Callable[[str], None]

#: Share of the planned drawing that the simulated pens must ink for a plan to be exported.
MIN_COVERAGE = 0.995


@dataclass
class ArtOptions:
    """Parameters of the art pipeline.

    Attributes
    ----------
    palette : str
        ``"cmyk"``, ``"kmeans:K"``, a preset name or the path of a palette TOML file.
    points : int
        Total number of stipples, shared between pens in proportion to their ink.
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
    """

    palette: str = "cmyk"
    points: int = 20_000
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

    def check(self) -> None:
        """Raise :class:`ParameterError` for impossible values."""
        if not isinstance(self.points, (int, np.integer)) or self.points <= 0:
            raise ParameterError(f"--points must be a positive whole number, got {self.points!r}")
        if self.points > 5_000_000:
            raise ParameterError(f"--points {self.points} is more than 5,000,000; no pen drawing "
                                 "needs that many — use fewer points")
        if self.stippler not in ("lbg", "wvs"):
            raise ParameterError(f"unknown stippler {self.stippler!r}; use lbg or wvs")
        if self.tsp_time is not None and not (self.tsp_time > 0 and np.isfinite(self.tsp_time)):
            raise ParameterError(f"--tsp-time must be a positive number of seconds, got {self.tsp_time}")
        if not (self.tsp_kicks_per_point >= 0 and np.isfinite(self.tsp_kicks_per_point)):
            raise ParameterError("tsp_kicks_per_point must be a non-negative number")
        if not (self.d_eps >= 0 and np.isfinite(self.d_eps)):
            raise ParameterError(f"d_eps must be a non-negative number of mm, got {self.d_eps}")
        if not (self.kappa_eps > 0 and np.isfinite(self.kappa_eps)):
            raise ParameterError(f"kappa_eps must be a positive curvature in 1/mm, got {self.kappa_eps}")
        if self.canvas_mm is not None:
            w, h = self.canvas_mm
            if not (w > 0 and h > 0 and np.isfinite(w) and np.isfinite(h)):
                raise ParameterError(f"canvas must be positive in both directions, got {w} x {h} mm")
        if self.max_work_pixels < 1:
            raise ParameterError("max_work_pixels must be at least 1")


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


class StageCache:
    """Finished stage outputs stored as ``.npz`` files keyed by a hash of their inputs and parameters.

    Rerunning an interrupted job resumes from the last finished stage instead of starting over.
    """

    def __init__(self, directory: Path | None):
        self.directory = directory

    @staticmethod
    def key(*parts: Any) -> str:
        h = hashlib.sha256()
        for p in parts:
            if isinstance(p, np.ndarray):
                h.update(str(p.shape).encode())
                h.update(str(p.dtype).encode())
                h.update(np.ascontiguousarray(p).tobytes())
            else:
                h.update(repr(p).encode())
            h.update(b"\x00")
        return h.hexdigest()[:24]

    def get(self, stage: str, key: str) -> dict[str, np.ndarray] | None:
        if self.directory is None:
            return None
        path = self.directory / f"{stage}-{key}.npz"
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
            return None  # a damaged cache entry is recomputed

    def put(self, stage: str, key: str, **arrays: np.ndarray) -> None:
        if self.directory is None:
            return
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        fsutil.write_bytes(self.directory / f"{stage}-{key}.npz", buf.getvalue())


def _work_image(rgb: np.ndarray, max_pixels: int) -> np.ndarray:
    h, w = rgb.shape[:2]
    if h * w <= max_pixels:
        return rgb
    from skimage.transform import resize

    f = (max_pixels / (h * w)) ** 0.5
    shape = (max(1, int(h * f)), max(1, int(w * f)))
    return np.clip(resize(rgb, shape, order=1, anti_aliasing=True), 0.0, 1.0)


def _await_tour_kernels() -> None:
    """If a prewarm child is still compiling the tour kernels, compile the path's meanwhile, then wait."""
    from tspbot import _jit

    pw = _jit.active()
    if pw is not None and pw.pending("tour"):
        _jit.warm_path()
        pw.wait("tour")


def art(
    image: str | Path | np.ndarray,
    options: ArtOptions | None = None,
    *,
    cache_dir: str | Path | None = None,
    progress: Progress | None = None,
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

    Returns
    -------
    ArtResult
    """
    from tspbot.colour import allocate_points, separate
    from tspbot.imageio import load_image
    from tspbot.path import optimize_path
    from tspbot.stipple import stipple
    from tspbot.tour import solve_tour

    opts = options or ArtOptions()
    opts.check()
    say = progress or (lambda _msg: None)
    cache = StageCache(Path(cache_dir) if cache_dir is not None else None)
    t_all = time.perf_counter()

    t0 = time.perf_counter()
    rgb = load_image(image, allow_huge=opts.allow_huge)
    work = _work_image(rgb, opts.max_work_pixels)
    img_key = StageCache.key(work)
    sep = separate(work, opts.palette, rng=opts.seed)
    counts = allocate_points(sep, int(opts.points))
    t_colour = time.perf_counter() - t0
    say(f"colour    {sep.mode}: {len(sep.pens)} pen(s) "
        f"[{', '.join(p.name for p in sep.pens)}] in {t_colour:.2f} s")
    for d in getattr(sep, "dropped", []) or []:
        say(f"          pen {d.get('pen')!r} left out: {d.get('reason')}")

    canvas, scale, off = fit_image_to_canvas(work.shape[:2], opts.canvas_mm)
    n_total = max(1, int(sum(counts)))
    tsp_total = opts.tsp_time

    layers: list[Layer] = []
    layer_reports: list[dict[str, Any]] = []
    stipples_px: list[np.ndarray] = []
    tours_mm: list[np.ndarray] = []
    ss = np.random.SeedSequence(opts.seed)
    child_seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(max(1, len(sep.pens)))]
    # Stipple every channel first, in parallel threads (the kernels release the GIL), from the cache
    # where a previous run finished them.
    skeys = [StageCache.key(img_key, opts.palette, k, int(c), opts.stippler, child_seeds[k])
             for k, c in enumerate(counts)]
    stippled: dict[int, tuple[np.ndarray, float, bool]] = {}
    todo = []
    for k, c in enumerate(counts):
        if c <= 0:
            continue
        hit = cache.get("stipple", skeys[k])
        if hit is not None and {"points", "seconds"} <= hit.keys():
            stippled[k] = (hit["points"], float(hit["seconds"]), True)
        else:
            todo.append(k)

    def _run_stipple(k: int) -> tuple[int, np.ndarray, float]:
        t = time.perf_counter()
        res = stipple(sep.channels[k], int(counts[k]), method=opts.stippler, rng=child_seeds[k])
        return k, res.points, time.perf_counter() - t

    t_stipple_wall = time.perf_counter()
    if todo:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=min(len(todo), os.cpu_count() or 1)) as pool:
            for k, pts, secs in pool.map(_run_stipple, todo):
                cache.put("stipple", skeys[k], points=pts, seconds=np.float64(secs))
                stippled[k] = (pts, secs, False)
    t_stipple_wall = time.perf_counter() - t_stipple_wall

    for k, (pen, count) in enumerate(zip(sep.pens, counts)):
        rep: dict[str, Any] = {"pen": pen.name, "color": pen.color, "width_mm": pen.width_mm,
                               "points_requested": int(count)}
        if count <= 0:
            rep.update(points=0, stipple_s=0.0, tsp_s=0.0, tour_length_mm=0.0,
                       points_after_simplify=0)
            layer_reports.append(rep)
            continue
        skey = skeys[k]
        pts_px, stipple_s, cached = stippled[k]
        stipples_px.append(pts_px)
        say(f"stipple   {pen.name}: {len(pts_px):,} points in {stipple_s:.2f} s"
            + (" (cached)" if cached else ""))
        if len(pts_px) == 0:
            rep.update(points=0, stipple_s=stipple_s, tsp_s=0.0, tour_length_mm=0.0,
                       points_after_simplify=0)
            layer_reports.append(rep)
            continue

        pts_mm = pts_px * scale + np.asarray(off)
        if tsp_total is not None:
            budget: float | None = tsp_total * len(pts_px) / n_total
            kicks = None
        else:
            budget, kicks = None, int(round(opts.tsp_kicks_per_point * len(pts_px)))
        tkey = StageCache.key(skey, budget, kicks, opts.closed, child_seeds[k])
        t0 = time.perf_counter()
        hit = cache.get("tour", tkey)
        if hit is not None and {"order", "seconds"} <= hit.keys() and len(hit["order"]) == len(pts_mm):
            order = hit["order"]
            tsp_s = float(hit["seconds"])
        else:
            _await_tour_kernels()
            tour = solve_tour(pts_mm, time_limit=budget, max_kicks=kicks, seed=child_seeds[k],
                              closed=opts.closed)
            order = tour.order
            tsp_s = time.perf_counter() - t0
            cache.put("tour", tkey, order=order, seconds=np.float64(tsp_s))
        tour_pts = pts_mm[order]
        tours_mm.append(tour_pts)
        seg = np.diff(np.vstack([tour_pts, tour_pts[:1]]) if opts.closed else tour_pts, axis=0)
        tour_len = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
        say(f"tour      {pen.name}: {tour_len / 1000:.2f} m in {tsp_s:.2f} s"
            + (" (cached)" if hit is not None else ""))

        t0 = time.perf_counter()
        path = optimize_path(tour_pts, d_eps=opts.d_eps, kappa_eps=opts.kappa_eps, closed=opts.closed)
        path_s = time.perf_counter() - t0
        stroke = Stroke(path.points, path.beziers, closed=opts.closed)
        layers.append(Layer(pen, [stroke]))
        pstats = dict(path.stats)
        say(f"path      {pen.name}: {len(pts_px):,} -> {len(path.points):,} points, "
            f"max curvature {pstats.get('max_curvature_per_mm', float('nan')):.2f}/mm "
            f"in {path_s:.2f} s")
        rep.update(
            points=int(len(pts_px)),
            stipple_s=round(stipple_s, 4),
            tsp_s=round(tsp_s, 4),
            tour_length_mm=round(tour_len, 3),
            points_after_simplify=int(len(path.points)),
            path_s=round(path_s, 4),
            path=pstats,
        )
        layer_reports.append(rep)

    drawing = Drawing(canvas[0], canvas[1], layers, metadata={
        "source": str(image) if not isinstance(image, np.ndarray) else "<array>",
        "tspbot_version": __version__,
        "image_px": [int(work.shape[1]), int(work.shape[0])],
        "mm_per_px": scale,
        "offset_mm": list(off),
    })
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
    }
    return ArtResult(drawing, report, work, sep, stipples_px, tours_mm, scale, off)


ART_OUTPUTS = ("drawing.json", "drawing.npz", "art.svg", "preview.png", "input.png", "channels.png",
               "stipples.png", "tours.png", "palette.toml", "report.html", "report.json")


def write_art(result: ArtResult, out_dir: str | Path, *, progress: Progress | None = None) -> dict[str, Path]:
    """Write ``art.svg``, ``preview.png``, ``drawing.json``/``.npz``, ``report.json``, ``report.html``
    and the stage pictures (and ``palette.toml`` for a clustered palette) into ``out_dir``.

    Everything is built in a hidden staging folder first and moved in at the end, ``report.json``
    last: an interrupted or failed write leaves the previous outputs (or none) and never a mixture.
    Returns the paths by name.
    """
    from tspbot.colour import color_fidelity, reconstruct
    from tspbot.export.svg import write_svg
    from tspbot.sim.render import render_drawing, write_png

    say = progress or (lambda _msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    report = result.report
    names: dict[str, str] = {"drawing": "drawing.json", "svg": "art.svg", "preview": "preview.png",
                             "report": "report.json"}
    with fsutil.atomic_dir(out / ".staging") as tmp:
        result.drawing.save(tmp)
        write_svg(result.drawing, tmp / "art.svg")
        preview = render_drawing(result.drawing)
        write_png(preview, tmp / "preview.png")
        try:
            from tspbot.sim.stages import write_stage_images

            write_stage_images(tmp, image=result.image, separation=result.separation,
                               stipples_px=result.stipples_px, tours_mm=result.tours_mm,
                               drawing=result.drawing)
        except Exception as exc:  # pictures for the report; never a reason to lose the drawing
            report.setdefault("warnings", []).append(f"stage images: {type(exc).__name__}: {exc}")
        if getattr(result.separation, "palette_toml", None):
            fsutil.write_text(tmp / "palette.toml", result.separation.palette_toml)
            names["palette"] = "palette.toml"

        # Colour fidelity: of the separation itself (ink model), and of the rendered drawing.
        try:
            n = max(1, report["totals"]["points"])
            h, w = result.image.shape[:2]
            spacing_px = float(np.sqrt(h * w / n))
            recon = reconstruct(result.separation.pens, result.separation.channels,
                                paper=getattr(result.separation, "paper", "#ffffff"))
            fid: dict[str, Any] = {"separation": color_fidelity(result.image, recon, sigma_px=spacing_px)}
            fid["spacing_px"] = spacing_px
            fid["drawing"] = _drawing_fidelity(result, preview, spacing_px)
            fid["delta_e_mean"] = fid["drawing"]["delta_e_mean"]
            fid["delta_e_p95"] = fid["drawing"]["delta_e_p95"]
            report["color_fidelity"] = fid
        except Exception as exc:  # fidelity is a measurement; it must not lose the drawing
            report["color_fidelity"] = {"error": f"{type(exc).__name__}: {exc}"}
        report["totals"]["write_s"] = round(time.perf_counter() - t0, 4)
        fsutil.write_json(tmp / "report.json", report)
        try:
            from tspbot.sim import write_report_html

            write_report_html(tmp / "report.html", run_dir=tmp)
            names["report_html"] = "report.html"
        except Exception as exc:  # the page is a view of files already written
            say(f"warning   report.html not written: {type(exc).__name__}: {exc}")
        # Commit: stale outputs of an earlier run go first, report.json (the completeness mark) last.
        (out / "report.json").unlink(missing_ok=True)
        for name in ART_OUTPUTS:
            if not (tmp / name).exists():
                (out / name).unlink(missing_ok=True)
        for name in sorted(os.listdir(tmp), key=lambda n: n == "report.json"):
            os.replace(tmp / name, out / name)
    say(f"wrote     {out}")
    return {k: out / v for k, v in names.items()}


def _drawing_fidelity(result: ArtResult, preview: np.ndarray, spacing_px: float) -> dict[str, float]:
    """ΔE of the rendered drawing against the input, on the image's own pixel grid."""
    from PIL import Image

    from tspbot.colour import color_fidelity

    d = result.drawing
    h, w = result.image.shape[:2]
    ph, pw = preview.shape[:2]
    # Crop the image area out of the canvas render, then resample to the work image size.
    sx, sy = pw / d.width_mm, ph / d.height_mm
    x0, y0 = result.offset_mm
    c0, r0 = int(round(x0 * sx)), int(round(y0 * sy))
    c1 = int(round((x0 + w * result.scale_mm_per_px) * sx))
    r1 = int(round((y0 + h * result.scale_mm_per_px) * sy))
    crop = preview[max(0, r0):max(r0 + 1, r1), max(0, c0):max(c0 + 1, c1)]
    # Box filter: the mean ink over each image pixel (and fast at any size ratio).
    small = Image.fromarray(np.ascontiguousarray(crop)).resize((w, h), Image.Resampling.BOX)
    return color_fidelity(result.image, np.asarray(small, dtype=np.float64) / 255.0, sigma_px=spacing_px)


# --- robot half ----------------------------------------------------------------------------------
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
    cw, ch = int(round(drawing.width_mm * ppm)), int(round(drawing.height_mm * ppm))
    canvas = np.ones((max(1, ch), max(1, cw), 3))
    img = resize(img, (int(h_px), int(w_px)), order=1, anti_aliasing=True)
    r0, c0 = int(round(oy * ppm)), int(round(ox * ppm))
    r1, c1 = min(ch, r0 + img.shape[0]), min(cw, c0 + img.shape[1])
    canvas[r0:r1, c0:c1] = img[: r1 - r0, : c1 - c0]
    return canvas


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
    canvas : "drawing", "max" or (w, h) mm
        Physical canvas size: the drawing's own size (default), the largest canvas of the drawing's
        aspect that the cell reaches (``"max"``; mobile cells: the drawing's size), or a given size.
    step_mm : float
        Pose spacing along the strokes on the canvas (mm).
    simulate : bool
        Replay the trajectories through FK and render what the pen draws.

    Raises
    ------
    ReachabilityError, IKError, ValidationError
        Nothing is returned for a plan that is not safe to run.
    """
    from tspbot import robot as robot_mod
    from tspbot.cell import Cell, load_cell, place
    from tspbot.motion import plan_motion, validate

    say = progress or (lambda _msg: None)
    if not (0 < speed_scale <= 1):
        raise ParameterError(f"speed scale must be in (0, 1], got {speed_scale}")
    c = cell if isinstance(cell, Cell) else load_cell(cell)
    from tspbot import _jit

    _jit.wait("plan")  # a prewarm child compiling the robot half's kernels: load them, not twice
    t0 = time.perf_counter()
    if canvas == "drawing":
        size: tuple[float, float] | None = drawing.size_mm
    elif canvas == "max" or canvas is None:
        size = None
    elif isinstance(canvas, str):
        raise ParameterError(f"canvas must be 'drawing', 'max' or a size in mm, got {canvas!r}")
    else:
        size = (float(canvas[0]), float(canvas[1]))
    placement = place(drawing, c, canvas=size, mode=mode, step_mm=step_mm)
    t_place = time.perf_counter() - t0
    rep_p = placement.report
    cw_mm, ch_mm = rep_p["canvas_mm"][-2:]
    say(f"place     {c.name}: canvas {cw_mm:.0f} x {ch_mm:.0f} mm, "
        f"{rep_p.get('n_regions', 1)} region(s), {rep_p.get('n_poses', 0):,} poses in {t_place:.2f} s")
    t0 = time.perf_counter()
    motion = plan_motion(placement, c, speed_scale=speed_scale)
    t_motion = time.perf_counter() - t0
    say(f"motion    {len(motion.arms)} arm(s), {motion.total_min:.1f} min of drawing, planned in "
        f"{t_motion:.2f} s")
    robots = {a.name: robot_mod.load(a.model, tcp=a.tcp_m) for a in placement.arms}
    t0 = time.perf_counter()
    val = validate(motion, robots, cell=c)
    t_val = time.perf_counter() - t0
    coll = val.collision or {}
    mins = ", ".join(f"{k} {v['min_mm']:.0f} mm" for k, v in (coll.get("classes") or {}).items() if v)
    say(f"validate  ok: limits, path, contact; collision margin {coll.get('margin_mm', 0):g} mm kept "
        f"(closest: {mins}) ({t_val:.2f} s)")
    sim = None
    t_sim = 0.0
    if simulate:
        from tspbot.sim import simulate as run_sim

        t0 = time.perf_counter()
        sim = run_sim(motion, c, drawing, placement=placement, reference_rgb=_canvas_reference(drawing))
        t_sim = time.perf_counter() - t0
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
    return PlanResult(drawing, c, placement, motion, val, sim, report)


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
) -> dict[str, Path]:
    """Plan ``drawing_dir`` (the output of ``tspbot art``) in ``cell`` and write the plan directory.

    Writes ``trajectories/<arm>.csv`` (and ``.json`` when ``formats`` asks), ``programs/<arm>.script`` (UR arms),
    ``trajectories.bag/`` (ROS 2 ``JointTrajectory``), ``sim.png``, ``reach.png``, ``animation.html``,
    ``report.json`` (the art report merged with the plan's) and ``report.html``. The directory appears
    only when everything is written: a plan that fails validation leaves nothing behind.
    """
    import json

    from tspbot.cell import reachability_map
    from tspbot.export.rosbag import write_rosbag
    from tspbot.export.trajectories import write_trajectories
    from tspbot.export.urscript import write_urscript
    from tspbot.sim import write_png, write_report_html

    say = progress or (lambda _msg: None)
    drawing = Drawing.load(drawing_dir)
    art_report: dict[str, Any] = {}
    rp = Path(drawing_dir) / "report.json"
    if rp.is_file():
        try:
            art_report = json.loads(rp.read_text(encoding="utf-8"))
        except ValueError:
            art_report = {}
    res = plan_drawing(drawing, cell, speed_scale=speed_scale, mode=mode, canvas=canvas,
                       progress=progress)
    out = Path(out_dir)
    paths: dict[str, Path] = {}
    with fsutil.atomic_dir(out) as tmp:
        write_trajectories(res.motion, tmp / "trajectories", formats=formats)
        paths["trajectories"] = out / "trajectories"
        if write_urscript(res.motion, tmp / "programs"):
            paths["programs"] = out / "programs"
        write_rosbag(res.motion, tmp / "trajectories.bag")
        paths["rosbag"] = out / "trajectories.bag"
        if res.sim is not None:
            write_png(res.sim.image, tmp / "sim.png")
            paths["sim"] = out / "sim.png"
        try:
            reach = reachability_map(res.cell)
            write_png(reach.to_image(rect=res.placement.canvas, scale=2), tmp / "reach.png")
            paths["reach"] = out / "reach.png"
        except Exception as exc:  # a picture, not a reason to lose the plan
            res.report["reach_image_error"] = f"{type(exc).__name__}: {exc}"
        if animate:
            from tspbot.sim import write_animation

            write_animation(tmp / "animation.html", res.motion, res.cell, drawing,
                            placement=res.placement)
            paths["animation"] = out / "animation.html"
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
        for key in ("cell", "regions", "reachable_area_m2"):
            merged[key] = res.report[key]
        fsutil.write_json(tmp / "report.json", merged)
        paths["report"] = out / "report.json"
        write_report_html(tmp / "report.html", run_dir=tmp, also=[Path(drawing_dir)])
        paths["report_html"] = out / "report.html"
    say(f"wrote     {out}")
    return paths
