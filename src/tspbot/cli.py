"""The ``tspbot`` command line: parse options, call the library, print.

Every error the library raises as :class:`~tspbot.errors.TspBotError` is printed as one line with a
non-zero exit code; ``-v`` shows the traceback.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any

import click

from tspbot import __version__
from tspbot.errors import ParameterError, TspBotError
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
            click.echo("error: out of memory; use fewer --points or a smaller image", err=True)
            ctx.exit(EXIT_USER_ERROR)
        except (click.exceptions.Exit, click.ClickException, click.exceptions.Abort):
            raise
        except Exception as exc:
            if ctx.meta.get("tspbot.verbose"):
                raise
            click.echo(f"internal error: {type(exc).__name__}: {exc} "
                       "(rerun with -v for the traceback and report it)", err=True)
            ctx.exit(EXIT_INTERNAL)


def _progress(quiet: bool):
    if quiet:
        return None
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        click.echo(f"[{time.perf_counter() - t0:7.1f} s] {msg}", err=True)

    return say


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


# --- art half ----------------------------------------------------------------------------------
def _art_options(palette, points, stippler, canvas, seed, tsp_time, d_eps, kappa_eps, open_path,
                 allow_huge):
    from tspbot.pipeline import ArtOptions

    return ArtOptions(palette=palette, points=points, stippler=stippler, canvas_mm=canvas, seed=seed,
                      tsp_time=tsp_time, d_eps=d_eps, kappa_eps=kappa_eps, closed=not open_path,
                      allow_huge=allow_huge)


def _art_common(f):
    opts = [
        click.option("--palette", default="cmyk", show_default=True,
                     help="cmyk, kmeans:K, a preset name (see `tspbot palettes`) or a palette TOML."),
        click.option("--points", type=int, default=20_000, show_default=True,
                     help="Total stipples, shared between pens by ink."),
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


@contextlib.contextmanager
def _prewarm(stages: tuple[str, ...], cell: str | None = None) -> Iterator[None]:
    """On a first run, compile later stages' kernels on the second core meanwhile (see tspbot._jit)."""
    from tspbot import _jit

    _jit.start(stages, cell=cell)
    try:
        yield
    finally:
        _jit.stop()


def _run_art(image, out_dir: Path, options, quiet: bool) -> dict[str, Path]:
    from tspbot.pipeline import art, write_art

    say = _progress(quiet)
    result = art(image, options, cache_dir=out_dir / ".cache", progress=say)
    paths = write_art(result, out_dir, progress=say)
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
def art(image, out_dir, palette, points, stippler, canvas, seed, tsp_time, d_eps, kappa_eps,
        open_path, allow_huge, quiet):
    """Turn IMAGE into multi-colour TSP art: art.svg, preview.png, drawing.json, report.json."""
    options = _art_options(palette, points, stippler, canvas, seed, tsp_time, d_eps, kappa_eps,
                           open_path, allow_huge)
    with _prewarm(("tour",)):
        paths = _run_art(image, out_dir, options, quiet)
    for name in ("svg", "preview", "drawing", "report"):
        click.echo(f"{name:8s} {paths[name]}")


@main.command()
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("tspbot-demo"), show_default=True, help="Output directory.")
@click.option("--points", type=int, default=20_000, show_default=True, help="Total stipples.")
@click.option("--cell", default="dual-ur5e", show_default=True,
              help="Work cell for the robot half (preset name or CELL.toml); 'none' skips it.")
@click.option("--quiet", "-q", is_flag=True, help="No progress output.")
def demo(out_dir, points, cell, quiet):
    """The whole job on the bundled Starry Night with default settings."""
    from tspbot.pipeline import ArtOptions

    stages = ("tour",) if cell == "none" else ("tour", "plan")
    with _prewarm(stages, cell=None if cell == "none" else cell), \
            resources.as_file(resources.files("tspbot") / "data" / SAMPLE_IMAGE) as img:
        paths = _run_art(img, out_dir, ArtOptions(points=points), quiet)
        for name in ("svg", "preview", "drawing", "report"):
            click.echo(f"{name:8s} {paths[name]}")
        if cell != "none":
            _plan_cmd_impl(out_dir, cell, out_dir / "plan", speed=0.2, quiet=quiet, animate=True)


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
                   canvas: Any = "drawing") -> None:
    from tspbot.pipeline import plan as run_plan

    say = _progress(quiet)
    paths = run_plan(drawing_dir, cell, out_dir, speed_scale=speed, animate=animate, mode=mode,
                     canvas=canvas,
                     formats=("csv", "json") if json_too else ("csv",), progress=say)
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
@click.option("--no-animation", is_flag=True, help="Skip the 3D HTML animation.")
@click.option("--quiet", "-q", is_flag=True)
def plan(drawing_dir, cell, out_dir, speed, mode, canvas, json_too, no_animation, quiet):
    """Plan the robot motion that draws DRAWING_DIR (the output of `tspbot art`) in a work cell.

    Writes trajectories/<arm>.csv (t, joints..., pen), programs/<arm>.script (URScript),
    trajectories.bag (ROS 2 JointTrajectory), sim.png, reach.png, animation.html, report.json and
    report.html. Nothing is written for a plan that fails validation.
    """
    if not (0 < speed <= 1):
        raise ParameterError(f"--speed must be in (0, 1], got {speed}")
    if canvas not in ("drawing", "max"):
        canvas = parse_size(canvas)
    _plan_cmd_impl(drawing_dir, cell, out_dir, speed=speed, quiet=quiet, animate=not no_animation,
                   mode=mode, json_too=json_too, canvas=canvas)


@main.group(cls=_Group)
def export() -> None:
    """Write plotter files (SVG, G-code) from an art directory."""


@export.command("gcode")
@click.argument("art_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--profile", default="generic-z", show_default=True,
              help="G-code profile: a preset name or a profile TOML.")
@click.option("--single-file", is_flag=True, help="One file with pen-change pauses instead of one per pen.")
@click.option("-o", "--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), required=True)
def export_gcode(art_dir, profile, single_file, out_dir):
    """One .gcode file per pen (or one with pauses) from ART_DIR/drawing.json."""
    from tspbot.drawing import Drawing
    from tspbot.export.gcode import write_gcode

    for p in write_gcode(Drawing.load(art_dir), out_dir, profile=profile, single_file=single_file):
        click.echo(str(p))


@export.command("svg")
@click.argument("art_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--pause-between-pens", is_flag=True, help="Label layers '!N name' so tools pause.")
@click.option("-o", "--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True)
def export_svg(art_dir, pause_between_pens, out):
    """A layered plotter SVG (one Inkscape layer per pen, 1 unit = 1 mm) from ART_DIR."""
    from tspbot.drawing import Drawing
    from tspbot.export.svg import write_svg

    click.echo(str(write_svg(Drawing.load(art_dir), out, pause_between_pens=pause_between_pens)))


@main.group(cls=_Group)
def cell() -> None:
    """Work cells: presets and files describing robots, canvas and pen docks."""


@cell.command("show")
@click.argument("name")
def cell_show(name):
    """Print the cell NAME (a preset or a CELL.toml), its drawable canvas and its collision model."""
    from tspbot.cell import load_cell
    from tspbot.collision import collision_model

    c = load_cell(name)
    click.echo(c.describe())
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
