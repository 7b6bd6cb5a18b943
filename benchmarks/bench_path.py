"""Benchmark of the path stage: RDP simplification and the curvature-bounded Bézier spline.

Usage: ``python benchmarks/bench_path.py [--quick] [--repeats N] [--points N] [--tour-source S]
[--baseline DIR]`` (``S``: ``auto``, ``synthetic`` or a saved ``.npy`` tour; ``DIR``: a copy of an
earlier ``src/tspbot/path`` package, run in a subprocess on the same tour as the baseline)

A stipple tour (``tspbot.tour`` on ~1 mm spaced stipples when it is importable and works, else the
synthetic generator of ``tests/path/_tourgen.py``) goes through ``simplify`` and ``smooth`` with the
paper's parameters (d_eps = 0.5 mm, kappa_eps = 2 /mm, max_deviation = 0.5 mm). Baselines in the same run:
shapely's Douglas-Peucker and, when installed, the ``simplification`` package for the RDP step; with
``--baseline``, an earlier version of the whole stage. Medians over the repeats; CPU is
``time.process_time``. Every version's output is measured by the same code here: curvature over the
sampled curve (257 samples per segment), deviation both ways (curve samples to the polyline, polyline
vertices to the curve; max, p99 and share beyond the limit) against the simplified polyline with
``max_deviation`` and against the tour with ``d_eps + max_deviation``, and crossings (tour, simplified,
curve). Figures go to ``benchmarks/results/path.json`` (``path_quick.json`` with ``--quick``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from _timing import timed

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "path"))

from _tourgen import stipple_points, stipple_tour

ROOT = Path(__file__).resolve().parents[1]


def _load_baseline(directory: str) -> None:
    """Make the package copy in ``directory`` importable as ``tspbot.path`` (worker process only)."""
    import tspbot  # noqa: F401  # the parent package, so that ``tspbot.errors`` etc. resolve

    init = Path(directory) / "__init__.py"
    spec = importlib.util.spec_from_file_location("tspbot.path", init,
                                                  submodule_search_locations=[str(init.parent)])
    if spec is None or spec.loader is None:
        raise SystemExit(f"no package at {directory}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["tspbot.path"] = mod
    spec.loader.exec_module(mod)


def _run_stage(tour: np.ndarray, d_eps: float, kappa: float, repeats: int) -> dict:
    """Time simplify, smooth and both steps with whatever ``tspbot.path`` is imported; keep the output."""
    from tspbot.path import optimize_path, simplify, smooth

    optimize_path(tour[:300], d_eps=d_eps, kappa_eps=kappa)  # numba compilation or cache load
    try:
        kept, w_rdp, c_rdp = timed(lambda: simplify(tour, d_eps, preserve_topology=True), repeats)
    except TypeError:  # a version without the option
        kept, w_rdp, c_rdp = timed(lambda: simplify(tour, d_eps), repeats)
    simp = tour[kept]
    _, w_sm, c_sm = timed(lambda: smooth(simp, kappa), repeats)
    res, w_both, c_both = timed(lambda: optimize_path(tour, d_eps=d_eps, kappa_eps=kappa,
                                                       measure=False), repeats)
    _, w_meas, c_meas = timed(lambda: optimize_path(tour, d_eps=d_eps, kappa_eps=kappa), 1)
    return {"timing": {"rdp_wall_s": w_rdp, "rdp_cpu_s": c_rdp, "smooth_wall_s": w_sm,
                       "smooth_cpu_s": c_sm, "both_wall_s": w_both, "both_cpu_s": c_both,
                       "both_measured_wall_s": w_meas, "both_measured_cpu_s": c_meas},
            "kept": np.asarray(res.kept_indices), "beziers": np.asarray(res.beziers),
            "stats": {k: v for k, v in res.stats.items() if isinstance(v, (int, float, type(None)))}}


def _worker(argv: list[str]) -> None:
    """Subprocess entry: run a baseline package copy on a saved tour, write its output to a .npz."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline-worker", required=True)
    ap.add_argument("--tour-file", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--d-eps", type=float, required=True)
    ap.add_argument("--kappa-eps", type=float, required=True)
    ap.add_argument("--repeats", type=int, required=True)
    a = ap.parse_args(argv)
    _load_baseline(a.baseline_worker)
    r = _run_stage(np.load(a.tour_file), a.d_eps, a.kappa_eps, a.repeats)
    np.savez(a.out, kept=r["kept"], beziers=r["beziers"],
             meta=json.dumps({"timing": r["timing"], "stats": r["stats"]}))


def _run_baseline(directory: str, tour: np.ndarray, d_eps: float, kappa: float, repeats: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tf, of = os.path.join(tmp, "tour.npy"), os.path.join(tmp, "out.npz")
        np.save(tf, tour)
        subprocess.run([sys.executable, __file__, "--baseline-worker", directory, "--tour-file", tf,
                        "--out", of, "--d-eps", str(d_eps), "--kappa-eps", str(kappa),
                        "--repeats", str(repeats)], check=True)
        z = np.load(of)
        meta = json.loads(str(z["meta"]))
        return {"timing": meta["timing"], "stats": meta["stats"], "kept": z["kept"],
                "beziers": z["beziers"]}


def _new_crossings(p: np.ndarray, kept: np.ndarray) -> int:
    """Crossings of the simplified open polyline that no crossing of the tour within those spans explains."""
    from tspbot.path._geom import crossing_pairs, polyline_segments

    tp = crossing_pairs(polyline_segments(p), 1.0, True)
    sp = crossing_pairs(polyline_segments(p[kept]), 1.0, True)
    span = np.sort(np.searchsorted(kept, tp, side="right") - 1, axis=1)
    own = set(map(tuple, span.tolist()))
    return sum(tuple(x) not in own for x in sp.tolist())


def _quality(tour: np.ndarray, kept: np.ndarray, bz: np.ndarray, d_eps: float, kappa: float,
             dmax: float) -> dict:
    """The same measurement for every version (this checkout's compiled kernels)."""
    from tspbot.path import count_crossings, max_curvature, sample_chain
    from tspbot.path._geom import polyline_segments
    from tspbot.path.smooth import deviation_figures

    km = max_curvature(bz, samples=256)
    simp = tour[kept]
    fs = deviation_figures(bz, simp, False, dmax, step=0.1)
    ft = deviation_figures(bz, tour, False, d_eps + dmax, step=0.1)
    curve = sample_chain(bz, 0.1)
    out: dict[str, Any] = {
        "points_after": len(kept), "segments": len(bz),
        "max_curvature_per_mm": float(km.max()),
        "p99_segment_curvature_per_mm": float(np.percentile(km, 99)),
        "segments_over_kappa_share": float(np.mean(km > kappa)),
    }
    out.update({f"simplified_{k}": v for k, v in fs.items()})
    out.update({f"tour_{k}": v for k, v in ft.items()})
    out["rdp_new_crossings"] = _new_crossings(tour, kept)
    out["crossings_tour"] = count_crossings(polyline_segments(tour), chain=True)
    out["crossings_simplified"] = count_crossings(polyline_segments(simp), chain=True)
    out["crossings_curve"] = count_crossings(polyline_segments(curve), chain=True)
    return out


def _tour(n: int, width: float, height: float, seed: int, source: str = "auto") -> tuple[np.ndarray, str]:
    if source not in ("auto", "synthetic"):  # a saved (N, 2) tour in mm (.npy)
        return np.ascontiguousarray(np.load(source), dtype=np.float64), f"file {source}"
    synthetic = "Hilbert curve + windowed 2-opt (tests/path/_tourgen.py)"
    if source == "synthetic":
        return stipple_tour(n, width, height, seed=seed), synthetic
    try:
        from tspbot.tour import solve_tour  # type: ignore[attr-defined]

        pts = stipple_points(n, width, height, seed=seed)
        res = solve_tour(pts, time_limit=5.0, seed=seed, closed=False)
        return np.ascontiguousarray(pts[res.order]), "tspbot.tour.solve_tour (5 s)"
    except Exception:  # not written yet, or failing: the self-contained generator
        return stipple_tour(n, width, height, seed=seed), synthetic


def main(argv: list[str] | None = None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    if "--baseline-worker" in argv:
        _worker(argv)
        return {}
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20k points (< 60 s)")
    ap.add_argument("--points", type=int, default=None, help="tour size (default 100k, quick 20k)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--d-eps", type=float, default=0.5, help="RDP tolerance in mm (paper: 0.5)")
    ap.add_argument("--kappa-eps", type=float, default=2.0, help="curvature bound in 1/mm (paper: 2.0)")
    ap.add_argument("--tour-source", default="auto",
                    help="auto: tspbot.tour when it works, else the synthetic generator; synthetic; or the "
                         "path of a saved (N, 2) tour in mm (.npy), to compare implementations on one tour")
    ap.add_argument("--baseline", default=os.environ.get("TSPBOT_PATH_BASELINE"),
                    help="directory holding a copy of an earlier tspbot/path package to compare with "
                         "(default: $TSPBOT_PATH_BASELINE; skipped when unset or missing)")
    args = ap.parse_args(argv)
    n = args.points or (20_000 if args.quick else 100_000)
    # 315 x 250 mm canvas at 100k points; smaller tours keep the same ~1 mm spacing.
    scale = np.sqrt(n / 100_000)
    width, height = 315.0 * scale, 250.0 * scale
    tour, source = _tour(n, width, height, seed=0, source=args.tour_source)
    steps = np.hypot(*np.diff(tour, axis=0).T)
    d_eps, kappa, dmax = args.d_eps, args.kappa_eps, 0.5

    runs = {"current": _run_stage(tour, d_eps, kappa, args.repeats)}
    if args.baseline and (Path(args.baseline) / "__init__.py").is_file():
        runs["baseline"] = _run_baseline(args.baseline, tour, d_eps, kappa, args.repeats)
    elif args.baseline:
        print(f"baseline {args.baseline}: no package there, skipped")

    import shapely

    line = shapely.LineString(tour)
    shp, w_shp, c_shp = timed(lambda: shapely.simplify(line, d_eps, preserve_topology=False),
                               args.repeats)
    rdp_baselines = {"shapely": {"wall_s": w_shp, "cpu_s": c_shp, "points_after": len(shp.coords)}}
    try:
        from simplification.cutil import simplify_coords  # type: ignore[import-not-found]

        sc, w_sc, c_sc = timed(lambda: np.asarray(simplify_coords(tour, d_eps)), args.repeats)
        rdp_baselines["simplification"] = {"wall_s": w_sc, "cpu_s": c_sc, "points_after": len(sc)}
    except ImportError:
        pass

    out: dict[str, Any] = {
        "tour": {"source": source, "points": len(tour), "canvas_mm": [width, height],
                 "mean_step_mm": float(steps.mean()), "median_step_mm": float(np.median(steps))},
        "params": {"d_eps_mm": d_eps, "kappa_eps_per_mm": kappa, "max_deviation_mm": dmax,
                   "repeats": args.repeats, "baseline": args.baseline if "baseline" in runs else None},
        "baselines_rdp": rdp_baselines,
    }
    for name, r in runs.items():
        out[name] = {"timing": r["timing"],
                     "quality": _quality(tour, r["kept"], r["beziers"], d_eps, kappa, dmax),
                     "stats": r["stats"]}

    def ratio(a: float, b: float) -> float:
        return a / b if b > 0 else float("nan")

    print(f"tour: {len(tour)} points on {width:.0f} x {height:.0f} mm, mean step {steps.mean():.2f} mm "
          f"({source}); medians of {args.repeats}")
    names = list(runs)
    print(f"{'step (CPU s / wall s)':<30}" + "".join(f"{nm:>22}" for nm in names)
          + ("" if len(names) < 2 else f"{'CPU current/baseline':>22}"))
    for key, label in (("rdp", "RDP (topology-preserving)"), ("smooth", "smooth"),
                       ("both", "both steps (measure=False)"), ("both_measured", "both, with measurement")):
        cells = [f"{out[nm]['timing'][key + '_cpu_s']:.3f} / {out[nm]['timing'][key + '_wall_s']:.3f}"
                 for nm in names]
        line_ = f"{label:<30}" + "".join(f"{c:>22}" for c in cells)
        if len(names) == 2:
            cur, base = (out[nm]["timing"][key + "_cpu_s"] for nm in ("current", "baseline"))
            line_ += f"{ratio(cur, base):>22.3f}"
        print(line_)
    for nm, b in rdp_baselines.items():
        print(f"{'RDP ' + nm:<30}{b['cpu_s']:>13.4f} / {b['wall_s']:.4f}   ({b['points_after']} points)")
    print(f"{'quality':<40}" + "".join(f"{nm:>14}" for nm in names))
    for k in out["current"]["quality"]:
        vals = [out[nm]["quality"][k] for nm in names]
        print(f"{k:<40}" + "".join(f"{v:>14.4g}" if isinstance(v, float) else f"{v!s:>14}" for v in vals))
    dest = ROOT / "benchmarks" / "results" / ("path_quick.json" if args.quick else "path.json")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    tmp.replace(dest)
    return out


if __name__ == "__main__":
    main()
