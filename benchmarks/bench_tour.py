"""Benchmark of the tour engine on the shared TSPLIB instances.

Usage: ``python benchmarks/bench_tour.py [--quick]``.

Generated clustered instances (issue 27, ``benchmarks/_clustered.py``): ``blobs-0.005``,
``blobs-0.02``, ``blobs-0.05`` (20k points in Gaussian blobs of three spreads) and
``stipple-dark2`` (20k LBG stipples of the bundled image at density ~ darkness squared). They have
no known optimum: their gap is to the shortest tour of any method in the run, LKH included when
``--lkh SECONDS`` is given (LKH through the optional ``elkai`` package, academic/non-commercial
licence, a comparison only; Delaunay candidates, 100-iteration ascent, ``TIME_LIMIT`` SECONDS plus
its preprocessing). Their lengths are Euclidean, unrounded. ``--compare-candidates`` adds each case
with the candidate lists of the engine before issue 27 (Delaunay + 5 nearest on every set);
``--compare-schedule`` without the clustered threshold schedule (the "large" one, as before);
``--compare-merge`` as two half-budget kick runs merged by partition crossover, on the sets given
alpha lists only and on every set (both off by default); ``--compare-window`` with the kick window
of 100 tour positions on every set (before the per-schedule windows). See docs/tour-tuning.md.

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

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _clustered  # generated clustered instances, beside this file

REPO = Path(__file__).resolve().parents[1]

BEST = {  # best known / optimal TSPLIB lengths (../shared/BENCHMARKS.md, data/tsp/README.md)
    "ml1k": 432_553,
    "ml10k": 1_370_901,
    "d18512": 645_238,
    "pla33810": 66_048_945,
    "pla85900": 142_382_641,
    "mona-lisa100K": 5_757_191,
}


class _Generated:
    """A generated instance in the shape of :class:`tsplib.TsplibInstance` (coords, metric)."""

    def __init__(self, name: str):
        self.name = name
        self.coords = _clustered.instance(name)
        self.edge_weight_type = "EUC_2D_FLOAT"


def _length(inst, order) -> float:
    if inst.edge_weight_type == "EUC_2D_FLOAT":
        return _solver.path_length(inst.coords, np.asarray(order), True)
    return float(tsplib.tour_length(inst.coords, order, inst.edge_weight_type))


def _gap(name: str, length: float) -> float:
    return 100.0 * (length / BEST[name] - 1.0) if name in BEST else float("nan")


def lkh_reference(points: np.ndarray, seconds: float, seed: int = 1) -> dict[str, Any] | None:
    """LKH (through ``elkai``'s solver entry, if installed) with Delaunay candidates and a time
    limit; a comparison only, never a dependency. Returns order, wall and CPU seconds, or None."""
    try:
        from elkai import _elkai
    except ImportError:
        return None
    n = points.shape[0]
    params = (
        "RUNS = 1\nPROBLEM_FILE = :stdin:\nCANDIDATE_SET_TYPE = DELAUNAY\nINITIAL_PERIOD = 100\n"
        f"MAX_TRIALS = 1000000\nTIME_LIMIT = {seconds}\nSEED = {seed}\nTRACE_LEVEL = 0\n"
    )
    rows = "".join(f"{i + 1} {round(a)} {round(b)}\n" for i, (a, b) in enumerate(points))
    problem = f"TYPE : TSP\nDIMENSION : {n}\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n{rows}"
    w0, c0 = time.perf_counter(), time.process_time()
    order = np.asarray(_elkai.solve_problem(params, problem), dtype=np.int64) - 1
    return {"order": order, "wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0}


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
        length = _length(inst, res.order)
        rows.append(
            {
                "seed": seed,
                "length": length,
                "gap_pct": _gap(name, length),
                "crossings": count_crossings(inst.coords, res.order),
                "wall_s": wall,
                "cpu_s": cpu,
                "kicks": res.stats.get("kicks", 0),
                "kicks_per_s": res.stats.get("kicks", 0) / max(res.stats.get("kick_s", 0.0), 1e-9),
                "load_avg_1min": os.getloadavg()[0],
                "candidates_s": res.stats.get("candidates_s"),
                "accept_max": res.stats.get("accept_max"),
                "kicks_restored": res.stats.get("kicks_restored"),
                "local_search_gap_pct": _gap(name, res.stats.get("local_search_length", length)),
                "candidate_kind": res.stats.get("candidate_kind"),
                "merge_gain": res.stats.get("merge_gain"),
                "accept_schedule": res.stats.get("accept_schedule"),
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
    ap.add_argument(
        "--compare-candidates",
        action="store_true",
        help="also run each case with the candidate lists before issue 27 (Delaunay + nearest)",
    )
    ap.add_argument(
        "--compare-schedule",
        action="store_true",
        help="also run each case without the clustered threshold schedule (issue 27, the one before)",
    )
    ap.add_argument(
        "--compare-merge",
        action="store_true",
        help="also run each case as two merged half runs (alpha-list sets only; every set)",
    )
    ap.add_argument(
        "--compare-window",
        action="store_true",
        help="also run each case with the kick window of 100 positions on every set (as before)",
    )
    ap.add_argument(
        "--lkh",
        type=float,
        default=None,
        metavar="SECONDS",
        help="also run LKH through elkai (if installed; comparison only) on the generated sets",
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
            ["ml1k", "ml10k", "d18512", "pla85900", "mona-lisa100K", *_clustered.NAMES],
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
        generated = name in _clustered.NAMES
        inst = _Generated(name) if generated else tsplib.read_tsplib(data / f"{name}.tsp")
        order, bw, bc = baseline(inst.coords)
        bl = _length(inst, order)
        base = {
            "length": bl,
            "gap_pct": _gap(name, bl),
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
            if args.compare_candidates:
                variants.append((" delaunay", {"_CANDIDATES": "delaunay"}))
            if args.compare_schedule:
                variants.append((" large-schedule", {"_CLUSTERED_SCHEDULE": float("inf")}))
            if args.compare_window:
                variants.append((" window-100", {"_LOCAL": dict.fromkeys(_solver._LOCAL, 100)}))
            if args.compare_merge:
                variants.append((" merged-alpha", {"_MERGE_RUNS_ALPHA": 2}))
                variants.append((" merged", {"_MERGE_RUNS": dict.fromkeys(_solver._SCHEDULES, 2)}))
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
        if generated and args.lkh:
            ref = lkh_reference(inst.coords, args.lkh)
            if ref is not None:
                ll = _length(inst, ref["order"])
                results.setdefault("lkh", {})[name] = {
                    "length": ll,
                    "time_limit_s": args.lkh,
                    "wall_s": ref["wall_s"],
                    "cpu_s": ref["cpu_s"],
                    "crossings": count_crossings(inst.coords, ref["order"]),
                }
                print(
                    f"{name + ' LKH':22s} {inst.coords.shape[0]:7d} {args.lkh:6.0f} {'':>7s} "
                    f"{results['lkh'][name]['crossings']:5d} {ref['wall_s']:7.2f} "
                    f"{ref['cpu_s']:7.2f}  (elkai, academic licence; comparison only)",
                    flush=True,
                )
    # generated sets: gaps to the shortest tour of any method in this run
    refs: dict[str, float] = {}
    for case in results["cases"]:
        if case["instance"] in _clustered.NAMES:
            m = min(r["length"] for r in case["runs"])
            refs[case["instance"]] = min(refs.get(case["instance"], m), m)
    for name, ref in results.get("lkh", {}).items():
        refs[name] = min(refs.get(name, ref["length"]), ref["length"])
    if refs:
        print("generated sets, gap % to the best tour of the run (median over seeds):")
        for case in results["cases"]:
            name = case["instance"]
            if name in refs:
                g = 100.0 * (case["median"]["length"] / refs[name] - 1.0)
                case["gap_to_run_best_pct"] = g
                print(f"  {name + ' ' + case['variant']:30s} {case['budget_s']:5.0f} s  {g:7.3f}")
        for name, ref in results.get("lkh", {}).items():
            ref["gap_to_run_best_pct"] = 100.0 * (ref["length"] / refs[name] - 1.0)
            print(
                f"  {name + ' LKH':30s} {ref['time_limit_s']:5.0f} s  {ref['gap_to_run_best_pct']:7.3f}"
            )
        results["run_best"] = refs
    results["total_s"] = time.perf_counter() - t
    fsutil.write_json(args.out, results)
    print(f"wrote {args.out} ({results['total_s']:.0f} s)")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
