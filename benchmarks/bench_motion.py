"""Benchmark of the motion stage: trajectory timing speed/quality and the drawing-time estimate.

1. Timing of UR5e joint paths (IK of a 1 mm-spaced pen path) with 10k and 100k waypoints:
   ``toppra`` with its grid equal to the waypoints (the baseline), ``toppra`` on a 4x grid, and
   ``tspbot.motion.time_path`` (compiled TOPP, 4x grid, limits verified between grid points). For each:
   CPU and wall seconds (medians), trajectory duration, and the worst velocity / acceleration over the
   limits when the result is sampled densely (8 samples per grid interval, capped at 2M samples).
2. Drawing-time estimate of a Starry-Night-sized job (315 x 250 mm, ~80k points) on the dual UR5e cell at
   20 % speed, through the real pipeline pieces (CMYK separation, weighted point sampling, tours, path
   optimisation, placement, planning, validation), compared with the paper's 124 min; when a piece is
   missing, a synthetic 1 mm-spaced path of the tour length instead.

Run: ``python benchmarks/bench_motion.py [--quick]``; writes ``benchmarks/results/motion.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _timing import timed

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from tspbot.motion import time_path

ROOT = Path(__file__).resolve().parents[1]

PAPER_STARRY_MIN = 124.0


def scribble_mm(length_mm: float, *, seed: int = 0, size=(315.0, 250.0), step_mm: float = 1.0) -> np.ndarray:
    """A smooth random pen path inside the canvas, resampled every ``step_mm``, shape (K, 2) mm."""
    rng = np.random.default_rng(seed)
    n = int(length_mm / step_mm) + 1
    # heading driven by smoothed noise: curvature a few 1/10 mm^-1, like a smoothed tour
    k = np.convolve(rng.normal(0, 0.35, n + 200), np.ones(25) / 25, mode="same")[:n]
    heading = np.cumsum(k * step_mm)
    p = np.empty((n, 2))
    p[0] = (size[0] / 2, size[1] / 2)
    for i in range(1, n):
        q = p[i - 1] + step_mm * np.array([np.cos(heading[i]), np.sin(heading[i])])
        if not (5 < q[0] < size[0] - 5 and 5 < q[1] < size[1] - 5):  # turn back at the border
            heading[i:] += np.pi / 2
            q = p[i - 1] + step_mm * np.array([np.cos(heading[i]), np.sin(heading[i])])
        p[i] = q
    return p


def _ur5e_joint_path(n: int):
    """UR5e joints following a scribble of ``n`` 1 mm steps on the dual-UR5e canvas, and the model."""
    from tspbot.cell import load_cell
    from tspbot.cell.reach import canvas_poses
    from tspbot.robot import load

    cell = load_cell("dual-ur5e")
    spec = cell.robots[0]
    robot = load(spec.model, tcp=spec.tcp_m)
    C = cell.canvas_in_base(spec.name)
    # a 200 x 160 mm patch in the middle of what that arm reaches comfortably
    pts = scribble_mm(n - 1, seed=n, size=(200.0, 160.0))
    pts = pts + np.array([cell.canvas.max_w_mm / 2 - 100.0, 40.0])
    poses = canvas_poses(C, pts)
    q = robot.follow(poses, None, free_yaw=True).q
    return robot, q


def _dense_ratio_ours(tp, vlim, alim, cap=2_000_000):
    m = int(min(8 * len(tp.t), cap))
    ts = np.linspace(0.0, tp.duration, m)
    rv = ra = 0.0
    for chunk in np.array_split(ts, max(1, m // 250_000)):
        _, qd, qdd = tp.evaluate(chunk)
        rv = max(rv, float((np.abs(qd) / vlim).max()))
        ra = max(ra, float((np.abs(qdd) / alim).max()))
    return rv, ra


def _toppra(q, vlim, alim, factor):
    import toppra
    import toppra.algorithm as algo
    from toppra import constraint

    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(ss) > 1e-12])
    ss, q = ss[keep], q[keep]
    path = toppra.SplineInterpolator(ss, q)
    grid = ss if factor == 1 else np.interp(np.arange(factor * (len(ss) - 1) + 1) / factor,
                                            np.arange(len(ss)), ss)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
                       path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory(0, 0), len(grid)


def _dense_ratio_toppra(traj, n_grid, vlim, alim, cap=2_000_000):
    m = int(min(8 * n_grid, cap))
    ts = np.linspace(0.0, traj.duration, m)
    rv = ra = 0.0
    for chunk in np.array_split(ts, max(1, m // 250_000)):
        rv = max(rv, float((np.abs(traj(chunk, 1)) / vlim).max()))
        ra = max(ra, float((np.abs(traj(chunk, 2)) / alim).max()))
    return rv, ra


def bench_timing(sizes: list[int], repeats: int, toppra_fine_max: int) -> list[dict[str, Any]]:
    import toppra

    toppra.setup_logging("WARNING")
    rows = []
    for n in sizes:
        robot, q = _ur5e_joint_path(n)
        vlim, alim = 0.2 * np.asarray(robot.vmax), np.asarray(robot.amax)
        time_path(robot, q[:50])  # compile outside the timing
        methods = [("toppra, grid = waypoints (baseline)", 1), ("toppra, grid 4x", 4), ("time_path, grid 4x", 0)]
        base_cpu = None
        for name, factor in methods:
            if factor == 4 and n > toppra_fine_max:
                continue
            if factor == 0:
                tp, wall, cpu = timed(lambda r=robot, qq=q: time_path(r, qq, speed_scale=0.2, grid_factor=4),
                                      repeats)
                rv, ra = _dense_ratio_ours(tp, vlim, alim)
                dur, grid = tp.duration, tp.stats["grid_points"]
            else:
                (traj, grid), wall, cpu = timed(lambda qq=q, f=factor, v=vlim, a=alim: _toppra(qq, v, a, f), repeats)
                rv, ra = _dense_ratio_toppra(traj, grid, vlim, alim)
                dur = traj.duration
            base_cpu = cpu if base_cpu is None else base_cpu
            rows.append({"waypoints": n, "method": name, "grid_points": int(grid), "cpu_s": cpu, "wall_s": wall,
                         "cpu_vs_baseline": cpu / base_cpu, "duration_s": float(dur),
                         "max_vel_ratio": rv, "max_acc_ratio": ra})
    return rows


def _stipple_weighted(dark: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points drawn with density proportional to ``dark`` (H, W), pixel coordinates, jittered."""
    w = dark.ravel().astype(np.float64)
    w = w / w.sum()
    idx = rng.choice(len(w), size=n, p=w)
    i, j = np.divmod(idx, dark.shape[1])
    return np.column_stack([j + rng.random(n), i + rng.random(n)])


