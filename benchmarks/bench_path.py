"""Benchmark of the path stage: RDP simplification and the curvature-bounded Bézier spline.

Usage: ``python benchmarks/bench_path.py [--quick] [--repeats N] [--points N] [--tour-source S]``
(``S``: ``auto``, ``synthetic`` or a saved ``.npy`` tour)

A synthetic stipple tour (jittered grid thinned by a smooth density, ~1 mm spacing, ordered by a Hilbert
curve plus windowed 2-opt; ``tspbot.tour`` is used instead when it is importable and works) goes through
``simplify`` and ``smooth`` with the paper's parameters (d_eps = 0.5 mm, kappa_eps = 2 /mm). Baseline in
the same run: shapely's Douglas-Peucker (``shapely.simplify(preserve_topology=False)``) and, when
installed, the ``simplification`` package. Medians over the repeats; CPU is ``time.process_time``.
Quality: curvature over the sampled curve (257 samples per segment), the share of segments over
``kappa_eps``, the deviation from the tour and the share of the curve beyond 0.5 mm, crossings (tour,
simplified, curve) and the crossings RDP creates with and without topology preservation.
Figures go to ``benchmarks/results/path.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "path"))

from _tourgen import stipple_points, stipple_tour

from tspbot.path import max_curvature, optimize_path, simplify, smooth
from tspbot.path._geom import crossing_pairs, points_to_segments, polyline_segments


def _new_crossings(p: np.ndarray, kept: np.ndarray) -> int:
    """Crossings of the simplified open polyline that no crossing of the tour within those spans explains."""
    tp = crossing_pairs(polyline_segments(p), 1.0, True)
    sp = crossing_pairs(polyline_segments(p[kept]), 1.0, True)
    span = np.sort(np.searchsorted(kept, tp, side="right") - 1, axis=1)
    own = set(map(tuple, span.tolist()))
    return sum(tuple(x) not in own for x in sp.tolist())


def _tour(n: int, width: float, height: float, seed: int, source: str = "auto") -> tuple[np.ndarray, str]:
    if source not in ("auto", "synthetic"):  # a saved (N, 2) tour in mm (.npy)
        return np.ascontiguousarray(np.load(source), dtype=np.float64), f"file {source}"
    if source == "synthetic":
        return stipple_tour(n, width, height, seed=seed), "Hilbert curve + windowed 2-opt (tests/path/_tourgen.py)"
    try:
        from tspbot.tour import solve_tour  # type: ignore[attr-defined]

        pts = stipple_points(n, width, height, seed=seed)
        res = solve_tour(pts, time_limit=5.0, seed=seed, closed=False)
        return np.ascontiguousarray(pts[res.order]), "tspbot.tour.solve_tour (5 s)"
    except Exception:  # noqa: BLE001  # not written yet, or failing: the self-contained generator
        return stipple_tour(n, width, height, seed=seed), "Hilbert curve + windowed 2-opt (tests/path/_tourgen.py)"


def _timed(fn, repeats: int) -> tuple[Any, float, float]:
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpus.append(time.process_time() - c0)
        walls.append(time.perf_counter() - w0)
    return out, statistics.median(walls), statistics.median(cpus)


def _one_sided(points: np.ndarray, poly: np.ndarray) -> float:
    return float(points_to_segments(np.ascontiguousarray(points), polyline_segments(poly), 2.0).max())


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20k points, 3 repeats (< 60 s)")
    ap.add_argument("--points", type=int, default=None, help="tour size (default 100k, quick 20k)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--d-eps", type=float, default=0.5, help="RDP tolerance in mm (paper: 0.5)")
    ap.add_argument("--kappa-eps", type=float, default=2.0, help="curvature bound in 1/mm (paper: 2.0)")
    ap.add_argument("--tour-source", default="auto",
                    help="auto: tspbot.tour when it works, else the synthetic generator; synthetic; or the "
                         "path of a saved (N, 2) tour in mm (.npy), to compare implementations on one tour")
    args = ap.parse_args(argv)
    n = args.points or (20_000 if args.quick else 100_000)
    # 315 x 250 mm canvas at 100k points; smaller tours keep the same ~1 mm spacing.
    scale = np.sqrt(n / 100_000)
    width, height = 315.0 * scale, 250.0 * scale
    tour, source = _tour(n, width, height, seed=0, source=args.tour_source)
    steps = np.hypot(*np.diff(tour, axis=0).T)
    d_eps, kappa = args.d_eps, args.kappa_eps

    # warm-up: numba compilation (or cache load) is not part of the timings
    optimize_path(tour[:300], d_eps=d_eps, kappa_eps=kappa)

    kept, w_rdp, c_rdp = _timed(lambda: simplify(tour, d_eps), args.repeats)
    simp = tour[kept]
    sm, w_sm, c_sm = _timed(lambda: smooth(simp, kappa), args.repeats)
    _, w_both, c_both = _timed(lambda: optimize_path(tour, d_eps=d_eps, kappa_eps=kappa, measure=False),
                                 args.repeats)
    full = optimize_path(tour, d_eps=d_eps, kappa_eps=kappa)
    km = max_curvature(full.beziers)
    try:
        topo = simplify(tour, d_eps, preserve_topology=True)
        rdp_new_topo: int | None = _new_crossings(tour, topo)
    except TypeError:  # an implementation without the option
        rdp_new_topo = None

    import shapely

    line = shapely.LineString(tour)
    shp, w_shp, c_shp = _timed(lambda: shapely.simplify(line, d_eps, preserve_topology=False),
                               args.repeats)
    shp_pts = np.asarray(shp.coords)
    baselines = {
        "shapely": {"wall_s": w_shp, "cpu_s": c_shp, "points_after": len(shp_pts),
                    "max_removed_distance_mm": _one_sided(tour, shp_pts)},
    }
    try:
        from simplification.cutil import simplify_coords  # type: ignore[import-not-found]

        sc, w_sc, c_sc = _timed(lambda: np.asarray(simplify_coords(tour, d_eps)), args.repeats)
        baselines["simplification"] = {"wall_s": w_sc, "cpu_s": c_sc, "points_after": len(sc),
                                       "max_removed_distance_mm": _one_sided(tour, sc)}
    except ImportError:
        pass

    st = full.stats
    out: dict[str, Any] = {
        "tour": {"source": source, "points": len(tour), "canvas_mm": [width, height],
                 "mean_step_mm": float(steps.mean()), "median_step_mm": float(np.median(steps))},
        "params": {"d_eps_mm": d_eps, "kappa_eps_per_mm": kappa, "max_deviation_mm": 0.5,
                   "repeats": args.repeats},
        "rdp": {"wall_s": w_rdp, "cpu_s": c_rdp, "points_after": len(kept),
                "max_removed_distance_mm": _one_sided(tour, simp)},
        "baselines_rdp": baselines,
        "smooth": {"wall_s": w_sm, "cpu_s": c_sm, "segments": len(sm.beziers)},
        "both_steps": {"wall_s": w_both, "cpu_s": c_both},
        "quality": {
            "points_before": st["points_before"], "points_after": st["points_after"],
            "max_deviation_mm": st["max_deviation_mm"],
            "max_deviation_simplified_mm": st["max_deviation_simplified_mm"],
            "deviation_beyond_share": st.get("deviation_beyond_share"),
            "points_beyond_share": st.get("points_beyond_share"),
            "max_curvature_per_mm": st["max_curvature_per_mm"],
            "p99_segment_curvature_per_mm": float(np.percentile(km, 99)),
            "segments_over_kappa_share": float(np.mean(km > kappa)),
            "joints_adjusted_share": st["joints_adjusted_share"],
            "corners_rounded": st["corners_rounded"], "corners_looped": st["corners_looped"],
            "corners_over_curvature": st["corners_over_curvature"],
            "dubins_connections": st.get("dubins_connections"),
            "rdp_new_crossings_plain": _new_crossings(tour, kept),
            "rdp_new_crossings_topology": rdp_new_topo,
            "crossings_before": st["crossings_before"], "crossings_simplified": st["crossings_simplified"],
            "crossings_after": st["crossings_after"],
        },
    }
    ratio = lambda a, b: a / b if b > 0 else float("nan")
    print(f"tour: {len(tour)} points on {width:.0f} x {height:.0f} mm, mean step {steps.mean():.2f} mm "
          f"({source})")
    print(f"{'step':<28}{'wall s':>9}{'CPU s':>9}{'points':>9}{'max dev mm':>12}{'CPU vs shapely':>16}")
    print(f"{'RDP (numba)':<28}{w_rdp:>9.4f}{c_rdp:>9.4f}{len(kept):>9}"
          f"{out['rdp']['max_removed_distance_mm']:>12.3f}{ratio(c_rdp, c_shp):>16.2f}")
    for name, b in baselines.items():
        print(f"{'RDP ' + name:<28}{b['wall_s']:>9.4f}{b['cpu_s']:>9.4f}{b['points_after']:>9}"
              f"{b['max_removed_distance_mm']:>12.3f}{ratio(b['cpu_s'], c_shp):>16.2f}")
    print(f"{'smooth':<28}{w_sm:>9.4f}{c_sm:>9.4f}{len(sm.beziers):>9}")
    print(f"{'both steps (optimize_path)':<28}{w_both:>9.4f}{c_both:>9.4f}")
    q = out["quality"]
    print(f"{'quality':<34}{'value':>12}")
    for k, v in q.items():
        print(f"{k:<34}{v:>12.4g}" if isinstance(v, float) else f"{k:<34}{v!s:>12}")
    dest = ROOT / "benchmarks" / "results" / "path.json"
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    tmp.replace(dest)
    return out


if __name__ == "__main__":
    main()
