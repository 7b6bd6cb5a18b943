"""Reproduce the paper's Table I and set our figures beside it.

    python -m benchmarks table1            # Starry Night at the paper's canvas and point count, plus
                                           # skimage images at ~20k / ~80k / ~150k points
    python -m benchmarks table1 --quick    # the same rows at a tenth of the points

Per drawing: canvas, points, stippling s, TSP s, drawing min (the paper's columns) plus colour fidelity,
crossings, max curvature, validator result, and CPU/wall time per stage. Writes
``benchmarks/results/table1.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"

# The paper's Table I (Intel i7; times are sums over colours).
PAPER = {
    "Starry Night": {"canvas": "315 x 250", "points": 81_591, "stipple_s": 32, "tsp_s": 6, "drawing_min": 124,
                     "cell": "dual-ur5e"},
    "Big Ben": {"canvas": "214 x 300", "points": 76_257, "stipple_s": 34, "tsp_s": 11, "drawing_min": 63,
                "cell": "dual-ur5e"},
    "Heart": {"canvas": "400 x 350", "points": 21_664, "stipple_s": 2, "tsp_s": 4, "drawing_min": 61,
              "cell": "mobile-iiwa"},
    "Violet": {"canvas": "850 x 300", "points": 95_155, "stipple_s": 35, "tsp_s": 17, "drawing_min": 585,
               "cell": "mobile-iiwa"},
    "EWU": {"canvas": "3600 x 400", "points": 154_475, "stipple_s": 32, "tsp_s": 43, "drawing_min": 662,
            "cell": "mobile-iiwa"},
}


@dataclass
class Row:
    name: str
    image: Any
    canvas_mm: tuple[float, float]
    points: int
    cell: str
    paper: str | None = None


def _rows(quick: bool) -> list[Row]:
    from skimage import data

    f = 0.1 if quick else 1.0
    sample = resources.files("tspbot") / "data" / "starry_night_576x448.jpg"
    return [
        Row("Starry Night", sample, (315.0, 250.0), int(81_591 * f), "dual-ur5e", "Starry Night"),
        Row("astronaut ~20k", data.astronaut(), (300.0, 300.0), int(20_000 * f), "dual-ur5e", "Heart"),
        Row("coffee ~80k", data.coffee(), (850.0, 300.0), int(80_000 * f), "mobile-iiwa", "Violet"),
        Row("chelsea ~150k", data.chelsea(), (3600.0, 400.0), int(150_000 * f), "mobile-iiwa", "EWU"),
    ]


def run_row(row: Row, *, tsp_time: float | None, plan: bool) -> dict[str, Any]:
    from tspbot.pipeline import ArtOptions, art, plan_drawing

    out: dict[str, Any] = {"name": row.name, "canvas_mm": list(row.canvas_mm), "points_requested": row.points,
                           "cell": row.cell}
    c0, t0 = time.process_time(), time.perf_counter()
    res = art(row.image, ArtOptions(points=row.points, canvas_mm=row.canvas_mm, tsp_time=tsp_time, seed=1))
    out["art_wall_s"] = time.perf_counter() - t0
    out["art_cpu_s"] = time.process_time() - c0
    rep = res.report
    out["points"] = rep["totals"]["points"]
    out["stipple_s"] = rep["totals"]["stipple_s"]
    out["tsp_s"] = rep["totals"]["tsp_s"]
    out["tour_length_m"] = rep["totals"]["tour_length_mm"] / 1000
    out["points_after_simplify"] = rep["totals"]["points_after_simplify"]
    layers = rep["layers"]
    out["max_curvature_per_mm"] = max((la.get("path", {}).get("max_curvature_per_mm", 0.0) for la in layers),
                                      default=0.0)
    out["crossings"] = int(sum(la.get("path", {}).get("crossings_after", 0) for la in layers))
    try:
        from tspbot.colour import color_fidelity, reconstruct

        n = max(1, out["points"])
        h, w = res.image.shape[:2]
        sp = float(np.sqrt(h * w / n))
        out["delta_e_separation"] = color_fidelity(res.image, reconstruct(res.separation.pens,
                                                                          res.separation.channels),
                                                   sigma_px=sp)["delta_e_mean"]
    except Exception as exc:  # a measurement, never a reason to lose the row
        out["delta_e_separation"] = f"n/a ({type(exc).__name__})"
    if plan:
        c0, t0 = time.process_time(), time.perf_counter()
        try:
            pr = plan_drawing(res.drawing, row.cell, speed_scale=0.2, canvas=row.canvas_mm)
            out["plan_wall_s"] = time.perf_counter() - t0
            out["plan_cpu_s"] = time.process_time() - c0
            out["drawing_min"] = pr.report["totals"]["drawing_min"]
            out["validator"] = pr.report.get("validation", {}).get("ok", False)
            out["regions"] = pr.report.get("regions_count", 1)
            coll = pr.report.get("validation", {}).get("collision") or {}
            out["collision_min_mm"] = {k: (v or {}).get("min_mm") for k, v in (coll.get("classes") or {}).items()}
            out["collision_cpu_s"] = coll.get("cpu_s")
        except Exception as exc:
            out["plan_error"] = f"{type(exc).__name__}: {exc}"
    return out


def _fmt(v: Any, spec: str = "") -> str:
    if v is None:
        return "–"
    if isinstance(v, float) and spec:
        return format(v, spec)
    return str(v)


def print_table(rows: list[dict[str, Any]]) -> None:
    hdr = ["drawing", "canvas mm", "points", "stipple s", "TSP s", "drawing min", "paper (pts / st s / TSP s / min)",
           "ΔE sep", "crossings", "max κ /mm", "valid", "closest mm (self / env / arm-arm)", "art CPU s",
           "plan CPU s"]
    print(" | ".join(hdr))
    for r in rows:
        p = PAPER.get(r.get("paper_row") or "")
        pstr = f"{p['points']:,} / {p['stipple_s']} / {p['tsp_s']} / {p['drawing_min']}" if p else "–"
        print(" | ".join([
            r["name"], f"{r['canvas_mm'][0]:.0f} x {r['canvas_mm'][1]:.0f}", f"{r['points']:,}",
            _fmt(r["stipple_s"], ".1f"), _fmt(r["tsp_s"], ".1f"), _fmt(r.get("drawing_min"), ".1f"), pstr,
            _fmt(r.get("delta_e_separation"), ".1f"), _fmt(r.get("crossings")),
            _fmt(r.get("max_curvature_per_mm"), ".2f"), _fmt(r.get("validator", r.get("plan_error"))),
            " / ".join(_fmt(v, ".1f") for v in (r.get("collision_min_mm") or {}).values()) or "–",
            _fmt(r["art_cpu_s"], ".1f"), _fmt(r.get("plan_cpu_s"), ".1f"),
        ]))


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-plan", action="store_true", help="art half only")
    ap.add_argument("--only", default=None, help="run only rows whose name contains this text")
    ap.add_argument("--tsp-time", type=float, default=None,
                    help="TSP budget per drawing (default: the pipeline's, 5 s per 20k points)")
    args = ap.parse_args(argv)
    rows = []
    for row in _rows(args.quick):
        if args.only and args.only.lower() not in row.name.lower():
            continue
        r = run_row(row, tsp_time=args.tsp_time, plan=not args.no_plan)
        r["paper_row"] = row.paper
        rows.append(r)
        print(f"  done {row.name}: {json.dumps({k: v for k, v in r.items() if k != 'name'}, default=str)}",
              flush=True)
    print()
    print_table(rows)
    result = {"quick": args.quick, "rows": rows, "paper": PAPER}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "table1.json").write_text(json.dumps(result, indent=2, default=str))
    return result


if __name__ == "__main__":
    main()
