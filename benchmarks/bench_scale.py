"""How the whole job grows with the number of points: art and plan, from 10k towards a million.

    python -m benchmarks scale                       # 10k, 20k, 40k, 80k points: art and plan
    python -m benchmarks scale --quick               # 10k and 20k
    python -m benchmarks scale --sizes 10000,150000,1000000 --plan-max 150000

Every size runs ``tspbot art`` and then ``tspbot plan`` as fresh processes (so that peak memory is
each run's own, read from the kernel's rusage of the child), on a mural of the paper's EWU density:
400 mm high on the ``mobile-iiwa`` wall, and as wide as the points need (3600 mm for 150,000 points,
the density of the paper's largest drawing). The image is scikit-image's ``chelsea``.

Printed per size and process: wall and CPU time (user + system), peak RSS, bytes written, and the
stage times that each run's ``report.json`` records (colour, stipple, tour, write; place, motion,
validate, simulate). Then, per figure, its growth exponent ``b`` of ``figure ~ points^b`` (a least
squares fit in log-log over the sizes). Results go to ``benchmarks/results/scale.json``. No time is
asserted; the machine is shared, so quote the CPU figures beside the wall ones.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
#: Points per mm of mural width: the paper's EWU mural, 154,475 points on 3600 x 400 mm.
POINTS_PER_MM = 150_000 / 3600.0
HEIGHT_MM = 400.0


def _run(cmd: list[str], log: Path) -> dict[str, float]:
    """Run ``cmd`` as a child process; its wall and CPU time (s) and peak RSS (MB)."""
    w0 = time.perf_counter()
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - w0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tail = log.read_text(errors="replace")[-2000:]
        raise RuntimeError(f"{' '.join(cmd[:4])} ... failed ({proc.returncode}):\n{tail}")
    return {"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "peak_rss_mb": ru.ru_maxrss / 1024.0}


def _bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _outputs(path: Path) -> dict[str, int]:
    """Bytes per top-level output (folders summed)."""
    return {p.name: (_bytes(p) if p.is_dir() else p.stat().st_size) for p in sorted(path.iterdir())}


def _exponent(sizes: list[int], values: list[float]) -> float | None:
    pts = [(math.log(n), math.log(v)) for n, v in zip(sizes, values, strict=True) if v and v > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def one_size(n: int, work: Path, image: Path, cell: str, plan: bool, seed: int) -> dict[str, Any]:
    width = max(100.0, round(n / POINTS_PER_MM))
    art_dir, plan_dir = work / f"art_{n}", work / f"plan_{n}"
    exe = [sys.executable, "-c", "import sys; from tspbot.cli import main; sys.exit(main())"]
    row: dict[str, Any] = {"points": n, "canvas_mm": [width, HEIGHT_MM]}
    art = _run([*exe, "art", str(image), "-o", str(art_dir), "--points", str(n), "--canvas",
                f"{width:g}x{HEIGHT_MM:g}mm", "--seed", str(seed), "--work-mp",
                f"{min(50.0, max(1.5, n / 100_000)):g}", "-q"], work / f"art_{n}.log")
    rep = json.loads((art_dir / "report.json").read_text())["totals"]
    art.update({k: rep.get(k) for k in ("colour_s", "stipple_s", "tsp_s", "write_s")})
    art["bytes"] = _bytes(art_dir)
    row["art"] = art
    if plan:
        try:
            p = _run([*exe, "plan", str(art_dir), "--cell", cell, "-o", str(plan_dir), "-q"],
                     work / f"plan_{n}.log")
        except RuntimeError as exc:  # a plan the gate refuses: say so, measure the other sizes
            row["plan_error"] = str(exc).splitlines()[-1]
            print(f"   plan refused: {row['plan_error']}", flush=True)
            return row
        prep = json.loads((plan_dir / "report.json").read_text())
        tot = (prep.get("plan") or prep)["totals"]
        p.update({k: tot.get(k) for k in ("place_s", "motion_s", "validate_s", "simulate_s")})
        p["bytes"] = _bytes(plan_dir)
        p["outputs"] = _outputs(plan_dir)
        row["plan"] = p
    return row


FIGURES = {"art": ("wall_s", "cpu_s", "peak_rss_mb", "bytes", "colour_s", "stipple_s", "tsp_s", "write_s"),
           "plan": ("wall_s", "cpu_s", "peak_rss_mb", "bytes", "place_s", "motion_s", "validate_s",
                    "simulate_s")}


def _print(rows: list[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    exps: dict[str, dict[str, float | None]] = {}
    for part, keys in FIGURES.items():
        have = [r for r in rows if part in r]
        if not have:
            continue
        print(f"\n{part}: " + " | ".join(f"{k:>11s}" for k in ("points", *keys)))
        for r in have:
            vals = [r[part].get(k) for k in keys]
            cells = [f"{v / 1e6:9.1f}MB" if k == "bytes" else f"{v:11.1f}" if v is not None else f"{'-':>11s}"
                     for k, v in zip(keys, vals, strict=True)]
            print(f"{'':6s}{r['points']:>11,} | " + " | ".join(cells))
        exps[part] = {k: _exponent([r["points"] for r in have], [r[part].get(k) or 0 for r in have])
                      for k in keys}
        print(f"{'':6s}{'exponent':>11s} | " + " | ".join(
            f"{v:11.2f}" if v is not None else f"{'-':>11s}" for v in exps[part].values()))
    return exps


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="10k and 20k points only")
    ap.add_argument("--sizes", default=None, help="comma-separated point counts (default 10k..80k)")
    ap.add_argument("--plan-max", type=int, default=None,
                    help="plan only sizes up to this many points (default: every size)")
    ap.add_argument("--cell", default="mobile-iiwa")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keep", type=Path, default=None, help="keep the outputs in this folder")
    args = ap.parse_args(argv)
    sizes = ([int(s.replace("_", "")) for s in args.sizes.split(",")] if args.sizes
             else [10_000, 20_000] if args.quick else [10_000, 20_000, 40_000, 80_000])
    from skimage import data, io

    with tempfile.TemporaryDirectory(prefix="tspbot-scale-") as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        image = work / "chelsea.png"
        io.imsave(image, data.chelsea(), check_contrast=False)
        rows = []
        for n in sizes:
            plan = args.plan_max is None or n <= args.plan_max
            print(f"-- {n:,} points{' (art and plan)' if plan else ' (art only)'}", flush=True)
            rows.append(one_size(n, work, image, args.cell, plan, args.seed))
    exps = _print(rows)
    out = {"cell": args.cell, "points_per_mm": POINTS_PER_MM, "height_mm": HEIGHT_MM, "rows": rows,
           "exponents": exps}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scale.json").write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
