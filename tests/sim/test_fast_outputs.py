"""The quick ways the art and plan pictures are made give the pictures the plain ways give.

Layers rasterised on threads, stipples drawn from one array, figures laid out and drawn in one pass,
large figures written as RGB, figures and art outputs written on threads: each is checked against the
straightforward way, pixel for pixel (byte for byte where the file is meant to stay the same).
"""

from __future__ import annotations

import importlib
import io
import json

import numpy as np
import pytest
import viewer_fixtures
from PIL import Image

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.sim import figures
from tspbot.sim._raster import lines_to_coverage
from tspbot.sim.render import render_drawing, render_traces, write_png

# the module (``tspbot.sim.render`` as an attribute is the function of that name)
render_mod = importlib.import_module("tspbot.sim.render")


def four_pens() -> Drawing:
    """Four overlapping pens: Bézier curves, polylines, a closed stroke and dots."""
    rng = np.random.default_rng(7)
    layers = []
    for k, (name, colour) in enumerate(
        [("cyan", "#00ffff"), ("magenta", "#ff00ff"), ("yellow", "#ffff00"), ("black", "#000000")]
    ):
        pts = rng.uniform(5, 75, size=(40, 2))
        bz = np.stack([pts[:-1], pts[:-1] + 3, pts[1:] - 3, pts[1:]], axis=1)[:12]
        strokes = [
            Stroke(bz[:, [0, 3]].reshape(-1, 2)[: len(bz) + 1], bz),
            Stroke(pts[20:], closed=k % 2 == 0),
            Stroke([[10.0 + k, 10.0]]),  # a dot
            Stroke([[30.0, 30.0 + k], [30.0, 30.0 + k]]),  # a zero-length line: a dot too
        ]
        layers.append(Layer(Pen(name, colour, 0.4 + 0.2 * k), strokes))
    return Drawing(80, 80, layers)


def test_layers_on_threads_render_the_same_pixels(monkeypatch):
    d = four_pens()
    monkeypatch.setenv("TSPBOT_THREADS", "1")
    one = render_drawing(d, px_per_mm=8)
    assert render_mod._layer_threads(4, one.shape[:2]) == 1
    monkeypatch.setenv("TSPBOT_THREADS", "4")
    assert render_mod._layer_threads(4, one.shape[:2]) == 4
    many = render_drawing(d, px_per_mm=8)
    assert np.array_equal(one, many)
    assert (one < 250).any(axis=2).mean() > 0.05  # the picture has ink: the comparison means something
    # a layer budget for one layer at a time (a mural) draws them in turn, with the same result
    monkeypatch.setattr(render_mod, "_LAYER_BUDGET", 12 * one.shape[0] * one.shape[1])
    assert render_mod._layer_threads(4, one.shape[:2]) == 1
    assert np.array_equal(render_drawing(d, px_per_mm=8), one)


def test_an_error_in_a_layer_on_a_thread_is_raised(monkeypatch):
    monkeypatch.setenv("TSPBOT_THREADS", "4")
    real = render_mod.lines_to_coverage

    def fails_on_the_third(lines, width_px, shape, ppm):
        if width_px > 2.5:
            raise RuntimeError("layer 3 failed")
        return real(lines, width_px, shape, ppm)

    monkeypatch.setattr(render_mod, "lines_to_coverage", fails_on_the_third)
    traces = [(Pen(f"p{k}", "#000000", 0.2 * (k + 1)), [np.array([[0.0, 0.0], [5.0, 5.0]])])
              for k in range(5)]
    with pytest.raises(RuntimeError, match="layer 3 failed"):
        render_traces(traces, 10, 10, px_per_mm=4)


def test_dots_as_one_array_draw_what_one_point_polylines_draw():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 50, size=(2000, 2))
    as_list = lines_to_coverage([p[None] for p in pts], 2.5, (300, 320), 6.0)
    as_array = lines_to_coverage(pts.reshape(-1, 1, 2), 2.5, (300, 320), 6.0)
    assert as_array.dtype == np.float32
    assert np.array_equal(as_list, as_array)
    assert 0.05 < float((as_array > 0.5).mean()) < 0.9
    # and through render_traces, as the stage pictures call it
    pen = Pen("k", "#000000", 0.4)
    assert np.array_equal(
        render_traces([(pen, pts.reshape(-1, 1, 2))], 50, 50, px_per_mm=6),
        render_traces([(pen, [p[None] for p in pts])], 50, 50, px_per_mm=6),
    )


def test_png_level_keeps_the_pixels(tmp_path):
    im = render_drawing(four_pens(), px_per_mm=5)
    path = write_png(im, tmp_path / "a.png")
    with Image.open(path) as png:
        assert png.format == "PNG"
        assert png.mode == "RGB"
        assert np.array_equal(np.asarray(png), im)