def starry_drawing(n_points: int, tour_s: float, seed: int = 0):
    """A 315 x 250 mm four-pen Drawing of the Starry Night built with the pipeline's pieces."""
    from PIL import Image

    from tspbot.colour import allocate_points, separate
    from tspbot.drawing import Drawing, Layer, Stroke
    from tspbot.path import optimize_path
    from tspbot.tour import solve_tour

    img = Image.open(ROOT / "src" / "tspbot" / "data" / "starry_night_576x448.jpg").convert("RGB")
    rgb = np.asarray(img, dtype=np.float64) / 255.0
    sep = separate(rgb, "cmyk")
    counts = allocate_points(sep, n_points)
    H, W = rgb.shape[:2]
    pad = 2.0  # mm: the smoothed curves may bulge past the point cloud by up to their 0.5 mm bound
    scale = min((315.0 - 2 * pad) / W, (250.0 - 2 * pad) / H)
    rng = np.random.default_rng(seed)
    layers, stats = [], {"points": 0, "tour_mm": 0.0, "kept": 0}
    for pen, ch, k in zip(sep.pens, sep.channels, counts, strict=True):
        if k < 2:
            continue
        pts = _stipple_weighted(ch, int(k), rng) * scale + pad
        tour = solve_tour(pts, time_limit=tour_s, seed=seed, closed=False)
        path = optimize_path(pts[tour.order], d_eps=0.5, kappa_eps=2.0, closed=False, measure=False)
        layers.append(Layer(pen=pen, strokes=[Stroke(points=path.points, beziers=path.beziers)]))
        stats["points"] += int(k)
        stats["tour_mm"] += float(tour.length)
        stats["kept"] += len(path.points)
    return Drawing(W * scale + 2 * pad, H * scale + 2 * pad, layers), stats


