"""Benchmark of the cell stage: reachability maps, largest canvases, mobile regions, placement.

Run ``python benchmarks/bench_cell.py [--quick]``; figures go to ``benchmarks/results/cell.json``.
The baseline for the maps is the naive loop that calls ``robot.ik`` once per grid point.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from _timing import timed

from tspbot import fsutil
from tspbot.cell import (
    drawable_canvas,
    largest_canvas,
    load_cell,
    place,
    plan_regions,
    reachability_map,
    reachable_by_ik,
)
from tspbot.geometry import inv_pose
from tspbot.cell._rect import widest_by_height, widest_by_height_ref
from tspbot.cell.canvas import count_base_moves, mobile_reach
from tspbot.cell.reach import canvas_poses, get_robot
from tspbot.drawing import Drawing, Layer, Pen, Stroke


def _baseline_per_point(cell, arm: str, rm, n: int, seed: int = 0) -> tuple[float, float, float]:
    """Naive loop over ik(): wall and CPU seconds per grid point, and agreement with the map."""
    spec = cell.robot(arm)
    rob = get_robot(spec.model, spec.tcp_m)
    pts = rm.centres_mm().reshape(-1, 2)
    idx = np.random.default_rng(seed).choice(len(pts), min(n, len(pts)), replace=False)
    poses = canvas_poses(inv_pose(spec.base) @ cell.canvas.pose, pts[idx])
    w0, c0 = time.perf_counter(), time.process_time()
    ok = reachable_by_ik(rob, poses)
    w, c = time.perf_counter() - w0, time.process_time() - c0
    agree = float(np.mean(ok == rm.masks[arm].ravel()[idx]))
    return w / len(idx), c / len(idx), agree


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and baseline points (< 60 s)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "cell.json"))
    args = ap.parse_args(argv)
    reps = 3 if args.quick else 7
    n_base = 150 if args.quick else 1500
    res: dict[str, Any] = {"quick": bool(args.quick), "maps": {}, "canvas": {}, "mobile": {}, "place": {}}
    dual, mob = load_cell("dual-ur5e"), load_cell("mobile-iiwa")
    reachability_map(dual, resolution_m=0.05)  # load the compiled kernels once
    mobile_reach(mob, 0.05)

    rows = []
    for label, cell, arm, fn in (
        ("ur5e plane 1 cm", dual, "left", lambda: reachability_map(dual, "left", resolution_m=0.01)),
        ("dual ur5e plane 1 cm", dual, "left", lambda: reachability_map(dual, resolution_m=0.01)),
        ("iiwa7 wall 1 cm", mob, "arm", lambda: mobile_reach(mob, 0.01)),
    ):
        rm, w, c = timed(fn, reps)
        cells = rm.shape[0] * rm.shape[1] * len(rm.masks)
        bw, bc, agree = _baseline_per_point(cell, arm, rm, n_base)
        base_w = bw * cells
        res["maps"][label] = {"cells": cells, "wall_s": w, "cpu_s": c, "baseline_wall_s_est": base_w,
                              "baseline_cpu_s_est": bc * cells, "speedup": base_w / w,
                              "baseline_points": n_base, "agreement": agree,
                              "reachable_area_m2": rm.area_m2(rm.union)}
        rows.append((label, cells, w, c, base_w, base_w / w, agree))
    print(f"{'reachability map':24} {'cells':>7} {'wall s':>8} {'cpu s':>8} {'naive ik s':>11} "
          f"{'ratio':>7} {'agree':>6}")
    for r in rows:
        print(f"{r[0]:24} {r[1]:7d} {r[2]:8.3f} {r[3]:8.3f} {r[4]:11.2f} {r[5]:7.0f} {r[6]:6.3f}")
    print("  (naive ik s: the per-point ik() loop timed on", n_base, "random cells, scaled to the grid)")

    rm = reachability_map(dual, resolution_m=0.01)
    m = rm.mask
    _, kw, kc = timed(lambda: widest_by_height(m), reps)
    _, rw, rc = timed(lambda: widest_by_height_ref(m), reps)
    print(f"\nlargest rectangle on {m.shape}: kernel {kw * 1e3:.2f} ms (cpu {kc * 1e3:.2f}), numpy reference "
          f"{rw * 1e3:.1f} ms (cpu {rc * 1e3:.1f}), ratio {rw / kw:.0f}x")
    res["canvas"]["rect_kernel_s"] = kw
    res["canvas"]["rect_reference_s"] = rw
    print(f"\n{'cell / mode':22} {'largest (mm)':>14} {'315:250 (mm)':>14} {'reach m2':>9}")
    for cell in (dual, mob):
        reach = rm if cell is dual else mobile_reach(mob, 0.01)
        for mode in (("shared", "split") if len(cell.robots) > 1 else ("shared",)):
            info = drawable_canvas(cell, mode=mode, reach=reach)
            r = info["rect"]
            msk = reach.mask if mode == "shared" else reach.union
            ra = largest_canvas(msk, aspect=315 / 250, margin_mm=cell.canvas.margin_mm,
                                resolution_mm=reach.resolution_mm, origin_mm=reach.origin_mm)
            res["canvas"][f"{cell.name} {mode}"] = {"largest_mm": r.as_list(), "aspect_315x250_mm": ra.as_list(),
                                                    "reachable_area_m2": info["reachable_area_m2"]}
            print(f"{cell.name + ' ' + mode:22} {r.w:6.0f} x {r.h:<5.0f} {ra.w:6.0f} x {ra.h:<5.0f} "
                  f"{info['reachable_area_m2']:9.3f}")

    print(f"\n{'mobile canvas':22} {'regions':>7} {'base moves':>10} {'region mm':>14} {'wall s':>8} {'cpu s':>8}")
    for w_mm, h_mm in ((3600.0, 400.0), (850.0, 300.0), (400.0, 350.0)):
        regs, wt, ct = timed(lambda w=w_mm, h=h_mm: plan_regions(mob, w, h, resolution_m=0.01), reps)
        r0 = regs[0].rect
        res["mobile"][f"{w_mm:.0f}x{h_mm:.0f}"] = {"regions": len(regs), "base_moves": count_base_moves(regs),
                                                   "region_mm": [r0.w, r0.h], "wall_s": wt, "cpu_s": ct}
        print(f"{w_mm:6.0f} x {h_mm:<13.0f} {len(regs):7d} {count_base_moves(regs):10d} "
              f"{r0.w:6.0f} x {r0.h:<5.0f} {wt:8.3f} {ct:8.3f}")
    cands = np.round(np.arange(0.50, 1.001, 0.05), 3)
    regs, wt, ct = timed(lambda: plan_regions(mob, 3600.0, 400.0, resolution_m=0.01, standoffs_m=cands),
                          max(1, reps // 3))
    d = float(np.dot(regs[0].bases["arm"][:3, 3] - mob.canvas.pose[:3, 3], mob.canvas.normal))
    r0 = regs[0].rect
    res["mobile"]["3600x400 standoff search"] = {"regions": len(regs), "base_moves": count_base_moves(regs),
                                                 "standoff_m": d, "region_mm": [r0.w, r0.h],
                                                 "candidates_m": cands.tolist(), "wall_s": wt, "cpu_s": ct}
    print(f"{'3600 x 400, standoff':22} {len(regs):7d} {count_base_moves(regs):10d} {r0.w:6.0f} x {r0.h:<5.0f} "
          f"{wt:8.3f} {ct:8.3f}  (best standoff {d:.2f} m of {cands[0]:.2f}..{cands[-1]:.2f})")
    print("  (paper: EWU 3600 x 400 in 9 regions, Violet 850 x 300 in 3, Heart 400 x 350 in 1)")

    rng = np.random.default_rng(7)
    layers = [Layer(Pen(f"p{k}", "#000000"), [Stroke(np.cumsum(rng.normal(0, 3, (2000, 2)), axis=0)
                                                     % [315, 250]) for _ in range(5)]) for k in range(4)]
    d = Drawing(315.0, 250.0, layers)
    pl, pw, pc = timed(lambda: place(d, dual, reach=rm, step_mm=1.0), max(1, reps // 2))
    n = pl.report["n_poses"]
    res["place"] = {"n_poses": n, "wall_s": pw, "cpu_s": pc, "poses_per_s": n / pw,
                    "canvas_mm": pl.report["canvas_mm"]}
    print(f"\nplace 315 x 250 drawing on dual-ur5e: {n} poses in {pw:.2f} s (cpu {pc:.2f}), "
          f"{n / pw:,.0f} poses/s, canvas {pl.canvas.w:.0f} x {pl.canvas.h:.0f} mm")
    fsutil.write_json(args.out, res)
    print(f"\nwrote {args.out}")
    return res


if __name__ == "__main__":
    main(sys.argv[1:])
