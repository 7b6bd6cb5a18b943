"""Benchmark of the tour engine on the shared TSPLIB instances.

Usage: ``python benchmarks/bench_tour.py [--quick]``.

For every instance and budget: TSPLIB length, gap to the best known length, crossings, wall and CPU
time, ILS kicks; beside it the baseline measured in the same run (our greedy-edge tour improved by
plain first-improvement 2-opt with neighbour lists and don't-look bits, no kicks) and the ratios.
``--quick``: ml1k and ml10k at 5 s, three seeds (medians). Full: mona-lisa100K, d18512, pla85900,
ml1k, ml10k at 10/30/60 s, one seed. ``--compare-descent`` adds each case with threshold accepting
off (kicks kept only when they do not lengthen the tour, as before) and ``--compare-plain`` without
the Hilbert renumbering, both in the same run. Figures go to ``benchmarks/results/tour.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.tour import _construct, _solver, count_crossings, solve_tour, tsplib
from tspbot.tour import _local_search as ls
from tspbot.tour._solver import warm_up

REPO = Path(__file__).resolve().parents[1]
BEST = {  # best known / optimal TSPLIB lengths (../shared/BENCHMARKS.md, data/tsp/README.md)
    "ml1k": 432_553,
    "ml10k": 1_370_901,
    "d18512": 645_238,
    "pla33810": 66_048_945,
    "pla85900": 142_382_641,
    "mona-lisa100K": 5_757_191,
}


def _shared() -> Path | None:
    env = os.environ.get("TSPBOT_SHARED")
    root = Path(env) if env else REPO / ".." / "shared"
    d = root / "data" / "tsp"
    return d if d.is_dir() else None


def baseline(points: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Greedy edge + plain 2-opt (neighbour lists, don't-look bits). Returns order, wall, CPU."""
    w0, c0 = time.perf_counter(), time.process_time()
    n = points.shape[0]
    x = np.ascontiguousarray(points[:, 0])
    y = np.ascontiguousarray(points[:, 1])
    neigh = _construct.candidate_lists(points, 8)
    tour = _construct.greedy_tour(points, neigh).astype(np.int64)
    pos = np.empty(n, np.int64)
    pos[tour] = np.arange(n)
    q = np.empty(n, np.int64)
    inq = np.zeros(n, np.uint8)
    journal = np.empty((1, 2), np.int64)
    state = np.zeros(ls.STATE_SIZE, np.int64)
    for v in tour:
        ls._push(q, inq, state, v)
    ls.local_search(x, y, neigh, -1, n, tour, pos, q, inq, journal, state)
    return tour, time.perf_counter() - w0, time.process_time() - c0


