"""The ``tspbot`` command line: parse options, call the library, print.

Every error the library raises as :class:`~tspbot.errors.TspBotError` is printed as one line with a
non-zero exit code; ``-v`` shows the traceback.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any

import click

from tspbot import __version__
from tspbot.errors import ParameterError, TspBotError, os_error_message
from tspbot.units import parse_length, parse_size

SAMPLE_IMAGE = "starry_night_576x448.jpg"
EXIT_USER_ERROR = 2
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130


# --- unit-aware option types -------------------------------------------------------------------
class SizeType(click.ParamType):
    """A canvas size such as ``315x250mm``, ``30x25cm`` or ``a4``, in mm."""

    name = "SIZE"

    def convert(self, value: Any, param: Any, ctx: Any) -> tuple[float, float]:
        if isinstance(value, tuple):
            return value
        try:
            return parse_size(value)
        except ParameterError as exc:
            self.fail(str(exc), param, ctx)


class LengthType(click.ParamType):
    """A length such as ``0.5mm`` or ``1in`` (bare numbers are mm), in mm."""

    name = "LENGTH"

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        if isinstance(value, float):
            return value
        try:
            return parse_length(value)
        except ParameterError as exc:
            self.fail(str(exc), param, ctx)


SIZE = SizeType()
LENGTH = LengthType()


class _Group(click.Group):
    """Turns library errors into one clear line instead of a traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except TspBotError as exc:
            if ctx.meta.get("tspbot.verbose"):
                raise
            click.echo(f"error: {exc}", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except KeyboardInterrupt:
            click.echo("interrupted: finished stages are cached; rerun the same command to resume",
                       err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except MemoryError:
            click.echo("error: out of memory: this job needs more memory than the machine has; use "
                       "fewer --points, a smaller canvas or a smaller image", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except OSError as exc:
            if ctx.meta.get("tspbot.verbose"):
                raise
            click.echo(f"error: {os_error_message(exc)}", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except OverflowError as exc:
            if ctx.meta.get("tspbot.verbose"):
                raise
            click.echo(f"error: a number is too large to compute with ({exc}); use values of an "
                       "ordinary size", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except (click.exceptions.Exit, click.ClickException, click.exceptions.Abort):
            raise
        except Exception as exc:
            if ctx.meta.get("tspbot.verbose"):
                raise
            click.echo(f"internal error: {type(exc).__name__}: {exc} "
                       "(rerun with -v for the traceback and report it)", err=True)
            ctx.exit(EXIT_INTERNAL)


@contextlib.contextmanager
def _progress(quiet: bool, *, art_points: int | None = None, estimate: bool | str = False):
    """A progress callback for the run inside the ``with``: a bar with the time remaining on a
    terminal, time-stamped lines elsewhere, None with --quiet."""
    if quiet:
        yield None
        return
    from tspbot.progress import TerminalProgress

    bar = TerminalProgress(points_hint=art_points, estimate=estimate)
    try:
        yield bar
    finally:
        bar.close()


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="tspbot")
@click.option("-v", "--verbose", is_flag=True, help="Show tracebacks on errors.")
@click.pass_context
def main(ctx: click.Context, verbose: bool) -> None:
    """TSP-Bot: multi-colour TSP pen art from any image, and robot motion that draws it.

    \b
    Typical use:
      tspbot demo                               the whole job on the bundled Starry Night
      tspbot art photo.jpg -o out/              image -> art.svg, preview.png, drawing.json
      tspbot plan out/ --cell dual-ur5e -o plan/   drawing -> robot trajectories + simulation
    """
    ctx.meta["tspbot.verbose"] = verbose


def _not_the_input(out: Path, src: Path) -> None:
    from tspbot.errors import OutputError

    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise OutputError(f"-o {out} is the input file; write the output to another file")


# --- art half ----------------------------------------------------------------------------------
def _art_options(palette, points, stippler, canvas, seed, tsp_time, d_eps, kappa_eps, open_path,
                 allow_huge):
    from tspbot.pipeline import ArtOptions

    # the tone options travel in the context (see _art_common), so the commands keep their signatures
    ctx = click.get_current_context(silent=True)
    tone = dict(ctx.meta.get("tspbot.art_tone", {})) if ctx is not None else {}
    return ArtOptions(palette=palette, points=points, stippler=stippler, canvas_mm=canvas, seed=seed,
                      tsp_time=tsp_time, d_eps=d_eps, kappa_eps=kappa_eps, closed=not open_path,
                      allow_huge=allow_huge, **tone)


def _art_common(f):
    def points_value(ctx, param, value):
        if value is None or str(value).strip().lower() == "auto":
            return "auto"
        try:
            return int(str(value).replace("_", "").replace(",", ""))
        except ValueError:
            raise click.BadParameter(f"{value!r} is neither a whole number nor auto; e.g. --points 80000 "
                                     "or --points auto") from None

    def tone_value(ctx, param, value):
        if value is not None:
            ctx.meta.setdefault("tspbot.art_tone", {})[param.name] = value

    def work_value(ctx, param, value):
        if value is not None:
            ctx.meta.setdefault("tspbot.art_tone", {})["max_work_pixels"] = max(1, round(value * 1e6))

    opts = [
        click.option("--palette", default="cmyk", show_default=True,
                     help="cmyk, kmeans:K, a preset name (see `tspbot palettes`) or a palette TOML."),
        click.option("--points", default="auto", show_default=True, callback=points_value,
                     help="Total stipples, or auto: as many as the pens' lines need for the darkest "
                          "tone (at most 400,000); with a number the darkest tones are lightened until "
                          "it suffices, and the report says the darkest tone it reaches."),
        click.option("--tone", type=click.Choice(["drawn", "legacy"]), default=None, expose_value=False,
                     callback=tone_value,
                     help="drawn [default]: line density chosen so the drawn coverage follows the "
                          "image; legacy: stipple density proportional to the separation (needs --points N)."),
        click.option("--gamma", type=float, default=None, expose_value=False, callback=tone_value,
                     help="Tone curve on darkness d -> d**gamma: below 1 darkens the mid-tones, above 1 "
                          "lightens them [default: 1]."),
        click.option("--contrast", type=float, default=None, expose_value=False, callback=tone_value,
                     help="Tone curve around mid-grey: d -> 0.5 + contrast (d - 0.5), after --gamma; "
                          "above 1 more contrast [default: 1]."),
        click.option("--white", type=float, default=None, expose_value=False, callback=tone_value,
                     help="Darkness below which the paper stays white (no pen) [default: 0.04]."),
        click.option("--workers", type=int, default=None, expose_value=False, callback=tone_value,
                     help="Tours solved at once, a pen per worker process [default: one per pen up "
                          "to the cores, from 60,000 points on 4 cores or more]; the tours do not change."),
        click.option("--scheduler", default=None, expose_value=False, callback=tone_value,
                     metavar="local|tcp://HOST:PORT",
                     help="Solve the tours on Dask: a local cluster of --workers processes, or the "
                          "cluster behind a scheduler address (pip install \"tspbot[dask]\")."),
        click.option("--work-mp", type=float, default=None, expose_value=False, callback=work_value,
                     help="Megapixels the image is stippled at, at most (larger inputs are downscaled "
                          "first) [default: 1.5]; raise it for murals, up to 50."),
        click.option("--stippler", type=click.Choice(["lbg", "wvs"]), default="lbg",
                     show_default=True, help="Weighted LBG (Deussen 2017) or weighted Voronoi (Secord 2002)."),
        click.option("--canvas", type=SIZE, default=None,
                     help="Canvas size, e.g. 315x250mm or a4 [default: 315 mm wide, image aspect]."),
        click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random choice."),
        click.option("--tsp-time", type=float, default=None,
                     help="TSP time budget in seconds over all pens [default: a fixed search effort, so the same seed gives the same tour on any machine]."),
        click.option("--d-eps", type=LENGTH, default=0.5, show_default=True,
                     help="RDP simplification tolerance on the canvas (mm)."),
        click.option("--kappa-eps", type=float, default=2.0, show_default=True,
                     help="Curvature bound of the Bézier spline, in 1/mm on the canvas."),
        click.option("--open-path", is_flag=True, help="Open tours (the closing edge becomes pen-up travel)."),
        click.option("--allow-huge", is_flag=True,
                     help="Accept images above the 50-megapixel guard (they are downscaled before stippling)."),
        click.option("--quiet", "-q", is_flag=True, help="No progress output."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def _force_option(f):
    return click.option(
        "--force", is_flag=True,
        help="Write into a folder that holds files tspbot did not write (they are never changed or "
             "deleted; a name clash is still refused).")(f)


@contextlib.contextmanager
def _prewarm(stages: tuple[str, ...], cell: str | None = None) -> Iterator[None]:
    """On a first run, compile later stages' kernels on the second core meanwhile (see tspbot._jit)."""
    from tspbot import _jit

    _jit.start(stages, cell=cell)
    try:
        yield
    finally:
        _jit.stop()


def _run_art(image, out_dir: Path, options, quiet: bool, force: bool = False,
             protect: tuple[Path, ...] = ()) -> dict[str, Path]:
    from tspbot import fsutil
    from tspbot.pipeline import ART_OUTPUTS, art, write_art

    options.check()
    # Refuse a folder we may not write (or the image's own file) before any work or cache.
    fsutil.claim_output(out_dir, "art", force=force, legacy=ART_OUTPUTS, outputs=ART_OUTPUTS,
                        protect_files=protect)
    hint = options.points if isinstance(options.points, int) else None
    with _progress(quiet, art_points=hint, estimate=True) as say:
        result = art(image, options, cache_dir=out_dir / ".cache", progress=say,
                     on_stage=None if say is None else say.on_stage)
        paths = write_art(result, out_dir, progress=say, force=force, protect_files=protect)
    t = result.report["totals"]
    if not quiet:
        click.echo(f"{t['points']:,} points, tours {t['tour_length_mm'] / 1000:.1f} m "
                   f"on {result.drawing.width_mm:.0f} x {result.drawing.height_mm:.0f} mm", err=True)
    return paths


@main.command()
@click.argument("image", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Output directory.")
@_art_common
@_force_option
def art(image, out_dir, palette, points, stippler, canvas, seed, tsp_time, d_eps, kappa_eps,
        open_path, allow_huge, quiet, force):
    """Turn IMAGE into multi-colour TSP art: art.svg, preview.png, drawing.json, report.json.

    OUT must be a new or empty folder, or one an earlier `tspbot art` wrote.
    """
    options = _art_options(palette, points, stippler, canvas, seed, tsp_time, d_eps, kappa_eps,
                           open_path, allow_huge)
    with _prewarm(("tour",)):
        paths = _run_art(image, out_dir, options, quiet, force=force, protect=(image,))
    for name in ("svg", "preview", "drawing", "report"):
        click.echo(f"{name:8s} {paths[name]}")


@main.command()
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("tspbot-demo"), show_default=True, help="Output directory.")
@click.option("--points", type=int, default=20_000, show_default=True, help="Total stipples.")
@click.option("--cell", default="dual-ur5e", show_default=True,
              help="Work cell for the robot half (preset name or CELL.toml); 'none' skips it.")
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
@_force_option
def demo(out_dir, points, cell, quiet, force):
    """The whole job on the bundled Starry Night with default settings."""
    from tspbot.pipeline import ArtOptions

    stages = ("tour",) if cell == "none" else ("tour", "plan")
    with _prewarm(stages, cell=None if cell == "none" else cell), \
            resources.as_file(resources.files("tspbot") / "data" / SAMPLE_IMAGE) as img:
        paths = _run_art(img, out_dir, ArtOptions(points=points), quiet, force=force)
        for name in ("svg", "preview", "drawing", "report"):
            click.echo(f"{name:8s} {paths[name]}")
        if cell != "none":
            _plan_cmd_impl(out_dir, cell, out_dir / "plan", speed=0.2, quiet=quiet, animate=True,
                           force=force)


@main.command()
@click.argument("image", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--points", type=int, required=True, help="Number of stipples.")
@click.option("--method", type=click.Choice(["lbg", "wvs"]), default="lbg", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("-o", "--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output CSV with columns x,y in image pixels (x right, y down, origin top-left).")
@click.option("--quiet", "-q", is_flag=True)
def stipple(image, points, method, seed, out, quiet):
    """Stipple the darkness (1 - luminance) of IMAGE into POINTS.csv."""
    import numpy as np

    from tspbot import fsutil
    from tspbot.imageio import darkness, load_image
    from tspbot.stipple import stipple as run_stipple

    if points <= 0:
        raise ParameterError(f"--points must be a positive whole number, got {points}")
    _not_the_input(out, image)
    t0 = time.perf_counter()
    res = run_stipple(darkness(load_image(image)), points, method=method, rng=seed)
    lines = ["x,y"] + [f"{x:.4f},{y:.4f}" for x, y in np.asarray(res.points)]
    fsutil.write_text(out, "\n".join(lines) + "\n")
    if not quiet:
        click.echo(f"{len(res.points):,} points in {time.perf_counter() - t0:.2f} s -> {out}", err=True)


@main.command()
@click.argument("instance", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--time", "time_limit", type=float, default=10.0, show_default=True,
              help="Time budget in seconds.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("-o", "--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Output TSPLIB .tour file.")
@click.option("--quiet", "-q", is_flag=True)
def tsp(instance, time_limit, seed, out, quiet):
    """Solve a TSPLIB INSTANCE (EUC_2D / CEIL_2D) and write its tour; prints the TSPLIB length."""
    from tspbot.tour import solve_tour, tsplib

    if not (time_limit > 0):
        raise ParameterError(f"--time must be a positive number of seconds, got {time_limit}")
    _not_the_input(out, instance)
    inst = tsplib.read_tsplib(instance)
    t0 = time.perf_counter()
    res = solve_tour(inst.coords, time_limit=time_limit, seed=seed, closed=True)
    length = tsplib.tour_length(inst.coords, res.order, inst.edge_weight_type)
    tsplib.write_tour(out, res.order, name=inst.name,
                      comment=f"tspbot {__version__}, length {length}, seed {seed}")
    if not quiet:
        click.echo(f"{inst.name}: n={len(inst.coords):,} in {time.perf_counter() - t0:.1f} s, "
                   f"crossings {res.crossings} -> {out}", err=True)
    click.echo(str(length))


# --- robot half --------------------------------------------------------------------------------
def _plan_cmd_impl(drawing_dir: Path, cell: str, out_dir: Path, *, speed: float, quiet: bool,
                   animate: bool, mode: str = "shared", json_too: bool = False,
                   canvas: Any = "drawing", force: bool = False, bag_storage: str = "mcap",
                   max_run: float | None = None, start: str | None = None,
                   pen_length: float | None = None, csv_format: str = "csv") -> None:
    from tspbot.pipeline import plan as run_plan

    with _progress(quiet, estimate="plan") as say:
        paths = run_plan(drawing_dir, cell, out_dir, speed_scale=speed, animate=animate, mode=mode,
                         canvas=canvas, force=force, bag_storage=bag_storage, max_run_mm=max_run,
                         formats=(csv_format, "json") if json_too else (csv_format,), progress=say,
                         start=start, pen_length_m=None if pen_length is None else pen_length / 1000.0,
                         on_motion=None if say is None else say.on_fraction)
    for name, p in paths.items():
        click.echo(f"{name:12s} {p}")


@main.command()
@click.argument("drawing_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--cell", default="dual-ur5e", show_default=True,
              help="dual-ur5e, mobile-iiwa or a CELL.toml file.")
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True)
@click.option("--speed", type=float, default=0.2, show_default=True,
              help="Share of the maximum joint speed (the paper drew at 0.2).")
@click.option("--mode", type=click.Choice(["shared", "split", "concurrent"]), default="shared",
              show_default=True,
              help="Two arms: one at a time on a canvas inside both reaches (the paper), one at a time on "
                   "a canvas split between their reaches, or both drawing at once (each its side of the "
                   "canvas, every pen from its own docks, waiting only where they would come too close).")
@click.option("--canvas", "canvas", default="drawing", show_default=True,
              help="Physical canvas: 'drawing' (the drawing's own size), 'max' (the largest the cell "
                   "reaches, same aspect) or a size such as 400x300mm.")
@click.option("--json", "json_too", is_flag=True, help="Also write the trajectories as JSON.")
@click.option("--trajectory-format", "--csv-format", "csv_format",
              type=click.Choice(["csv", "csv.gz", "parquet"]), default="csv", show_default=True,
              help="Trajectories as CSV text, gzip-compressed CSV (<arm>.csv.gz, a third of the size "
                   "or less; numpy, pandas and `tspbot run` read it as it is) or Parquet "
                   "(<arm>.parquet, zstd, typed columns; needs pip install 'tspbot[parquet]').")
@click.option("--no-animation", is_flag=True, help="Skip the 3D HTML animation.")
@click.option("--bag-storage", type=click.Choice(["mcap", "sqlite3"]), default="mcap", show_default=True,
              help="Storage of the ROS 2 bag (MCAP, the default since ROS 2 Iron; Humble reads it with the rosbag2_storage_mcap plugin, or use sqlite3).")
@click.option("--max-run", type=LENGTH, default=None,
              help="Cut strokes into runs of at most this length (drawing mm), each drawn from rest "
                   "to rest with the pen down: needed for URScript programs loaded on the pendant, "
                   "which must end at rest every 2,500 targets (e.g. --max-run 300mm).")
@click.option("--from", "start", default=None, metavar="WHERE",
              help="Resume part-way: plan only what is left from a stroke (120), a share of the "
                   "pen-down length (40%) or where a run stopped (PLAN/run-checkpoint.json, written "
                   "by tspbot run), each arm starting from home with the pen up.")
@click.option("--pen-length", type=LENGTH, default=None,
              help="Ink a pen lasts (e.g. 150m): the arm takes a fresh pen of the same colour after "
                   "that much line, from a spare dock where the cell has one, else after a pause to "
                   "refill the dock; a palette's max_length_m per pen wins.")
@click.option("--quiet", "-q", is_flag=True)
@_force_option
def plan(drawing_dir, cell, out_dir, speed, mode, canvas, json_too, csv_format, no_animation,
         bag_storage, max_run, start, pen_length, quiet, force):
    """Plan the robot motion that draws DRAWING_DIR (the output of `tspbot art`) in a work cell.

    Writes trajectories/<arm>.csv (t s, joints rad, pen_down, pen_name; 8 ms UR / 5 ms iiwa; units
    in <arm>.csv-metadata.json), programs/<arm>_pNNN.script + RUN.txt (URScript parts),
    rosbag2_plan/ (ROS 2 bag, MCAP), ros2_goals/<arm>.json.gz (FollowJointTrajectory goals), sim.png,
    reach.png, animation.html, report.json and report.html. Nothing is written for a plan that
    fails validation. Stream it to UR arms with `tspbot run`.
    """
    from tspbot.pipeline import MIN_SPEED_SCALE

    if not (MIN_SPEED_SCALE <= speed <= 1):
        raise ParameterError(f"--speed must be from {MIN_SPEED_SCALE:g} to 1 (a share of the maximum "
                             f"joint speed; the paper drew at 0.2), got {speed}")
    if canvas not in ("drawing", "max"):
        canvas = parse_size(canvas)
    _plan_cmd_impl(drawing_dir, cell, out_dir, speed=speed, quiet=quiet, animate=not no_animation,
                   mode=mode, json_too=json_too, canvas=canvas, force=force, bag_storage=bag_storage,
                   max_run=max_run, start=start, pen_length=pen_length, csv_format=csv_format)


@main.group(cls=_Group)
def export() -> None:
    """Write plotter files (SVG, G-code) from an art directory."""


def _layout_options(f):
    opts = [
        click.option("--paper", type=SIZE, default=None,
                     help="Lay the drawing out on a page: a4, a3, letter, a4-landscape or WxHmm "
                          "(centred inside --margin; refused if it does not fit, unless --fit)."),
        click.option("--margin", type=LENGTH, default=10.0, show_default=True,
                     help="Blank border of the page (with --paper or --fit)."),
        click.option("--fit", is_flag=True,
                     help="Scale the drawing to fill the page inside the margins (or the profile's "
                          "travel when no --paper is given)."),
        click.option("--rotate", type=click.Choice(["auto", "no", "yes"]), default="auto",
                     show_default=True, help="Turn the drawing a quarter turn on the page: when it "
                                             "fits better, never, or always."),
        click.option("--pen-length", type=LENGTH, default=None,
                     help="Ink a pen lasts (e.g. 150m): each pen's path is cut into runs no longer, "
                          "with a pause for a fresh pen between them; a palette's max_length_m "
                          "per pen wins."),
        click.option("--from", "start", default=None, metavar="WHERE",
                     help="Resume part-way: a stroke (120), a share of the pen-down length (40%), a "
                          "time into the job (12:30, 750s) or FILE:LINE of a G-code file written "
                          "before (its .resume.json says where each line is)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def _plotter_job(art_dir: Path, paper, margin, fit, rotate, start, profile=None):
    from tspbot.drawing import Drawing
    from tspbot.export.plotter import plotter_job

    drawing = Drawing.load(art_dir)
    if paper is None and not fit and margin != 10.0:
        raise ParameterError("--margin needs --paper (or --fit with a profile that states its travel)")
    return drawing, plotter_job(drawing, paper_mm=paper, margin_mm=margin, fit=fit, rotate=rotate,
                                profile=profile, start=start)


def _say_job(job) -> None:
    if job.layout is not None:
        lay = job.layout
        click.echo(f"page {lay.paper_mm[0]:g} x {lay.paper_mm[1]:g} mm, drawing at "
                   f"{lay.scale:.1%}{', turned' if lay.rotated else ''}", err=True)
    if job.resumed_at is not None:
        p = job.resumed_at
        click.echo(f"resuming at layer {p.layer} ({job.page.layers[0].pen.name}), stroke {p.stroke}, "
                   f"{p.offset_mm:.1f} mm into it", err=True)


@export.command("gcode")
@click.argument("art_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--profile", default="generic-z", show_default=True,
              help="G-code profile: a preset name (`tspbot profiles`) or a profile TOML.")
@click.option("--single-file", is_flag=True, help="One file with pen-change pauses instead of one per pen.")
@_layout_options
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True)
@_force_option
def export_gcode(art_dir, profile, single_file, paper, margin, fit, rotate, pen_length, start,
                 out_dir, force):
    """One .gcode file per pen (or one with pauses) from ART_DIR/drawing.json.

    \b
    Machine coordinates: X right and (with the profile's flip_y) Y up, the page's bottom-left
    corner at the profile's origin_mm. Each file opens with a comment block giving the profile,
    firmware, pen lift, and the estimated time per pen (an acceleration model of the firmware's
    planner). A .resume.json index beside the files lets `--from FILE:LINE` continue a plot that
    stopped at a line.
    """
    import json

    from tspbot import fsutil
    from tspbot.export.gcode import load_profile, write_gcode
    from tspbot.export.plotter import pen_lengths
    from tspbot.export.plotter_time import format_duration

    prof = load_profile(profile)
    _drawing, job = _plotter_job(art_dir, paper, margin, fit, rotate, start, prof)
    _say_job(job)
    lengths = pen_lengths(job.page, None if pen_length is None else pen_length / 1000.0)
    with fsutil.output_dir(out_dir, "gcode", force=force, protect=(art_dir,)) as tmp:
        written = write_gcode(job.page, tmp, profile=prof, single_file=single_file,
                              max_length_m=lengths, index_extra=job.options)
    index = json.loads((out_dir / written[-1].name).read_text(encoding="utf-8"))
    est = index["estimate"]
    runs_of = {}  # pen -> pens used (runs), from the index
    for entries in index["files"].values():
        for e in entries:
            runs_of[e["pen"]] = max(runs_of.get(e["pen"], 1), e["run"])
    for p in est["pens"]:
        runs = ""
        if lengths and p["pen"] in lengths:
            runs = f", {runs_of.get(p['pen'], 1)} pen(s) of {lengths[p['pen']]:g} m"
        click.echo(f"{p['pen']:12s} ink {p['ink_m']:8.2f} m  "
                   f"{format_duration(60 * p['plotter_min']):>8s}{runs}", err=True)
    click.echo(f"{'total':12s} estimated {format_duration(60 * est['plotter_min'])} (length/feed says "
               f"{format_duration(60 * est['naive_min'])}), pen changes not counted", err=True)
    for p in written:
        click.echo(str(out_dir / p.name))


@export.command("svg")
@click.argument("art_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--pause-between-pens", is_flag=True, help="Label layers '!N name' so tools pause.")
@_layout_options
@click.option("-o", "--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True)
def export_svg(art_dir, pause_between_pens, paper, margin, fit, rotate, pen_length, start, out):
    """A layered plotter SVG (one Inkscape layer per pen, 1 unit = 1 mm) from ART_DIR.

    AxiDraw-ready: layers are named "N pen" (plot one with its layer mode), a "!" before the
    number pauses before it (--pause-between-pens, and before every fresh pen of --pen-length).
    """
    from tspbot.export.plotter import pen_lengths
    from tspbot.export.svg import write_svg

    _not_the_input(out, art_dir / "drawing.json")
    _drawing, job = _plotter_job(art_dir, paper, margin, fit, rotate, start)
    _say_job(job)
    lengths = pen_lengths(job.page, None if pen_length is None else pen_length / 1000.0)
    click.echo(str(write_svg(job.page, out, pause_between_pens=pause_between_pens,
                             max_length_m=lengths)))


@main.command()
@click.argument("name", required=False)
def profiles(name):
    """List the G-code profiles, or print profile NAME's TOML (copy it to make your own)."""
    from importlib import resources

    from tspbot.export.gcode import list_profiles, load_profile

    if name is None:
        for n in list_profiles():
            p = load_profile(n)
            lift = {"z": "Z axis", "servo": "servo"}[p.lift]
            click.echo(f"{n:14s} {p.firmware:8s} {lift:7s} {p.description}")
        return
    if name not in list_profiles():
        raise ParameterError(f"unknown G-code profile {name!r}; shipped: {', '.join(list_profiles())}")
    click.echo((resources.files("tspbot") / "data" / "gcode" / f"{name}.toml").read_text(encoding="utf-8"),
               nl=False)


@main.group(cls=_Group)
def cell() -> None:
    """Work cells: presets and files describing robots, canvas and pen docks."""


@cell.command("show")
@click.argument("name")
def cell_show(name):
    """Print the cell NAME (a preset or a CELL.toml), its drawable canvas and its collision model."""
    from tspbot.cell import describe_cell, load_cell
    from tspbot.collision import collision_model

    c = load_cell(name)
    click.echo(describe_cell(c))
    click.echo("\n".join("  " + line for line in collision_model(c).describe()))


@cell.command("list")
def cell_list():
    """List the preset cells."""
    from tspbot.cell import list_presets

    for n in list_presets():
        click.echo(n)


@main.command()
def palettes():
    """List the preset pen palettes."""
    from tspbot.colour import list_palettes

    for n in list_palettes():
        click.echo(n)


@main.command("open")
@click.argument("directory", type=click.Path(file_okay=False, exists=True, path_type=Path))
def open_report(directory):
    """Open the HTML report of an art or plan directory in a browser."""
    import webbrowser

    page = directory / "report.html"
    if not page.is_file():
        raise ParameterError(f"{directory} has no report.html; run `tspbot plan` or `tspbot demo` first")
    webbrowser.open(page.resolve().as_uri())
    click.echo(str(page))


# --- streaming a plan to the robots (issue 19) ----------------------------------------------------
def _arm_hosts(values: tuple[str, ...]) -> dict[str, str]:
    out: dict[str, str] = {}
    for v in values:
        arm, sep, host = v.partition("=")
        if not sep or not arm or not host:
            raise ParameterError(f"--arm takes NAME=HOST (e.g. left=192.168.1.10), got {v!r}")
        if arm in out:
            raise ParameterError(f"--arm {arm} given twice")
        out[arm] = host
    return out


def _keys(control: Any) -> None:
    """Read p / r / s + Enter from the terminal: pause, resume, stop (at the next rest)."""
    for line in sys.stdin:
        c = line.strip().lower()[:1]
        if c == "p":
            control.pause()
        elif c == "r":
            control.resume()
        elif c == "s":
            control.stop()
            return


@main.command("run")
@click.argument("plan_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--arm", "arms", multiple=True, metavar="NAME=HOST",
              help="An arm of the plan and its UR controller's address; repeat for two arms.")
@click.option("--dry-run", is_flag=True,
              help="Run the same loop against a simulated controller in-process; nothing is sent.")
@click.option("--realtime", is_flag=True, help="With --dry-run: take as long as the real run.")
@click.option("--quiet", "-q", is_flag=True, help="No progress line.")
def run_cmd(plan_dir, arms, dry_run, realtime, quiet):
    """Stream PLAN_DIR (the output of `tspbot plan`) to UR arms over RTDE (needs ur_rtde).

    \b
    While it runs, type p + Enter to pause, r + Enter to resume, s + Enter (or Ctrl-C) to stop:
    pause and stop wait for the next moment every arm stands still (a second Ctrl-C stops at
    once). Dual-arm sync points are kept: an arm holds at one until the other has passed.
    """
    import threading

    from tspbot.export.rtde import RunControl, run_plan

    hosts = _arm_hosts(arms)
    control = RunControl()
    if sys.stdin is not None and sys.stdin.isatty():
        threading.Thread(target=_keys, args=(control,), daemon=True).start()

    def progress(p: dict[str, Any]) -> None:
        if quiet:
            return
        frac = p["t"] / p["total"] if p["total"] > 0 else 1.0
        bar = "#" * int(30 * frac)
        click.echo(f"\r[{bar:<30}] {100 * frac:5.1f} % {p['t']:7.1f}/{p['total']:.1f} s  "
                   f"ETA {p['eta']:7.1f} s  {p['state']:<8}", err=True, nl=False)

    def event(e: dict[str, Any]) -> None:
        if not quiet:
            click.echo(f"\n{e['arm']}: {e['action']} at t = {e['t']:.2f} s", err=True)

    def on_sigint(_sig: int, _frame: Any) -> None:
        if control.stopping:
            raise KeyboardInterrupt
        control.stop()
        click.echo("\nstopping at the next rest (Ctrl-C again: stop at once)", err=True)

    import signal

    try:
        previous = signal.signal(signal.SIGINT, on_sigint)
    except ValueError:  # not the main thread: Ctrl-C stays KeyboardInterrupt
        previous = None
    try:
        res = run_plan(plan_dir, hosts, dry_run=dry_run, realtime=realtime, control=control,
                       on_progress=progress, on_event=event)
    except KeyboardInterrupt:
        click.echo("\ninterrupted: the servo stream was stopped where the arms were", err=True)
        _resume_hint(plan_dir)
        raise click.exceptions.Exit(EXIT_INTERRUPTED) from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if not quiet:
        click.echo("", err=True)
    for arm in res.samples:
        click.echo(f"{arm:12s} {res.samples[arm]:8d} targets, last at {res.end_s[arm]:9.3f} s, "
                   f"waited {res.waited_s[arm]:.3f} s")
    click.echo(f"{res.state} ({'dry run' if dry_run else 'sent'}; servo period {res.dt * 1000:g} ms)")
    if res.state != "done":
        _resume_hint(plan_dir)


def _resume_hint(plan_dir: Path) -> None:
    from tspbot.export.checkpoint import CHECKPOINT_NAME

    cp = plan_dir / CHECKPOINT_NAME
    if cp.is_file():
        click.echo(f"checkpoint   {cp}\nresume with: tspbot plan ART_DIR --from {cp} -o NEW_PLAN_DIR, "
                   "then tspbot run NEW_PLAN_DIR (the rest is planned again, so that the arms' way "
                   "back to the drawing passes every gate)", err=True)


@export.command("rosbag")
@click.argument("plan_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("-o", "--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Bag directory to write (e.g. rosbag2_plan; no .bag suffix).")
@click.option("--storage", type=click.Choice(["mcap", "sqlite3"]), default="mcap",
              show_default=True, help="rosbag2 storage.")
@click.option("--topic", "topics", multiple=True, metavar="ARM=TOPIC",
              help="JointTrajectory topic of an arm [default: its controller's]; repeatable.")
@click.option("--goals", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also write FollowJointTrajectory goals (<arm>.json.gz) into this directory.")
@_force_option
def export_rosbag(plan_dir, out, storage, topics, goals, force):
    """The ROS 2 bag of PLAN_DIR (the output of `tspbot plan`) again, from its trajectory CSVs.

    OUT is replaced whole, so it must be new or hold only a bag; --goals follows the rules of
    output folders (new, empty or tspbot's own; --force writes beside other files).
    """
    from tspbot import fsutil
    from tspbot.export.rosbag import ros2_from_plan_dir

    topic_map = {}
    for v in topics:
        arm, sep, topic = v.partition("=")
        if not sep or not arm or not topic:
            raise ParameterError(f"--topic takes ARM=TOPIC, got {v!r}")
        topic_map[arm] = topic
    _check_bag_target(out, plan_dir)
    with contextlib.ExitStack() as stack:
        gdir = None if goals is None else stack.enter_context(
            fsutil.output_dir(goals, "ros2-goals", force=force, protect=(plan_dir,)))
        written = ros2_from_plan_dir(plan_dir, out, gdir, storage=storage, topics=topic_map or None)
    for p in written:
        click.echo(str(p if gdir is None or not p.is_relative_to(gdir) else goals / p.relative_to(gdir)))


def _check_bag_target(out: Path, plan_dir: Path) -> None:
    """A bag directory is written whole: refuse one that holds anything but a bag, or the plan."""
    from tspbot.errors import OutputError

    if not out.exists():
        return
    if not out.is_dir():
        raise OutputError(f"{out} is a file; give a new folder for the bag")
    if plan_dir.resolve().is_relative_to(out.resolve()):
        raise OutputError(f"{out} holds the plan {plan_dir}; write the bag to a folder of its own")
    bag_files = (".mcap", ".db3", ".db3-shm", ".db3-wal")
    others = sorted(n for n in os.listdir(out) if n != "metadata.yaml" and not n.endswith(bag_files))
    if others:
        listed = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
        raise OutputError(f"{out} holds files that are not a ROS 2 bag ({listed}); the bag folder is "
                          "replaced whole, so choose a new folder")


# --- the web app -------------------------------------------------------------------------------
@main.command()
@click.option("--port", type=click.IntRange(1, 65535), default=8765, show_default=True)
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on; anything but localhost lets other machines use the app.")
@click.option("--open/--no-open", "open_browser", default=True, show_default=True,
              help="Open the page in the browser.")
@click.option("--runs", "runs_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("tspbot-runs"), show_default=True,
              help="Folder of the runs (one folder per run; earlier runs are listed again).")
def gui(port, host, open_browser, runs_dir):
    """A local web app: drop an image, watch the drawing take shape, plan it, download it."""
    from tspbot import gui as gui_mod

    gui_mod.require()
    if host not in ("127.0.0.1", "localhost", "::1"):
        click.echo(f"warning: listening on {host}: anyone who can reach this machine on port {port} "
                   "can use the app and read its runs (there is no login)", err=True)
    gui_mod.serve(runs_dir, host=host, port=port, open_browser=open_browser,
                  on_ready=lambda url: click.echo(f"tspbot gui on {url} (runs in {runs_dir}); "
                                                  "Ctrl-C stops it", err=True))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
