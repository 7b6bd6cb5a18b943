"""One entry point for every benchmark.

    python -m benchmarks                 # every stage benchmark, quick mode, then the Table I run (quick)
    python -m benchmarks table1          # the paper's Table I reproduction (full)
    python -m benchmarks tour --quick    # one stage
    python -m benchmarks fidelity        # how much drawings look like their input (issue 25)
    python -m benchmarks params          # the d_eps x kappa_eps study
    python -m benchmarks scale           # art and plan from 10k points towards a million (issue 26)
    python -m benchmarks --list

Each stage benchmark prints its own table (medians, CPU beside wall time, ratios against a baseline run
in the same process) and writes ``benchmarks/results/<stage>.json``.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
STAGES = ["colour", "stipple", "tour", "path", "robot", "cell", "motion", "collision", "export", "fidelity",
          "params", "gui", "viewer", "scale", "paperjob", "table1"]


def _load(stage: str):
    path = HERE / f"bench_{stage}.py"
    if not path.is_file():
        return None
    if str(HERE) not in sys.path:  # the scripts import shared helpers (_timing) as top-level modules
        sys.path.insert(0, str(HERE))
    spec = importlib.util.spec_from_file_location(f"benchmarks.bench_{stage}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("stages", nargs="*", help=f"any of {', '.join(STAGES)} (default: all)")
    ap.add_argument("--quick", action="store_true", help="small instances, about a minute per stage")
    ap.add_argument("--list", action="store_true", help="list the stage benchmarks and exit")
    args, rest = ap.parse_known_args(argv)
    if args.list:
        for s in STAGES:
            print(f"{s:8s} {'present' if (HERE / f'bench_{s}.py').is_file() else 'missing'}")
        return 0
    stages = args.stages or STAGES
    quick = args.quick or not args.stages
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        ap.error(f"unknown stage(s) {', '.join(unknown)}; choose from {', '.join(STAGES)}")
    for s in stages:
        mod = _load(s)
        if mod is None:
            print(f"== {s}: no benchmark file (benchmarks/bench_{s}.py)")
            continue
        print(f"\n== {s} {'(quick)' if quick else ''}")
        t0, c0 = time.perf_counter(), time.process_time()
        mod.main((["--quick"] if quick else []) + rest)
        print(f"== {s} done: wall {time.perf_counter() - t0:.1f} s, CPU {time.process_time() - c0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