def run_case(
    name: str,
    inst: tsplib.TsplibInstance,
    budget: float,
    seeds: list[int],
    *,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Solve ``inst`` once per seed with ``budget`` seconds; ``overrides``: engine constants to set
    for the run (``_solver`` module attributes, for A/B variants)."""
    rows = []
    for seed in seeds:
        saved = {k: getattr(_solver, k) for k in overrides or {}}
        try:
            for k, v in (overrides or {}).items():
                setattr(_solver, k, v)
            w0, c0 = time.perf_counter(), time.process_time()
            res = solve_tour(inst.coords, time_limit=budget, seed=seed)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        finally:
            for k, v in saved.items():
                setattr(_solver, k, v)
        length = tsplib.tour_length(inst.coords, res.order, inst.edge_weight_type)
        rows.append(
            {
                "seed": seed,
                "length": length,
                "gap_pct": 100.0 * (length / BEST[name] - 1.0),
                "crossings": count_crossings(inst.coords, res.order),
                "wall_s": wall,
                "cpu_s": cpu,
                "kicks": res.stats.get("kicks", 0),
                "kicks_per_s": res.stats.get("kicks", 0) / max(res.stats.get("kick_s", 0.0), 1e-9),
                "load_avg_1min": os.getloadavg()[0],
                "candidates_s": res.stats.get("candidates_s"),
                "accept_max": res.stats.get("accept_max"),
                "kicks_restored": res.stats.get("kicks_restored"),
                "local_search_gap_pct": 100.0
                * (res.stats.get("local_search_length", length) / BEST[name] - 1.0),
            }
        )
    med = {
        k: statistics.median(r[k] for r in rows)
        for k in ("length", "gap_pct", "wall_s", "cpu_s", "kicks", "kicks_per_s", "load_avg_1min")
    }
    return {
        "instance": name,
        "n": int(inst.coords.shape[0]),
        "budget_s": budget,
        "runs": rows,
        "median": med,
        "max_crossings": max(r["crossings"] for r in rows),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="ml1k and ml10k at 5 s (about a minute)")
    ap.add_argument("--instances", nargs="*", help="override the instance list")
    ap.add_argument("--budgets", nargs="*", type=float, help="override the budgets (s)")
    ap.add_argument(
        "--compare-plain",
        action="store_true",
        help="also run each case without the Hilbert renumbering (the previous engine) for ratios",
    )
    ap.add_argument(
        "--compare-descent",
        action="store_true",
        help="also run each case with threshold accepting off (pure descent, the previous engine)",
    )
    ap.add_argument("--seeds", nargs="*", type=int, help="override the seeds")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "tour.json"))
    args = ap.parse_args(argv)
    data = _shared()
    if data is None:
        print("skipped: ../shared/data/tsp not found (set TSPBOT_SHARED)")
        return {"skipped": "shared data absent"}
    if args.quick:
        names, budgets, seeds = ["ml1k", "ml10k"], [5.0], [0, 1, 2]
    else:
        names, budgets, seeds = (
            ["ml1k", "ml10k", "d18512", "pla85900", "mona-lisa100K"],
            [10.0, 30.0, 60.0],
            [0],
        )
    names = args.instances or names
    budgets = args.budgets or budgets
    seeds = args.seeds or seeds
    t = time.perf_counter()
    compile_s = warm_up()
    results: dict[str, Any] = {
        "mode": "quick" if args.quick else "full",
        "compile_or_cache_load_s": compile_s,
        "cores": os.cpu_count(),
        "cases": [],
        "baseline": {},
    }
    print(f"first-call kernel load/compile: {compile_s:.2f} s (excluded from budgets)")
    hdr = (
        f"{'instance':22s} {'n':>7s} {'budget':>6s} {'gap%':>7s} {'cross':>5s} {'wall s':>7s} {'cpu s':>7s} "
        f"{'kicks':>9s} {'kicks/s':>7s} {'load':>4s} | {'base gap%':>9s} {'base wall':>9s} "
        f"{'base cpu':>8s} | {'len ratio':>9s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for name in names:
        inst = tsplib.read_tsplib(data / f"{name}.tsp")
        order, bw, bc = baseline(inst.coords)
        bl = tsplib.tour_length(inst.coords, order, inst.edge_weight_type)
        base = {
            "length": bl,
            "gap_pct": 100.0 * (bl / BEST[name] - 1.0),
            "wall_s": bw,
            "cpu_s": bc,
            "crossings": count_crossings(inst.coords, order),
        }
        results["baseline"][name] = base
        for budget in budgets:
            variants: list[tuple[str, dict[str, Any]]] = [("", {})]
            if args.compare_plain:
                variants.append((" plain", {"_RENUMBER": False}))
            if args.compare_descent:
                variants.append((" descent", {"_ACCEPT": 0.0}))
            for tag, overrides in variants:
                case = run_case(name, inst, budget, seeds, overrides=overrides)
                case["variant"] = tag.strip() or "default"
                case["renumbered"] = overrides.get("_RENUMBER", True)
                case["length_ratio_vs_baseline"] = case["median"]["length"] / bl
                results["cases"].append(case)
                m = case["median"]
                label = f"{name}{tag}"
                print(
                    f"{label:22s} {case['n']:7d} {budget:6.0f} {m['gap_pct']:7.3f} "
                    f"{case['max_crossings']:5d} {m['wall_s']:7.2f} {m['cpu_s']:7.2f} "
                    f"{int(m['kicks']):9d} {m['kicks_per_s']:7.0f} {m['load_avg_1min']:4.1f} | "
                    f"{base['gap_pct']:9.3f} {bw:9.2f} {bc:8.2f} | "
                    f"{case['length_ratio_vs_baseline']:9.4f}",
                    flush=True,
                )
    results["total_s"] = time.perf_counter() - t
    fsutil.write_json(args.out, results)
    print(f"wrote {args.out} ({results['total_s']:.0f} s)")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