def _savefig(fig, dpi: float) -> bytes:
    """What png_bytes replaced: matplotlib's own savefig (layout in a dry draw, then the draw)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _report() -> dict:
    return {
        "layers": [
            {"pen": "cyan", "color": "#00ffff", "points": 1200, "tour_length_mm": 5300.0,
             "drawn_length_mm": 5100.0},
            {"pen": "black", "color": "#000000", "points": 3400, "tour_length_mm": 9100.0,
             "drawn_length_mm": 8800.0},
        ],
        "color_fidelity": {"drawing": {"delta_e_mean": 7.5, "tone_curve": [
            {"lo": i / 5, "hi": (i + 1) / 5, "input": (i + 0.5) / 5, "drawn": 0.9 * (i + 0.5) / 5,
             "share": 0.2} for i in range(5)]}},
    }


@pytest.mark.parametrize("which", ["pens", "tone", "timeline", "joints", "reach"])
def test_figures_are_the_bytes_savefig_writes(which):
    """Drawn in one pass, a (constrained-layout) figure is byte for byte what savefig writes."""
    from tspbot import robot as robot_mod
    from tspbot.cell import reachability_map

    d, cell, pl, plan = viewer_fixtures.dual_plan()

    def make():
        if which == "pens":
            return figures.pens_figure(_report())
        if which == "tone":
            return figures.tone_figure(_report())
        if which == "timeline":
            return figures.timeline_figure(plan, d)
        if which == "joints":
            robots = {r.name: robot_mod.load(r.model, tcp=r.tcp_m) for r in cell.robots}
            return figures.joints_figure(plan, robots)
        return figures.reach_figure(reachability_map(cell), cell, canvas=pl.canvas)

    ours = figures.png_bytes(make())
    assert ours == _savefig(make(), figures.DPI)
    with Image.open(io.BytesIO(ours)) as png:
        assert png.mode == "RGBA"
        assert png.width * png.height < figures.LARGE_FIGURE_PX


def test_a_large_figure_is_written_as_rgb_with_the_same_pixels():
    """sim.png's size (200 dpi): RGB at the faster zlib level, the pixels savefig draws."""
    from matplotlib.figure import Figure

    def make():
        fig = Figure(figsize=(9.0, 6.0), layout="constrained")
        ax = fig.add_subplot()
        ax.imshow(np.random.default_rng(1).uniform(size=(300, 400, 3)), interpolation="antialiased")
        ax.set_title("a large figure")
        ax.legend(handles=[ax.plot([], [], label="line")[0]], loc="upper left",
                  bbox_to_anchor=(1.01, 1.0))
        return fig

    ours, theirs = figures.png_bytes(make(), dpi=200), _savefig(make(), 200)
    with Image.open(io.BytesIO(ours)) as a, Image.open(io.BytesIO(theirs)) as b:
        assert a.mode == "RGB"
        assert b.mode == "RGBA"
        assert a.size == b.size == (1800, 1200)
        assert "Matplotlib" in a.info["Software"]
        ra, rb = np.asarray(a), np.asarray(b)
    assert (rb[..., 3] == 255).all()
    assert np.array_equal(ra, rb[..., :3])


def _limit_ratios_reference(t, qd, vmax, amax):
    """The plain way: fancy-indexed blocks, numpy's ``max(axis=1)``."""
    keep = np.flatnonzero(np.concatenate([[True], np.diff(t) > 1e-9]))
    tk, n = t[keep], len(keep)
    rv, ra = np.empty(n), np.zeros(n)
    block = 1 << 16
    for b0 in range(0, n, block):
        b1 = min(n, b0 + block)
        lo, hi = max(0, b0 - 1), min(n, b1 + 1)
        q = qd[keep[lo:hi]]
        rv[b0:b1] = (np.abs(q[b0 - lo : b1 - lo]) / vmax).max(axis=1) * 100
        if n > 2:
            g = np.gradient(q, tk[lo:hi], axis=0) if hi - lo > 1 else np.zeros_like(q)
            ra[b0:b1] = (np.abs(g[b0 - lo : b1 - lo]) / amax).max(axis=1) * 100
    return tk, rv, ra


@pytest.mark.parametrize("repeats", [False, True])
def test_limit_ratios_are_the_plain_ones(repeats):
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0, 100, 150_000))
    if repeats:
        t[500:510] = t[500]  # repeated times are dropped
    qd = rng.normal(size=(len(t), 6))
    qd[77, 3] = np.nan
    vmax, amax = rng.uniform(1, 3, 6), rng.uniform(5, 9, 6)
    got = figures._limit_ratios(t, qd, vmax, amax)
    ref = _limit_ratios_reference(t, qd, vmax, amax)
    assert len(got[0]) == len(t) - (9 if repeats else 0)
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a, b, equal_nan=True)
    assert np.isnan(got[1]).sum() == 1
    assert np.isfinite(got[2][1000:]).all()