def bench_estimate(n_points: int, tour_s: float) -> dict[str, Any]:
    from tspbot.cell import load_cell, place
    from tspbot.motion import plan_motion, validate
    from tspbot.robot import load

    out: dict[str, Any] = {"n_points": n_points}
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        drawing, st = starry_drawing(n_points, tour_s)
        out.update({"source": "pipeline (cmyk, weighted points, tours, optimize_path)", **st})
    except Exception as e:  # any missing/broken pipeline piece: synthetic fallback
        from tspbot.drawing import Drawing, Layer, Pen, Stroke

        length = n_points * 1.0
        pens = [("cyan", "#00ffff"), ("magenta", "#ff00ff"), ("yellow", "#ffff00"), ("black", "#000000")]
        drawing = Drawing(315.0, 250.0, [Layer(Pen(nm, c), [Stroke(scribble_mm(length / 4, seed=i))])
                                         for i, (nm, c) in enumerate(pens)])
        out.update({"source": f"synthetic 1 mm path ({type(e).__name__}: {e})", "tour_mm": length})
    out["drawing_s"] = time.perf_counter() - w0
    cell = load_cell("dual-ur5e")
    c1, w1 = time.process_time(), time.perf_counter()
    placement = place(drawing, cell, canvas=(315.0, 250.0))
    plan = plan_motion(placement, cell, speed_scale=0.2)
    out["plan_cpu_s"] = time.process_time() - c1
    out["plan_wall_s"] = time.perf_counter() - w1
    robots = {aw.name: load(aw.model, tcp=aw.tcp_m) for aw in placement.arms}
    rep = validate(plan, robots, raise_on_error=False)
    draw_s = sum(s.duration for a in plan.arms.values() for s in a.segments if s.kind == "draw")
    pen_mm = sum(float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum()) * 1000 for a in plan.arms.values()
                 for c in a.planned)
    out.update({
        "drawing_min": plan.drawing_min, "total_min": plan.total_min, "other_min": plan.other_min,
        "pen_down_min": draw_s / 60.0, "pen_path_mm": pen_mm, "mean_pen_speed_mm_s": pen_mm / max(draw_s, 1e-9),
        "tool_changes": plan.stats["tool_changes"], "samples": plan.stats["samples"],
        "valid": rep.ok, "violations": rep.violations[:3],
        "max_vel_ratio": max(v.get("max_velocity_ratio", 0) for v in rep.arms.values()),
        "max_acc_ratio": max(v.get("max_accel_ratio", 0) for v in rep.arms.values()),
        "max_deviation_mm": max(v.get("max_deviation_mm", 0) for v in rep.arms.values()),
        "paper_min": PAPER_STARRY_MIN, "ratio_vs_paper": plan.total_min / PAPER_STARRY_MIN,
        "total_cpu_s": time.process_time() - c0,
    })
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (under a minute)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "motion.json")
    ap.add_argument("--only", choices=["timing", "estimate"], default=None, help="run one part only")
    args = ap.parse_args(argv)
    if args.quick:
        sizes, repeats, fine_max, n_points, tour_s = [10_000], 3, 10_000, 2_000, 0.5
    else:
        sizes, repeats, fine_max, n_points, tour_s = [10_000, 100_000], 3, 100_000, 80_000, 5.0
    result: dict[str, Any] = {"quick": args.quick, "cpu_count": os.cpu_count()}
    rows = bench_timing(sizes, repeats, fine_max) if args.only in (None, "timing") else []
    result["timing"] = rows
    print(f"{'waypoints':>9} {'method':<37} {'grid':>8} {'CPU s':>7} {'wall s':>7} {'CPU/base':>8} "
          f"{'dur s':>8} {'v/vmax':>7} {'a/amax':>7}")
    for r in rows:
        print(f"{r['waypoints']:>9} {r['method']:<37} {r['grid_points']:>8} {r['cpu_s']:>7.3f} {r['wall_s']:>7.3f} "
              f"{r['cpu_vs_baseline']:>8.2f} {r['duration_s']:>8.2f} {r['max_vel_ratio']:>7.3f} "
              f"{r['max_acc_ratio']:>7.3f}")
    if args.only == "timing":
        _write(args.out, result)
        return result
    est = bench_estimate(n_points, tour_s)
    result["estimate"] = est
    print(f"\nStarry-Night-sized job (315 x 250 mm, {est['n_points']} points, dual UR5e, 20 % speed), "
          f"source: {est['source']}")
    print("  drawing min per layer: " + ", ".join(f"{k} {v:.1f}" for k, v in est["drawing_min"].items()))
    print(f"  total {est['total_min']:.1f} min (pen down {est['pen_down_min']:.1f}, other {est['other_min']:.1f}); "
          f"paper {PAPER_STARRY_MIN:.0f} min; ratio {est['ratio_vs_paper']:.2f}")
    print(f"  pen path {est['pen_path_mm'] / 1000:.1f} m at {est['mean_pen_speed_mm_s']:.1f} mm/s mean; "
          f"{est['tool_changes']} tool changes; valid {est['valid']} "
          f"(v {est['max_vel_ratio']:.3f}, a {est['max_acc_ratio']:.3f}, dev {est['max_deviation_mm']:.3f} mm)")
    print(f"  planning {est['plan_cpu_s']:.1f} s CPU / {est['plan_wall_s']:.1f} s wall; "
          f"drawing built in {est['drawing_s']:.1f} s")
    _write(args.out, result)
    return result


def _write(out: Path, result: dict) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2, default=float))
    os.replace(tmp, out)


if __name__ == "__main__":
    main()
