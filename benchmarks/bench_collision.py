"""Collision gate benchmark: a dual-arm timeline of a million samples through the whole check.

Run ``python -m benchmarks collision [--quick]``; figures go to ``benchmarks/results/collision.json``.

The timeline is a real ``dual-ur5e`` plan (a small two-pen drawing, both arms working in turn) sampled on
the gate's 10 ms grid (joints, base pose, gripper state, tool-change dock per sample) and repeated to
``--samples`` samples per arm. Timed, medians of ``--repeats``, wall and CPU (all threads):

- **streamed gate** (:func:`~tspbot.collision.check.check_samples`, what ``check_plan`` runs): forward
  kinematics of every capsule, the motion bound between samples and the self, environment and arm-arm
  pairs, block by block, from the joint samples to the report;
- **materialised**: the same from whole-timeline arrays, capsule end points and bounds of every sample
  first (``capsule_points`` + ``motion_bound``), then :func:`~tspbot.collision.check_timelines`;
- **baseline, unfused reference** (:func:`~tspbot.collision.check.check_timelines_ref`, one run):
  every allowed pair's exact distance at every sample, one pair at a time, on the materialised arrays;
  about 80 times the streamed gate's CPU, so by default on the first ``--baseline-samples`` samples
  (100,000), with the streamed gate timed on the same slice. The reports must be identical, or the
  run fails;
- **from the plan** (``check_plan`` with the grid step that gives the plan ``--samples`` samples):
  the gate end to end, the Hermite sampling of the trajectories included.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import timed


def _plan():
    from tspbot import robot as robot_mod
    from tspbot.cell import load_cell, place
    from tspbot.collision import collision_model
    from tspbot.drawing import Drawing, Layer, Pen, Stroke
    from tspbot.motion import plan_motion

    a = np.linspace(0, 2 * np.pi, 90)
    layers = [
        Layer(
            Pen(name, "#000000", 0.4),
            [
                Stroke(
                    np.column_stack([30 + 30 * k + 12 * np.cos(a), 30 + 10 * j + 12 * np.sin(a)])
                )
                for j in range(3)
            ],
        )
        for k, name in enumerate(("cyan", "magenta"))
    ]
    d = Drawing(120.0, 100.0, layers)
    cell = load_cell("dual-ur5e")
    pl = place(d, cell, canvas=d.size_mm)
    plan = plan_motion(pl, cell)
    robots = {x.name: robot_mod.load(x.model, tcp=x.tcp_m) for x in pl.arms}
    return cell, plan, robots, collision_model(cell, robots)


def _samples(cell, plan, robots, model, n: int):
    """Each arm's samples on the 10 ms grid, repeated to ``n``."""
    from tspbot.collision.check import DEFAULT_DT, ArmSamples, arm_samples

    t = np.arange(int(np.ceil(plan.duration / DEFAULT_DT)) + 1) * DEFAULT_DT
    reps = int(np.ceil(n / len(t)))

    def tile(x):
        return np.ascontiguousarray(np.tile(x, (reps,) + (1,) * (x.ndim - 1))[:n])

    out = []
    for a, tr in plan.arms.items():
        s = arm_samples(tr, robots[a], model.arms[a], model, list(cell.docks), t,
                        gripper=cell.tool.gripper, base_world=model.bases[a])
        out.append(ArmSamples(tile(s.q), s.bases, tile(s.base_idx), tile(s.fingers), tile(s.pen),
                              tile(s.context), s.cushion, s.riding))
    return out


def _materialise(model, robots, names, samples, t):
    from tspbot.collision import capsule_points
    from tspbot.collision.check import ArmTimeline, _switch_off, motion_bound

    out = []
    for a, s in zip(names, samples, strict=True):
        b = model.arms[a]
        pts = capsule_points(robots[a], b, s.q, s.bases, s.base_idx)
        infl = motion_bound(b, pts, s.q, s.cushion)
        _switch_off(b, infl, s.fingers, s.pen)
        out.append(ArmTimeline(a, b, t, pts, infl, s.context))
    return out


