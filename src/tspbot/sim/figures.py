"""Figures of a run, drawn with matplotlib (Agg, no display): every one has axes with units, a legend
and a title.

- :func:`reach_figure`: the reachability map of the canvas plane in canvas mm — per-arm and shared
  regions, the arms' bases, the chosen canvas and its size (``reach.png``);
- :func:`timeline_figure`: a Gantt chart of each arm's stages, drawing coloured by pen (``timeline.png``);
- :func:`joints_figure`: each arm's joint speed and acceleration over time against the plan's and the
  robot's limits (``joints.png``);
- :func:`pens_figure`: per pen, the stipple points and the tour, drawn and planned-ink lengths
  (``pens.png``, from the art report);
- :func:`tone_figure`: the drawing's tone curve against the input (``tone.png``, from the art report's
  fidelity block);
- :func:`sim_figure`: what the replayed trajectories draw, on the canvas in mm, with the deviation and
  coverage of the replay (``sim.png``).

:func:`write_plan_figures` and :func:`write_art_figures` write those that apply to a run folder.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "joints_figure",
    "pens_figure",
    "png_bytes",
    "reach_figure",
    "save_figure",
    "sim_figure",
    "timeline_figure",
    "tone_figure",
    "write_art_figures",
    "write_plan_figures",
]

DPI = 110
#: Pixels from which :func:`png_bytes` writes a figure as RGB at a faster zlib level.
LARGE_FIGURE_PX = 1_000_000
_REACH_COLOURS = ("#7cc47f", "#82a8e6", "#c49ad8", "#f0b566")
_SHARED = "#e57373"
_UNREACHED = "#ebebeb"
_STAGE_COLOURS = {
    "draw": "#2e7d32",
    "travel": "#90a4ae",
    "tool change": "#f9a825",
    "wait": "#d7ccc8",
    "base move": "#6a1b9a",
}


def _figure(w_in: float, h_in: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(w_in, h_in), dpi=DPI, layout="constrained")


def png_bytes(fig: Any, *, dpi: float = DPI) -> bytes:
    """``fig`` as PNG (Agg) at ``dpi``: the pixels ``fig.savefig(..., dpi=dpi)`` writes.

    The figure is laid out (its constrained layout) and drawn in one pass: ``savefig`` draws a
    laid-out figure twice, once with nothing rendered only to run the layout, which for these
    figures cost about as much as the drawing (every tick, text and image made twice). Figures
    under :data:`LARGE_FIGURE_PX` pixels are then encoded as ``savefig`` encodes them (the same
    bytes); larger ones (``sim.png``), when opaque, as RGB at zlib level
    :data:`tspbot.sim.render.PNG_COMPRESS_LEVEL`: the same pixels in 40 % of the time and a
    smaller file.
    """
    import io

    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image, PngImagePlugin

    from tspbot.sim.render import PNG_COMPRESS_LEVEL

    canvas = FigureCanvasAgg(fig)
    buf = io.BytesIO()
    dpi0 = fig.dpi
    fig.dpi = dpi  # as savefig does, for the one draw
    try:
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        info = PngImagePlugin.PngInfo()  # what matplotlib writes into its PNGs
        info.add_text("Software", f"Matplotlib version{mpl.__version__}, https://matplotlib.org/")
        if rgba.shape[0] * rgba.shape[1] >= LARGE_FIGURE_PX and bool((rgba[..., 3] == 255).all()):
            Image.fromarray(np.ascontiguousarray(rgba[..., :3])).save(
                buf, format="png", pnginfo=info, dpi=(dpi, dpi), compress_level=PNG_COMPRESS_LEVEL
            )
        else:
            Image.fromarray(rgba).save(buf, format="png", pnginfo=info, dpi=(dpi, dpi))
    finally:
        fig.dpi = dpi0
    return buf.getvalue()


def save_figure(fig: Any, path: str | Path, *, dpi: float = DPI) -> Path:
    """Write ``fig`` as PNG atomically (Agg) at ``dpi`` and return the path."""
    from tspbot import fsutil

    return fsutil.write_bytes(path, png_bytes(fig, dpi=dpi))


def _canvas_xy(cell: Any, xyz: np.ndarray) -> np.ndarray:
    """World points (N, 3) m in canvas-plane mm (N, 2)."""
    from tspbot.export import _plan

    c = _plan.canvas_pose(cell)
    return ((np.asarray(xyz, float).reshape(-1, 3) - c[:3, 3]) @ c[:3, :3])[:, :2] * 1e3


def reach_figure(
    reach: Any,
    cell: Any,
    *,
    canvas: Any = None,
    regions: Any = None,
    bases: Mapping[str, np.ndarray] | None = None,
    title: str | None = None,
) -> Any:
    """The reachability map of the canvas plane in canvas mm.

    Parameters
    ----------
    reach : ReachMap
        Per-arm masks on the canvas grid (:func:`tspbot.cell.reachability_map`).
    cell : Cell
        For the arms' base positions and the canvas plane.
    canvas : Rect, optional
        The chosen canvas (outlined, its size in the legend).
    regions : sequence of Rect or [x, y, w, h], optional
        Parts of the canvas drawn from one base pose (mobile cells) or by one arm (split mode).
    bases : mapping arm -> (R, 4, 4) or (4, 4), optional
        World base poses to mark (default: the cell's).
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle

    arms = list(reach.masks)
    ms = np.array([reach.masks[a] for a in arms], bool)
    count = ms.sum(axis=0)
    code = np.zeros(reach.shape, np.int64)  # 0 none, 1..n one arm only, n+1 shared
    for k in range(len(arms)):
        code[ms[k] & (count == 1)] = k + 1
    if len(arms) > 1:
        code[count >= 2] = len(arms) + 1
    colours = [_UNREACHED] + [_REACH_COLOURS[k % 4] for k in range(len(arms))]
    if len(arms) > 1:
        colours.append(_SHARED)
    rows, cols = reach.shape
    r = reach.resolution_mm
    x0, y0 = reach.origin_mm
    extent = (x0, x0 + cols * r, y0 + rows * r, y0)  # canvas y grows down the page
    span_x, span_y = cols * r, rows * r
    w_in = 7.5
    h_in = float(np.clip(w_in * span_y / max(span_x, 1e-9) + 1.6, 3.0, 8.0))
    fig = _figure(w_in, h_in)
    ax = fig.add_subplot()
    ax.imshow(
        code,
        cmap=ListedColormap(colours),
        vmin=0,
        vmax=len(colours) - 1,
        extent=extent,
        interpolation="nearest",
        origin="upper",
    )
    handles = []
    for k, a in enumerate(arms):
        area = float((ms[k] & (count == 1)).sum()) * (r * 1e-3) ** 2
        label = f"{a} only ({area:.2f} m²)" if len(arms) > 1 else f"{a} reaches ({area:.2f} m²)"
        handles.append(Patch(color=colours[k + 1], label=label))
    if len(arms) > 1:
        handles.append(Patch(color=_SHARED, label=f"shared ({reach.area_m2():.2f} m²)"))
    handles.append(Patch(color=_UNREACHED, label="out of reach"))
    if regions:
        for i, g in enumerate(regions):
            gx, gy, gw, gh = (g.x, g.y, g.w, g.h) if hasattr(g, "w") else tuple(map(float, g[-4:]))
            ax.add_patch(
                Rectangle(
                    (gx, gy),
                    gw,
                    gh,
                    fill=False,
                    ec="0.35",
                    lw=0.9,
                    ls="--",
                    label="region" if i == 0 else None,
                )
            )
        handles.append(Rectangle((0, 0), 1, 1, fill=False, ec="0.35", ls="--", label="regions"))
    if canvas is not None:
        ax.add_patch(
            Rectangle((canvas.x, canvas.y), canvas.w, canvas.h, fill=False, ec="k", lw=1.8)
        )
        handles.append(
            Rectangle(
                (0, 0),
                1,
                1,
                fill=False,
                ec="k",
                lw=1.8,
                label=f"canvas {canvas.w:.0f} × {canvas.h:.0f} mm",
            )
        )
    markers = ["o", "s", "^", "D"]
    for k, spec in enumerate(cell.robots):
        poses = (bases or {}).get(spec.name, spec.base)
        poses = np.asarray(poses, float).reshape(-1, 4, 4)
        xy = _canvas_xy(cell, poses[:, :3, 3])
        h = ax.scatter(
            xy[:, 0],
            xy[:, 1],
            marker=markers[k % 4],
            s=60,
            c="k",
            zorder=5,
            label=f"{spec.name} base ({spec.model})",
            clip_on=False,
        )
        handles.append(h)
    ax.set_xlabel("canvas x (mm)")
    ax.set_ylabel("canvas y (mm)")
    ax.set_aspect("equal")
    ax.set_title(title or f"Reachability of the canvas plane: {cell.name} ({r:g} mm grid)")
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    return fig


def _unit(T: float) -> tuple[float, str]:
    return (60.0, "min") if T > 300 else (1.0, "s")


def _stage_runs(traj: Any) -> list[tuple[str, float, float, str | None]]:
    from tspbot.sim.viewer import KINDS

    kind_of = {k: name for name, kinds in KINDS.items() for k in kinds}
    out: list[tuple[str, float, float, str | None]] = []
    for s in traj.segments:
        name = kind_of.get(s.kind, "travel")
        if out and out[-1][0] == name and out[-1][3] == s.layer and abs(out[-1][2] - s.t0) < 1e-6:
            out[-1] = (name, out[-1][1], float(s.t1), s.layer)
        else:
            out.append((name, float(s.t0), float(s.t1), s.layer))
    return out


def timeline_figure(plan: Any, drawing: Any = None, *, title: str | None = None) -> Any:
    """A Gantt chart of each arm of ``plan`` (a MotionPlan): one bar per arm, stages in colour; a thin
    band under each drawing run shows the pen's colour."""
    from matplotlib.patches import Patch

    arms = list(plan.arms.values())
    T = max(plan.duration, 1e-9)
    div, unit = _unit(T)
    pen_colour = {la.pen.name: la.pen.color for la in getattr(drawing, "layers", [])}
    fig = _figure(8.5, 1.3 + 0.55 * len(arms))
    ax = fig.add_subplot()
    used: set[str] = set()
    for i, tr in enumerate(arms):
        y = len(arms) - 1 - i
        runs = _stage_runs(tr)
        for name, colour in _STAGE_COLOURS.items():
            bars = [(a / div, (b - a) / div) for n, a, b, _ in runs if n == name and b > a]
            if bars:
                ax.broken_barh(bars, (y - 0.35, 0.7), facecolors=colour)
                used.add(name)
        for pen in {p for n, _, _, p in runs if n == "draw" and p is not None}:
            bars = [(a / div, (b - a) / div) for n, a, b, p in runs if n == "draw" and p == pen]
            ax.broken_barh(bars, (y - 0.35, 0.14), facecolors=pen_colour.get(pen, "#333333"))
    ax.set_yticks(range(len(arms)), [tr.arm for tr in reversed(arms)])
    ax.set_ylim(-0.6, len(arms) - 0.4)
    ax.set_xlim(0, T / div)
    ax.set_xlabel(f"time ({unit})")
    ax.set_ylabel("arm")
    handles = [Patch(color=c, label=n) for n, c in _STAGE_COLOURS.items() if n in used]
    handles += [Patch(color=c, label=f"pen {p}") for p, c in pen_colour.items()]
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    ax.set_title(title or f"What each arm does: {T / div:.1f} {unit} in all")
    ax.grid(axis="x", color="0.9")
    return fig


def _binned_max(t: np.ndarray, y: np.ndarray, n_bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Per time bin, the largest value (keeps every peak however long the plan)."""
    if len(t) <= n_bins:
        return t, y
    edges = np.linspace(t[0], t[-1], n_bins + 1)
    b = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_bins - 1)
    out = np.full(n_bins, np.nan)
    np.fmax.at(out, b, y)
    return 0.5 * (edges[:-1] + edges[1:]), out


def _row_max(a: np.ndarray) -> np.ndarray:
    """``a.max(axis=1)`` of an (N, k) array, column against column: the same values (NaN included)
    several times faster than numpy's reduction along a short last axis."""
    out = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        np.maximum(out, a[:, j], out=out)
    return out


def _limit_ratios(t: np.ndarray, qd: np.ndarray, vmax: np.ndarray, amax: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample times (one per distinct time) and, at each, the largest joint speed and acceleration
    (``np.gradient`` of the speeds) as a percentage of its limit; block by block, so that a mural's
    millions of samples need no full-size (T, dof) temporaries."""
    keep = np.flatnonzero(np.concatenate([[True], np.diff(t) > 1e-9]))
    distinct = len(keep) == len(t)  # then blocks are views, not copies
    tk = t if distinct else t[keep]
    n = len(keep)
    rv, ra = np.empty(n), np.zeros(n)
    block = 1 << 16
    for b0 in range(0, n, block):
        b1 = min(n, b0 + block)
        lo, hi = max(0, b0 - 1), min(n, b1 + 1)  # a neighbour each side: the same central differences
        q = qd[lo:hi] if distinct else qd[keep[lo:hi]]
        rv[b0:b1] = _row_max(np.abs(q[b0 - lo : b0 - lo + b1 - b0]) / vmax) * 100
        if n > 2:
            g = np.gradient(q, tk[lo:hi], axis=0) if hi - lo > 1 else np.zeros_like(q)
            ra[b0:b1] = _row_max(np.abs(g[b0 - lo : b0 - lo + b1 - b0]) / amax) * 100
    return tk, rv, ra


def joints_figure(
    plan: Any, robots: Mapping[str, Any], *, n_bins: int = 1500, title: str | None = None
) -> Any:
    """Per arm: the largest joint speed and acceleration over time, as a share of each joint's limit.

    Speeds are the plan's ``qd``; accelerations their finite differences. The dashed lines are the
    shares the plan was timed for (``speed_scale``, ``accel_scale``), the solid line the robot's
    limit (100 %).
    """
    arms = list(plan.arms.values())
    T = max(plan.duration, 1e-9)
    div, unit = _unit(T)
    fig = _figure(8.5, 1.2 + 2.3 * len(arms))
    axes = fig.subplots(len(arms), 2, squeeze=False, sharex=True)
    for i, tr in enumerate(arms):
        rob = robots[tr.arm]
        vmax, amax = np.asarray(rob.vmax, float), np.asarray(rob.amax, float)
        tk, ratio_v, ratio_a = _limit_ratios(np.asarray(tr.t, float), np.asarray(tr.qd, float), vmax, amax)
        for j, (ratio, share, what, sym) in enumerate(
            (
                (ratio_v, float(tr.speed_scale), "speed", "|q̇|"),
                (ratio_a, float(tr.accel_scale), "acceleration", "|q̈|"),
            )
        ):
            ax = axes[i, j]
            tb, rb = _binned_max(tk, ratio, n_bins)
            ax.plot(tb / div, rb, color="#1f5fa8", lw=0.8, label=f"max over joints of {sym}/limit")
            ax.axhline(
                100 * share,
                color="#c62828",
                ls="--",
                lw=1,
                label=f"plan limit ({100 * share:.0f} %)",
            )
            ax.axhline(100, color="k", lw=1, label="robot limit (100 %)")
            peak = float(np.nanmax(rb)) if len(rb) else 0.0
            ax.set_ylim(0, max(110, 1.1 * peak))
            ax.set_ylabel(f"{what} (% of limit)")
            ax.set_title(f"{tr.arm} ({rob.name}): joint {what}, peak {peak:.0f} %", fontsize=10)
            ax.grid(color="0.92")
            if i == len(arms) - 1:
                ax.set_xlabel(f"time ({unit})")
            if i == 0:
                ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(title or "Joint speed and acceleration against their limits")
    return fig


def pens_figure(report: Mapping[str, Any], *, title: str | None = None) -> Any | None:
    """Per pen: stipple points, and tour / drawn lengths (m), from an art ``report.json``; None when
    the report has no pens."""
    layers = [la for la in report.get("layers") or [] if isinstance(la, Mapping) and la.get("pen")]
    if not layers:
        return None
    names = [str(la["pen"]) for la in layers]
    colours = [str(la.get("color") or "#555555") for la in layers]
    pens = {
        p.get("name"): p.get("color")
        for p in (report.get("palette") or {}).get("pens", [])
        if isinstance(p, Mapping)
    }
    colours = [pens.get(n) or c for n, c in zip(names, colours, strict=True)]
    x = np.arange(len(names))
    fig = _figure(8.5, 3.2)
    a1, a2 = fig.subplots(1, 2)
    pts = [int(la.get("points", 0)) for la in layers]
    a1.bar(x, pts, color=colours, edgecolor="k", lw=0.6, label="stipple points")
    for xi, v in zip(x, pts, strict=True):
        a1.annotate(f"{v:,}", (xi, v), ha="center", va="bottom", fontsize=8)
    a1.set_xticks(x, names)
    a1.set_ylabel("points")
    a1.set_xlabel("pen")
    a1.set_title(f"Points per pen ({sum(pts):,} in all)", fontsize=10)
    a1.legend(fontsize=8)
    tour = np.array([float(la.get("tour_length_mm", 0.0)) for la in layers]) / 1e3
    drawn = np.array([float(la.get("drawn_length_mm", np.nan)) for la in layers]) / 1e3
    a2.bar(x - 0.2, tour, 0.4, color=colours, edgecolor="k", lw=0.6, label="TSP tour")
    a2.bar(
        x + 0.2,
        drawn,
        0.4,
        color=colours,
        edgecolor="k",
        lw=0.6,
        hatch="//",
        label="drawn curve (smoothed)",
    )
    a2.set_xticks(x, names)
    a2.set_ylabel("length (m)")
    a2.set_xlabel("pen")
    a2.set_title(f"Line length per pen ({tour.sum():.1f} m of tour)", fontsize=10)
    a2.legend(fontsize=8)
    fig.suptitle(title or "Pens: points and line lengths")
    return fig


def tone_figure(report: Mapping[str, Any], *, title: str | None = None) -> Any | None:
    """The drawing's tone curve (drawn darkness against input darkness, per bin of the input) from an
    art report's ``color_fidelity.drawing``; None when the report has none."""
    fid = ((report.get("color_fidelity") or {}).get("drawing")) or {}
    curve = fid.get("tone_curve") if isinstance(fid, Mapping) else None
    if not curve:
        return None
    x = [b["input"] for b in curve]
    fig = _figure(5.2, 4.2)
    ax = fig.add_subplot()
    ax.bar(
        [0.5 * (b["lo"] + b["hi"]) for b in curve],
        [b["share"] for b in curve],
        width=[0.9 * (b["hi"] - b["lo"]) for b in curve],
        color="0.88",
        label="share of the image",
    )
    ax.plot([0, 1], [0, 1], color="0.55", lw=1, ls="--", label="tone-true")
    ax.plot(x, [b["drawn"] for b in curve], marker="o", color="k", lw=1.5, label="drawing")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("input darkness (0 white – 1 black)")
    ax.set_ylabel("drawn darkness (0 white – 1 black)")
    de = fid.get("delta_e_mean")
    sub = f" (ΔE00 mean {de:.1f})" if isinstance(de, (int, float)) else ""
    ax.set_title(title or f"Tone curve of the drawing{sub}", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(color="0.93")
    return fig


def _display_image(image: np.ndarray, max_px: float) -> np.ndarray:
    """``image`` block-averaged (the area mean that antialiasing takes) down to about ``max_px``
    pixels wide: matplotlib resamples an image through float RGBA copies of its full size, which
    for a mural's tens of megapixels is gigabytes."""
    from tspbot.sim.replay import block_mean

    k = int(image.shape[1] // max(max_px, 1.0))
    if k < 2:
        return image
    pad = [(0, -image.shape[0] % k), (0, -image.shape[1] % k)] + [(0, 0)] * (image.ndim - 2)
    small = block_mean(np.pad(image, pad, mode="edge"), k)  # edge-padded: the extent stays exact
    return np.clip(np.rint(small * 255.0), 0, 255).astype(np.uint8)


def sim_figure(sim: Any, drawing: Any, *, placement: Any = None, title: str | None = None) -> Any:
    """The simulated drawing (``sim.image``, rendered in the drawing's frame) on the canvas in mm.

    It shows the canvas as seen from the pen's side, the same way up as ``preview.png``; the axes give
    canvas mm, so where the placement mirrors the drawing in x (:class:`tspbot.cell.Placement`, on a
    wall) the canvas x axis runs from right to left, and where it mirrors it in y (a table) canvas y
    runs upwards. The title gives the replay's largest deviation from the
    planned curves and its coverage of them (:func:`tspbot.sim.compare`); the legend names the pens.
    """
    from matplotlib.lines import Line2D

    from tspbot.sim.replay import drawing_extent, drawing_frame

    extent = drawing_extent(drawing_frame(placement), drawing.width_mm, drawing.height_mm)
    w, h = abs(extent[1] - extent[0]), abs(extent[2] - extent[3])
    w_in = 9.0
    fig = _figure(w_in, float(np.clip(w_in * h / max(w, 1e-9) * 0.82 + 0.9, 2.5, 12.0)))
    ax = fig.add_subplot()
    ax.imshow(_display_image(sim.image, 2 * w_in * 200), extent=extent, interpolation="antialiased")
    dev = (sim.stats or {}).get("deviation") or {}
    handles = [
        Line2D([], [], color=la.pen.color, lw=2, label=f"{la.pen.name} ({la.pen.width_mm:g} mm)")
        for la in drawing.layers
        if la.strokes
    ]
    ax.legend(
        handles=handles,
        title="ink of the pens",
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title_fontsize=8,
        frameon=False,
    )
    mirrored = extent[1] < extent[0]
    ax.set_xlabel("canvas x (mm)" + (", right to left" if mirrored else ""))
    ax.set_ylabel("canvas y (mm)")
    sub = ""
    if dev:
        sub = (
            f": max deviation {dev.get('max_deviation_mm', float('nan')):.3f} mm, "
            f"coverage {100 * dev.get('coverage', float('nan')):.2f} %"
        )
    ax.set_title(title or f"Simulated drawing (FK replay), seen from the pen's side{sub}", fontsize=10)
    return fig


def write_art_figures(out_dir: str | Path, report: Mapping[str, Any], *,
                      names: tuple[str, ...] = ("pens", "tone")) -> dict[str, Path]:
    """``pens.png`` and ``tone.png`` of an art report, where it has the data; paths by name.

    ``names`` picks some of them (``pens`` needs only the report's layers, ``tone`` its fidelity
    block, so that ``write_art`` draws the first while the second is being measured).
    """
    makers = {"pens": pens_figure, "tone": tone_figure}
    unknown = sorted(set(names) - set(makers))
    if unknown:
        from tspbot.errors import ParameterError

        raise ParameterError(f"no art figure named {', '.join(unknown)}; there are pens and tone")
    out: dict[str, Path] = {}
    for name, make in ((n, makers[n]) for n in makers if n in names):
        fig = make(report)
        if fig is not None:
            out[name] = save_figure(fig, Path(out_dir) / f"{name}.png")
    return out


def write_plan_figures(
    out_dir: str | Path,
    plan: Any,
    cell: Any,
    *,
    drawing: Any = None,
    placement: Any = None,
    reach: Any = None,
    robots: Mapping[str, Any] | None = None,
) -> dict[str, Path]:
    """``reach.png`` (when ``reach`` is given), ``timeline.png`` and ``joints.png``; paths by name.

    The figures are made on threads (``TSPBOT_THREADS``; 1 makes them in turn): each has its own
    figure and canvas, and their numpy work, Agg drawing and PNG encoding release the GIL. The files
    are those one thread writes; the first error raised by a figure is raised here.
    """
    from tspbot import robot as robot_mod
    from tspbot._threads import map_threads

    d = Path(out_dir)
    jobs: dict[str, Callable[[], Any]] = {}
    if reach is not None:
        regions = None
        bases = {}
        for name, tr in plan.arms.items():
            if getattr(tr, "base_poses", None) is not None:
                bases[name] = np.asarray(tr.base_poses, float)
        rep = getattr(placement, "report", None) or {}
        if isinstance(rep.get("regions"), list) and len(rep["regions"]) > 1:
            regions = [g for g in rep["regions"] if isinstance(g, (list, tuple)) and len(g) >= 4]
        jobs["reach"] = lambda: reach_figure(
            reach, cell, canvas=getattr(placement, "canvas", None), regions=regions, bases=bases
        )
    jobs["timeline"] = lambda: timeline_figure(plan, drawing)
    if robots is None:
        robots = {r.name: robot_mod.load(r.model, tcp=r.tcp_m) for r in cell.robots}
    jobs["joints"] = lambda: joints_figure(plan, robots)

    def write(name: str) -> Path:
        return save_figure(jobs[name](), d / f"{name}.png")

    # joints first: the longest (its limit ratios are numpy work over every sample)
    order = sorted(jobs, key=lambda name: name != "joints")
    paths = dict(zip(order, map_threads(write, order), strict=True))
    return {name: paths[name] for name in jobs}