def test_plan_figures_on_threads_are_the_files_one_thread_writes(tmp_path, monkeypatch):
    from tspbot.cell import reachability_map

    d, cell, pl, plan = viewer_fixtures.dual_plan()
    reach = reachability_map(cell)
    got = {}
    for threads in ("1", "3"):
        monkeypatch.setenv("TSPBOT_THREADS", threads)
        out = tmp_path / threads
        paths = figures.write_plan_figures(out, plan, cell, drawing=d, placement=pl, reach=reach)
        assert list(paths) == ["reach", "timeline", "joints"]
        got[threads] = {k: p.read_bytes() for k, p in paths.items()}
    assert got["1"] == got["3"]
    for data in got["1"].values():
        with Image.open(io.BytesIO(data)) as png:
            assert png.format == "PNG"
            assert png.width > 300
            assert png.height > 150


# ----------------------------------------------------------------------------------- write_art
@pytest.fixture(scope="module")
def small_art(tmp_path_factory):
    from tspbot.pipeline import ArtOptions, art

    img = tmp_path_factory.mktemp("img") / "starry.png"
    Image.open(viewer_fixtures.SAMPLE).convert("RGB").resize((96, 75)).save(img)
    return art(img, ArtOptions(points=1000, seed=2))  # every pen drawn (and stippled)


def _fresh(result):
    import copy

    return copy.deepcopy(result)  # write_art adds to the report


def test_write_art_on_threads_writes_the_files_of_one_thread(small_art, tmp_path, monkeypatch):
    from tspbot.pipeline import write_art

    files = {}
    for threads in ("1", "4"):
        monkeypatch.setenv("TSPBOT_THREADS", threads)
        out = tmp_path / threads / "art"
        write_art(_fresh(small_art), out)
        files[threads] = {p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()}
    assert files["1"].keys() == files["4"].keys()
    assert {"preview.png", "art.svg", "drawing.npz", "stipples.png", "tours.png", "pens.png",
            "tone.png", "report.json"} <= files["1"].keys()
    reports = []
    for threads in ("1", "4"):
        rep = json.loads(files[threads].pop("report.json"))
        rep["totals"].pop("write_s")
        rep["totals"].pop("peak_rss_mb")
        reports.append(rep)
        files[threads].pop("report.html")  # names its folder, and shows the times
    assert reports[0] == reports[1]
    assert files["1"] == files["4"]


def test_write_art_keeps_warnings_in_order_and_raises_failed_writes(small_art, tmp_path,
                                                                     monkeypatch):
    import tspbot.export.svg
    import tspbot.sim.figures
    import tspbot.sim.stages
    from tspbot.pipeline import write_art

    monkeypatch.setenv("TSPBOT_THREADS", "4")

    def broken(*_a, **_k):
        raise ValueError("broken picture")

    monkeypatch.setattr(tspbot.sim.stages, "write_stage_images", broken)
    monkeypatch.setattr(tspbot.sim.figures, "write_art_figures", broken)
    res = _fresh(small_art)
    before = list(res.report.get("warnings", []))
    write_art(res, tmp_path / "warned")
    assert res.report["warnings"][len(before):] == [
        "stage images: ValueError: broken picture",
        "figures: ValueError: broken picture",
    ]
    assert (tmp_path / "warned" / "preview.png").is_file()
    assert not (tmp_path / "warned" / "stipples.png").exists()

    def full_disk(*_a, **_k):
        raise OSError(28, "No space left on device", "art.svg")

    monkeypatch.setattr(tspbot.export.svg, "write_svg", full_disk)
    with pytest.raises(OSError, match="No space left"):
        write_art(_fresh(small_art), tmp_path / "failed")
    assert not (tmp_path / "failed" / "report.json").exists()


def test_stage_pictures_of_a_drawing_with_undrawn_pens(tmp_path):
    """Pens with no points are not stippled: the stipple picture pairs each stipple set with its own
    pen (it used to fail, with a warning, whenever a pen was left out)."""
    from tspbot.pipeline import ArtOptions, art, write_art

    img = tmp_path / "starry.png"
    Image.open(viewer_fixtures.SAMPLE).convert("RGB").resize((96, 75)).save(img)
    res = art(img, ArtOptions(points=300, seed=2))
    asked = {la["pen"]: la["points_requested"] for la in res.report["layers"]}
    assert 0 < len(res.stipples_px) < len(res.separation.pens)  # this seed leaves pens out
    write_art(res, tmp_path / "art")
    assert not res.report.get("warnings")
    with Image.open(tmp_path / "art" / "stipples.png") as png:
        rgb = np.asarray(png.convert("RGB")).astype(int)
    drawn = {name for name, k in asked.items() if k > 0}
    inked = rgb.sum(axis=2) < 600
    assert inked.any()
    magenta_like = inked & (rgb[..., 1] < rgb[..., 0] - 60) & (rgb[..., 1] < rgb[..., 2] - 60)
    assert bool(magenta_like.any()) == ("magenta" in drawn)
