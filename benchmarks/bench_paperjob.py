"""The paper-size job end to end: Starry Night at 81,000 points, ``tspbot art`` then ``tspbot plan``.

    python -m benchmarks paperjob                 # 81,000 points, art once, plan twice
    python -m benchmarks paperjob --quick         # 10,000 points, art and plan once
    python -m benchmarks paperjob --art DIR       # plan an existing art folder only

Issue 26's goal: art then ``plan --cell dual-ur5e`` within 45 s of wall time on 2 cores. Each
command runs as a fresh process (``os.wait4`` gives its own CPU time and peak RSS); the stage times
come from each run's ``report.json`` (art: colour, stippling, tours, paths, write; plan: place,
motion, validate, simulate, write). The load average is printed beside every run: on a shared
machine quote CPU beside wall. Results go to ``benchmarks/results/paperjob.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))
from bench_scale import _outputs, _run  # noqa: E402  (one way of running a child, shared)

RESULTS = HERE / "results"
IMAGE = HERE.parent / "src" / "tspbot" / "data" / "starry_night_576x448.jpg"
GOAL_S = 45.0


def _art_stages(report: dict[str, Any]) -> dict[str, float]:
    layers = report.get("layers", [])
    tot = report.get("totals", {})
    out = {k: round(sum(float(la.get(k, 0.0)) for la in layers), 2)
           for k in ("stipple_s", "tsp_s", "path_s")}
    for k in ("colour_s", "write_s", "wall_s"):
        if k in tot:
            out[k] = round(float(tot[k]), 2)
    return out


def _plan_stages(report: dict[str, Any]) -> dict[str, float]:
    tot = report.get("plan", {}).get("totals", {})
    return {k: round(float(v), 2) for k, v in tot.items() if k.endswith("_s")}


def _row(what: str, run: dict[str, float], stages: dict[str, float], load: tuple[float, ...]) -> dict:
    print(f"{what:5s} wall {run['wall_s']:6.1f} s  CPU {run['cpu_s']:6.1f} s  peak RSS "
          f"{run['peak_rss_mb']:5.0f} MB  load {load[0]:.2f}  stages "
          + ", ".join(f"{k} {v:g}" for k, v in stages.items()), flush=True)
    return {**run, "stages": stages, "load_1min": load[0]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="10,000 points, one plan")
    ap.add_argument("--points", type=int, default=None, help="default 81,000 (10,000 with --quick)")
    ap.add_argument("--repeats", type=int, default=None, help="plan runs (default 2; 1 with --quick)")
    ap.add_argument("--art", type=Path, default=None, help="plan this art folder instead of making one")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keep", type=Path, default=None, help="keep the outputs in this folder")
    args = ap.parse_args(argv)
    points = args.points or (10_000 if args.quick else 81_000)
    repeats = args.repeats or (1 if args.quick else 2)
    tspbot = [sys.executable, "-m", "tspbot.cli"]  # this interpreter's tspbot, not whichever is on PATH
    with tempfile.TemporaryDirectory(prefix="tspbot-paperjob-") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        art_row = None
        art = args.art
        if art is None:
            art = work / "art"
            run = _run([*tspbot, "art", str(IMAGE), "-o", str(art), "--points", str(points),
                        "--seed", str(args.seed), "--canvas", "315x250mm"], work / "art.log")
            report = json.loads((art / "report.json").read_text())
            art_row = _row("art", run, _art_stages(report), os.getloadavg())
        plans = []
        for k in range(repeats):
            out = work / f"plan{k}"
            run = _run([*tspbot, "plan", str(art), "--cell", "dual-ur5e", "-o", str(out)],
                       work / f"plan{k}.log")
            report = json.loads((out / "report.json").read_text())
            plans.append(_row("plan", run, _plan_stages(report), os.getloadavg()))
            plans[-1]["output_bytes"] = _outputs(out)
    med = {k: statistics.median(p[k] for p in plans) for k in ("wall_s", "cpu_s", "peak_rss_mb")}
    total = med["wall_s"] + (art_row["wall_s"] if art_row else 0.0)
    print(f"plan median of {repeats}: wall {med['wall_s']:.1f} s, CPU {med['cpu_s']:.1f} s, peak RSS "
          f"{med['peak_rss_mb']:.0f} MB" + (f"; art + plan wall {total:.1f} s (goal {GOAL_S:g} s)"
                                           if art_row else ""))
    result = {"points": points, "art": art_row, "plans": plans, "plan_median": med,
              "art_plus_plan_wall_s": total if art_row else None, "goal_s": GOAL_S}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "paperjob.json").write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
