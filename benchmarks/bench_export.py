"""Export and preview benchmark: a 100k-point, 4-pen drawing (Bézier chains, as the path stage gives).

    python benchmarks/bench_export.py            # 100k points, 5 repeats
    python benchmarks/bench_export.py --quick    # 100k points, 3 repeats (well under a minute)
    python benchmarks/bench_export.py --robot    # the robot writers on a 20-minute UR5e stream

``--robot`` (issue 26): one UR5e arm, a seeded slow multi-sine (inside the joint limits, never at
rest) sampled every 3 ms for ``--minutes`` (default 20; 8 ms streams of 150k rows), written by each
robot writer: CSV and ``csv.gz``, the ROS 2 bag with and without zstd chunks, the goals as
``.json.gz`` and ``.json``. Per case the median wall and CPU time, the bytes, and the peak of
``tracemalloc`` during the write (Python and numpy allocations above what the plan already holds).
Writes ``benchmarks/results/export_robot.json``.

``--numfmt`` (issue 26, "the paper-size job stays quick"): the goals (``.json.gz``) and the CSV
written with the numba formatter (``fixed_rows``) and with the numpy one it replaced
(``_fixed_rows_reference``, patched in for the "before" rows), in the same process, on the
``--robot`` stream or on a pickled motion plan (``--plan motion.pkl``, e.g. the paper-size job's),
the streams resampled once beforehand and shared as ``tspbot plan`` shares them;
median wall and CPU time of the repeats, the formatter's own CPU time within them, the ratios, and
whether both wrote the same bytes. Writes
``benchmarks/results/export_numfmt.json``.

Drawing: 4 pens (C, M, Y, K, 0.3 mm) on a 300 x 300 mm canvas, 25k points each in strokes of ~2.5k
points (seeded random walks, steps ~1 mm), every stroke also as a C1 Bézier chain through its points.

Timed (median of the repeats; wall and CPU = time.process_time):
- ``render_drawing`` at 150 dpi (1772 x 1772 px). Baseline in the same script: PIL ``ImageDraw.line``
  (no anti-aliasing, width in whole pixels) per layer on the same flattened polylines, multiplied the
  same way -- the simple alternative.
- ``drawing_to_svg``/``write_svg``. Baseline: vpype's ``write_svg`` of the same polylines (a vpype
  Document built beforehand, not timed), with its own ``M``/``L`` path output.
- ``drawing_to_gcode`` (generic-z, flattened at 0.02 mm).

Writes ``benchmarks/results/export.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from tspbot.drawing import Drawing, Layer, Pen, Stroke

RESULTS = Path(__file__).resolve().parent / "results"


def make_drawing(n_points: int = 100_000, *, seed: int = 0, per_stroke: int = 2500) -> Drawing:
    """The benchmark drawing (see the module docstring)."""
    rng = np.random.default_rng(seed)
    pens = [
        Pen("cyan", "#00ffff"),
        Pen("magenta", "#ff00ff"),
        Pen("yellow", "#ffff00"),
        Pen("black", "#000000"),
    ]
    layers = []
    for pen in pens:
        strokes = []
        left = n_points // len(pens)
        while left > 0:
            k = min(per_stroke, left)
            left -= k
            ang = np.cumsum(rng.normal(0, 0.6, k))
            p = np.cumsum(np.column_stack([np.cos(ang), np.sin(ang)]), axis=0) + rng.uniform(
                40, 260, 2
            )
            p = np.abs(np.mod(p, 600.0) - 300.0)  # fold back into the canvas
            # C1 chain through the points (Catmull-Rom tangents)
            tan = np.gradient(p, axis=0)
            bz = np.stack([p[:-1], p[:-1] + tan[:-1] / 3, p[1:] - tan[1:] / 3, p[1:]], axis=1)
            strokes.append(Stroke(p, bz))
        layers.append(Layer(pen, strokes))
    return Drawing(300.0, 300.0, layers)


def timed(fn: Callable[[], Any], repeats: int) -> dict[str, float]:
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return {"wall_s": statistics.median(wall), "cpu_s": statistics.median(cpu), "repeats": repeats}


def pil_render(drawing: Drawing, px_per_mm: float, polylines: list[list[np.ndarray]]) -> np.ndarray:
    from PIL import Image, ImageDraw

    h, w = round(drawing.height_mm * px_per_mm), round(drawing.width_mm * px_per_mm)
    out = np.ones((h, w, 3), np.float32)
    for layer, lines in zip(drawing.layers, polylines, strict=True):
        im = Image.new("L", (w, h), 0)
        dr = ImageDraw.Draw(im)
        width = max(1, round(layer.pen.width_mm * px_per_mm))
        for p in lines:
            dr.line(
                [tuple(v) for v in (p * px_per_mm).tolist()], fill=255, width=width, joint="curve"
            )
        a = np.asarray(im, np.float32)[..., None] / 255.0
        out *= 1.0 - a * (1.0 - np.asarray(layer.pen.rgb, np.float32))
    return (out * 255).astype(np.uint8)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--robot", action="store_true", help="Benchmark the robot writers instead.")
    ap.add_argument("--minutes", type=float, default=20.0, help="--robot: length of the stream.")
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--numfmt", action="store_true",
                    help="Benchmark the robot writers' number formatter, before and after.")
    ap.add_argument("--plan", type=Path, default=None,
                    help="--numfmt: a pickled MotionPlan to write instead of the --robot stream.")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else 5
    if args.numfmt:
        return numfmt_main(args.minutes, 3, args.plan)
    if args.robot:
        return robot_main(args.minutes, repeats)

    from tspbot.geometry import stroke_polyline
    from tspbot.export.gcode import drawing_to_gcode
    from tspbot.export.svg import drawing_to_svg, write_svg
    from tspbot.sim.render import render_drawing

    d = make_drawing(args.points)
    n_pts = sum(layer.n_points for layer in d.layers)
    ppm = 150 / 25.4
    polylines = [[stroke_polyline(s, 0.25 / ppm) for s in layer.strokes] for layer in d.layers]
    n_flat = sum(len(p) for ls in polylines for p in ls)

    # warm-up (numba compile, matplotlib import) outside the timings
    small = make_drawing(400, per_stroke=100)
    render_drawing(small, dpi=150)
    drawing_to_svg(small)
    drawing_to_gcode(small)

    rows: dict[str, dict[str, Any]] = {}
    rows["render 150 dpi (ours, Agg AA)"] = timed(lambda: render_drawing(d, dpi=150), repeats)
    rows["render 150 dpi (PIL lines, baseline)"] = timed(
        lambda: pil_render(d, ppm, polylines), repeats
    )

    tmp = Path(tempfile.mkdtemp())
    rows["svg write, Bezier C (ours)"] = timed(lambda: write_svg(d, tmp / "a.svg"), repeats)
    poly_d = Drawing(
        d.width_mm,
        d.height_mm,
        [Layer(layer.pen, [Stroke(p) for p in ls]) for layer, ls in zip(d.layers, polylines, strict=True)],
    )
    rows["svg write, polylines L (ours)"] = timed(lambda: write_svg(poly_d, tmp / "b.svg"), repeats)
    try:
        import vpype

        doc = vpype.Document(page_size=(d.width_mm * 96 / 25.4, d.height_mm * 96 / 25.4))
        for i, ls in enumerate(polylines, start=1):
            doc.add(vpype.LineCollection([(p[:, 0] + 1j * p[:, 1]) * 96 / 25.4 for p in ls]), i)

        def vp_write() -> None:
            with open(tmp / "c.svg", "w") as fh:
                vpype.write_svg(fh, doc)

        rows["svg write, polylines (vpype, baseline)"] = timed(vp_write, repeats)
    except ImportError:
        pass
    rows["gcode generic-z (ours)"] = timed(
        lambda: drawing_to_gcode(d, profile="generic-z"), repeats
    )

    # the sim's deviation check on a replay that drew the plan exactly (the cost of compare alone)
    from tspbot.sim.replay import ReplayResult, compare

    fake = ReplayResult({layer.pen.name: ls for layer, ls in zip(d.layers, polylines, strict=True)})
    dev: dict[str, Any] = {}
    rows["sim compare, 0.05 mm samples (ours)"] = timed(
        lambda: dev.update(compare(fake, d)), max(1, repeats - 2)
    )
    sizes = {
        "svg_bezier_MB": (tmp / "a.svg").stat().st_size / 1e6,
        "svg_polyline_MB": (tmp / "b.svg").stat().st_size / 1e6,
    }
    if (tmp / "c.svg").exists():
        sizes["svg_vpype_MB"] = (tmp / "c.svg").stat().st_size / 1e6

    baselines = {
        "render": rows["render 150 dpi (PIL lines, baseline)"],
        "svg": rows.get("svg write, polylines (vpype, baseline)"),
    }
    print(
        f"export benchmark: {n_pts:,} points, {sum(len(layer.strokes) for layer in d.layers)} strokes, "
        f"{n_flat:,} flattened vertices at 150 dpi, median of {repeats}"
    )
    print(f"{'case':44s} {'wall s':>8s} {'CPU s':>8s} {'wall ratio':>11s} {'CPU ratio':>10s}")
    for name, r in rows.items():
        key = "render" if name.startswith("render") else "svg" if name.startswith("svg") else None
        b = baselines.get(key) if key else None
        r["wall_ratio_vs_baseline"] = r["wall_s"] / b["wall_s"] if b else None
        r["cpu_ratio_vs_baseline"] = r["cpu_s"] / b["cpu_s"] if b and b["cpu_s"] > 0 else None
        wr, cr = r["wall_ratio_vs_baseline"], r["cpu_ratio_vs_baseline"]
        print(
            f"{name:44s} {r['wall_s']:8.3f} {r['cpu_s']:8.3f} "
            f"{(f'{wr:.2f}x' if wr else '-'):>11s} {(f'{cr:.2f}x' if cr else '-'):>10s}"
        )
    print(
        f"compare on an exact replay: max deviation {dev.get('max_deviation_mm', float('nan')):.4f} mm"
    )
    print("file sizes: " + ", ".join(f"{k} {v:.2f}" for k, v in sizes.items()))
    out = {
        "compare_max_deviation_mm": dev.get("max_deviation_mm"),
        "points": n_pts,
        "strokes": sum(len(layer.strokes) for layer in d.layers),
        "repeats": repeats,
        "quick": bool(args.quick),
        "rows": rows,
        "sizes": sizes,
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "export.json").write_text(json.dumps(out, indent=2) + "\n")
    return out


def robot_plan(minutes: float = 20.0, *, seed: int = 0, dt: float = 0.003) -> Any:
    """One UR5e arm on a seeded multi-sine for ``minutes`` (peaks 0.6 rad/s, 0.7 rad/s^2)."""
    from tspbot.motion.trajectory import ArmTrajectory, MotionPlan, Segment
    from tspbot.robot import load

    model = load("ur5e")
    rng = np.random.default_rng(seed)
    t = np.arange(int(minutes * 60 / dt) + 1) * dt
    home = np.array([0.0, -1.2, 1.4, -1.7, -1.57, 0.0])
    w = rng.uniform(0.5, 1.2, (3, 6))
    ph = rng.uniform(0, 2 * np.pi, (3, 6))
    amp = 0.2
    q = home + amp * np.sin(w[None] * t[:, None, None] + ph[None]).sum(axis=1)
    qd = amp * (w[None] * np.cos(w[None] * t[:, None, None] + ph[None])).sum(axis=1)
    pen = (np.sin(0.3 * t) > 0).astype(np.int8)
    seg = Segment("draw", 0.0, float(t[-1]), 1, 0, 0, len(t) - 1, layer="black")
    arm = ArmTrajectory("left", "ur5e", list(model.joint_names), t, q, qd, pen, [seg],
                        speed_scale=1.0)
    return MotionPlan({"left": arm}, order=[], drawing_min={}, other_min=minutes,
                      total_min=minutes, speed_scale=1.0)


def robot_main(minutes: float, repeats: int) -> dict[str, Any]:
    import tracemalloc

    from tspbot.export.rosbag import write_goals, write_rosbag
    from tspbot.export.trajectories import write_trajectories

    plan = robot_plan(minutes)
    cases: dict[str, Callable[[Path], Any]] = {
        "csv": lambda d: write_trajectories(plan, d, formats=("csv",)),
        "csv.gz": lambda d: write_trajectories(plan, d, formats=("csv.gz",)),
        "bag (mcap, zstd chunks)": lambda d: write_rosbag(plan, d / "bag"),
        "bag (mcap, uncompressed)": lambda d: write_rosbag(plan, d / "bag", compress=False),
        "goals (.json.gz)": lambda d: write_goals(plan, d),
        "goals (.json)": lambda d: write_goals(plan, d, compress=False),
    }
    rows: dict[str, dict[str, float]] = {}
    for name, fn in cases.items():
        with tempfile.TemporaryDirectory() as tmp:
            def run(fn: Callable[[Path], Any] = fn, tmp: str = tmp) -> None:
                fn(Path(tmp))
            r = timed(run, repeats)
            size = sum(f.stat().st_size for f in Path(tmp).rglob("*") if f.is_file())
            tracemalloc.start()
            run()
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
        rows[name] = r | {"bytes": size, "tracemalloc_peak_mb": peak / 2**20}
    n = len(plan.arms["left"].t)
    print(f"robot writers: one UR5e arm, {minutes:g} min, {n:,} plan samples at 3 ms, 8 ms streams "
          f"of {int(minutes * 60 / 0.008) + 1:,} rows, median of {repeats}")
    print(f"{'case':28s} {'wall s':>8s} {'CPU s':>8s} {'MB':>9s} {'peak MB':>9s}")
    for name, r in rows.items():
        print(f"{name:28s} {r['wall_s']:8.3f} {r['cpu_s']:8.3f} {r['bytes'] / 1e6:9.2f} "
              f"{r['tracemalloc_peak_mb']:9.1f}")
    out = {"minutes": minutes, "plan_samples": n, "repeats": repeats, "rows": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "export_robot.json").write_text(json.dumps(out, indent=2) + "\n")
    return out


def numfmt_main(minutes: float, repeats: int, plan_path: Path | None = None) -> dict[str, Any]:
    """The goals and CSV writers with the numba formatter and with the numpy one (see --numfmt)."""
    import filecmp
    import os
    import pickle
    from unittest import mock

    from tspbot.export import _traj, rosbag, trajectories
    from tspbot.export._numfmt import _fixed_rows_reference, fixed_rows

    if plan_path is not None:
        with open(plan_path, "rb") as fh:
            plan = pickle.load(fh)  # the caller's own file
        what = f"plan {plan_path.name}"
    else:
        plan = robot_plan(minutes)
        what = f"one UR5e arm, {minutes:g} min"
    writers: dict[str, Callable[[Path], Any]] = {
        "goals (.json.gz)": lambda d: rosbag.write_goals(plan, d),
        "csv": lambda d: trajectories.write_trajectories(plan, d, formats=("csv",)),
    }
    formatters = {"numpy (before)": _fixed_rows_reference, "numba kernels": fixed_rows}
    fixed_rows([(np.zeros(2), 9), ",", (np.zeros(2, np.int64), None), (np.zeros(2, np.int64), ["\n"])],
               2)  # compile (or load) the kernels outside the timings
    rows: dict[str, dict[str, Any]] = {}
    # as in ``tspbot plan``: every writer takes the arms' streams from one shared resampling, so
    # that the timings are the writers' own work (formatting, JSON, gzip, writing)
    with tempfile.TemporaryDirectory() as tmp, _traj.shared_streams():
        rosbag.write_goals(plan, Path(tmp))  # resample (and check) the streams once, untimed
        for name, write in writers.items():
            outs = {}
            for fname, fmt in formatters.items():
                out = Path(tmp) / f"{len(rows)}"
                out.mkdir()
                spent: list[float] = []  # the formatter's own CPU time, per repeat

                def fmt_timed(*a: Any, fmt: Callable[..., Any] = fmt, spent: list[float] = spent) -> Any:
                    c0 = time.process_time()
                    try:
                        return fmt(*a)
                    finally:
                        spent[-1] += time.process_time() - c0

                def run(w: Callable[[Path], Any] = write, o: Path = out, spent: list[float] = spent) -> None:
                    spent.append(0.0)
                    w(o)

                with mock.patch.object(rosbag, "fixed_rows", fmt_timed), \
                        mock.patch.object(trajectories, "fixed_rows", fmt_timed):
                    rows[f"{name}, {fname}"] = r = timed(run, repeats)
                r["formatter_cpu_s"] = statistics.median(spent)
                r["bytes"] = sum(f.stat().st_size for f in out.iterdir())
                outs[fname] = out
            a, b = outs.values()
            same = all(filecmp.cmp(f, b / f.name, shallow=False) for f in a.iterdir())
            after = rows[f"{name}, numba kernels"]
            before = rows[f"{name}, numpy (before)"]
            after["identical_bytes"] = same
            after["wall_ratio_vs_before"] = after["wall_s"] / before["wall_s"]
            after["cpu_ratio_vs_before"] = after["cpu_s"] / before["cpu_s"]
            after["formatter_cpu_ratio_vs_before"] = (after["formatter_cpu_s"]
                                                      / before["formatter_cpu_s"])
    load = os.getloadavg()
    print(f"robot writers' number formatter: {what}, median of {repeats}, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"{'case':36s} {'wall s':>7s} {'CPU s':>7s} {'fmt CPU s':>9s} {'MB':>7s} {'CPU ratio':>9s} "
          f"{'fmt ratio':>9s} {'same bytes':>10s}")
    for name, r in rows.items():
        cr, fr = r.get("cpu_ratio_vs_before"), r.get("formatter_cpu_ratio_vs_before")
        print(f"{name:36s} {r['wall_s']:7.3f} {r['cpu_s']:7.3f} {r['formatter_cpu_s']:9.3f} "
              f"{r['bytes'] / 1e6:7.2f} {(f'{cr:.2f}x' if cr else '-'):>9s} "
              f"{(f'{fr:.3f}x' if fr else '-'):>9s} {r.get('identical_bytes', '-')!s:>10s}")
    out = {"what": what, "repeats": repeats, "loadavg": load, "rows": rows}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "export_numfmt.json").write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