def _same(a, b) -> bool:
    return a.classes == b.classes and a.violations == b.violations


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--quick", action="store_true", help="200,000 samples per arm instead of 1,000,000"
    )
    ap.add_argument("--samples", type=int, default=None, help="samples per arm (default 1,000,000)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true", help="skip the unfused reference")
    ap.add_argument("--baseline-samples", type=int, default=100_000,
                    help="samples per arm of the reference run (default 100,000; 0: all)")
    ap.add_argument(
        "--out", default=str(Path(__file__).resolve().parent / "results" / "collision.json")
    )
    args = ap.parse_args(argv)
    n = args.samples or (200_000 if args.quick else 1_000_000)
    from tspbot.collision import check_plan, check_timelines
    from tspbot.collision.check import check_samples, check_timelines_ref

    cell, plan, robots, model = _plan()
    names = list(plan.arms)
    samples = _samples(cell, plan, robots, model, n)
    t = np.arange(n) * 0.01
    rob = [robots[a] for a in names]
    bod = [model.arms[a] for a in names]
    margin = model.margin_m

    def streamed():
        return check_samples(model, rob, bod, samples, t, margin)

    def materialised():
        return check_timelines(model, _materialise(model, robots, names, samples, t))

    dt_plan = plan.duration / (n - 1)

    def from_plan():
        return check_plan(plan, cell, robots, model=model, dt=dt_plan)

    # compile and warm on a slice
    small = [type(s)(s.q[:1000], s.bases, s.base_idx[:1000], s.fingers[:1000], s.pen[:1000],
                     s.context[:1000], s.cushion, s.riding) for s in samples]
    check_samples(model, rob, bod, small, t[:1000], margin)
    check_timelines(model, _materialise(model, robots, names, small, t[:1000]))
    rep, wall, cpu = timed(streamed, args.repeats)
    rep_m, mwall, mcpu = timed(materialised, args.repeats)
    rep_p, pwall, pcpu = timed(from_plan, args.repeats)
    if not _same(rep, rep_m):
        raise SystemExit("the streamed and the materialised check disagree")
    res = {
        "samples_per_arm": n,
        "arms": len(names),
        "machine_note": "2-core machine shared with other jobs: wall times are contended",
        "streamed_wall_s": wall,
        "streamed_cpu_s": cpu,
        "materialised_wall_s": mwall,
        "materialised_cpu_s": mcpu,
        "from_plan_wall_s": pwall,
        "from_plan_cpu_s": pcpu,
        "from_plan_samples": rep_p.samples,
        "min_distance_mm": {k: (v or {}).get("min_mm") for k, v in rep.classes.items()},
    }
    print(f"collision gate, {n:,} samples x {len(names)} arms (median of {args.repeats}):")
    print(f"  streamed gate (kinematics + bound + pairs)    wall {wall:6.2f} s  CPU {cpu:6.2f} s")
    print(f"  materialised (whole arrays, then the check)   wall {mwall:6.2f} s  CPU {mcpu:6.2f} s")
    print(f"  check_plan end to end ({rep_p.samples:,} samples,"
          f" dt {dt_plan * 1e6:.1f} us)  wall {pwall:6.2f} s  CPU {pcpu:6.2f} s")
    if not args.no_baseline:
        nb = min(n, args.baseline_samples or n)
        part = [type(s)(s.q[:nb], s.bases, s.base_idx[:nb], s.fingers[:nb], s.pen[:nb],
                        s.context[:nb], s.cushion, s.riding) for s in samples]
        rep_s, swall, scpu = timed(lambda: check_samples(model, rob, bod, part, t[:nb], margin), 1)
        tls = _materialise(model, robots, names, part, t[:nb])
        rep_r, rwall, rcpu = timed(lambda: check_timelines_ref(model, tls), 1)
        if not _same(rep_s, rep_r):
            raise SystemExit("the streamed check and the unfused reference disagree")
        res.update(baseline_samples=nb, baseline_reference_wall_s=rwall, baseline_reference_cpu_s=rcpu,
                   baseline_streamed_wall_s=swall, baseline_streamed_cpu_s=scpu)
        print(f"  baseline on {nb:,} samples: unfused reference  wall {rwall:6.2f} s  CPU {rcpu:6.2f} s;"
              f" streamed gate wall {swall:5.2f} s  CPU {scpu:5.2f} s (x{rcpu / scpu:.0f} CPU);"
              " reports identical")
    print(f"  min distances (mm): {res['min_distance_mm']}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
