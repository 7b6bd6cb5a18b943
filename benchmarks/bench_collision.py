"""Collision gate benchmark: a dual-arm timeline of a million samples through the whole check.

Run ``python benchmarks/bench_collision.py [--quick]``; figures go to ``benchmarks/results/collision.json``.

The timeline is a real ``dual-ur5e`` plan (a small two-pen drawing, both arms working in turn) sampled on
the gate's 10 ms grid and repeated to ``--samples`` samples per arm: forward kinematics of every capsule,
the motion bound between samples, self, environment and arm-arm pairs, with the cell's boxes (table,
docks, dock pens). The baseline, timed in the same process on the same arrays, is the arm-arm pair
kernel without its bounding-sphere pruning (``pairs_min_noprune``): every one of the 144 capsule pairs
exact at every sample.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import timed  # noqa: E402


def _timelines(n: int):
    from tspbot import robot as robot_mod
    from tspbot.cell import load_cell, place
    from tspbot.collision import collision_model, plan_timelines
    from tspbot.collision.check import ArmTimeline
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
    model = collision_model(cell, robots)
    tls = plan_timelines(plan, cell, robots, model)
    reps = int(np.ceil(n / len(tls[0].t)))
    out = []
    for tl in tls:
        pts = np.ascontiguousarray(np.tile(tl.points, (reps, 1, 1, 1))[:n])
        infl = np.ascontiguousarray(np.tile(tl.inflation, (reps, 1))[:n])
        ctx = np.tile(tl.context, reps)[:n]
        out.append(ArmTimeline(tl.arm, tl.bodies, np.arange(n) * 0.01, pts, infl, ctx))
    return cell, plan, robots, model, out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--quick", action="store_true", help="200,000 samples per arm instead of 1,000,000"
    )
    ap.add_argument("--samples", type=int, default=None, help="samples per arm (default 1,000,000)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--out", default=str(Path(__file__).resolve().parent / "results" / "collision.json")
    )
    args = ap.parse_args(argv)
    n = args.samples or (200_000 if args.quick else 1_000_000)
    from tspbot.collision import _fk, _kernels, check_timelines
    from tspbot.collision.check import chain_arrays, motion_bound

    cell, plan, robots, model, tls = _timelines(n)
    # warm the compiled kernels on a small slice
    small = [
        type(t)(t.arm, t.bodies, t.t[:1000], t.points[:1000], t.inflation[:1000], t.context[:1000])
        for t in tls
    ]
    check_timelines(model, small)
    rep, wall, cpu = timed(lambda: check_timelines(model, tls), args.repeats)
    # the kinematics part: capsule end points and motion bounds of both arms from joint samples
    qs = {}
    for tl in tls:
        tr = plan.arms[tl.arm]
        q = np.tile(np.asarray(tr.q), (int(np.ceil(n / len(tr.q))), 1))[:n]
        qs[tl.arm] = np.ascontiguousarray(q)

    def kin():
        for tl in tls:
            rob, b = robots[tl.arm], tl.bodies
            pre, axes, tip = chain_arrays(rob)
            P = _fk.capsule_points(
                qs[tl.arm],
                pre,
                axes,
                tip,
                model.bases[tl.arm][None].copy(),
                np.zeros(n, np.int64),
                b.frames.astype(np.int64),
                np.ascontiguousarray(b.local),
            )
            motion_bound(b, P, qs[tl.arm])

    kin()
    _, kwall, kcpu = timed(kin, args.repeats)
    A, B = tls
    pairs = np.array(
        [(x, y) for x in range(len(A.bodies.capsules)) for y in range(len(B.bodies.capsules))],
        np.int64,
    )

    def arm_arm(fn):
        return fn(
            A.points, A.bodies.radius, A.inflation, B.points, B.bodies.radius, B.inflation, pairs
        )

    arm_arm(_kernels.pairs_min)
    arm_arm(_kernels.pairs_min_noprune)
    d_fast, fwall, fcpu = timed(lambda: arm_arm(_kernels.pairs_min), args.repeats)
    d_slow, swall, scpu = timed(lambda: arm_arm(_kernels.pairs_min_noprune), args.repeats)
    assert np.allclose(d_fast[0], d_slow[0])
    res = {
        "samples_per_arm": n,
        "arms": 2,
        "pairs_arm_arm": int(len(pairs)),
        "check_wall_s": wall,
        "check_cpu_s": cpu,
        "kinematics_wall_s": kwall,
        "kinematics_cpu_s": kcpu,
        "gate_plus_kinematics_cpu_s": cpu + kcpu,
        "arm_arm_wall_s": fwall,
        "arm_arm_cpu_s": fcpu,
        "baseline_arm_arm_noprune_wall_s": swall,
        "baseline_arm_arm_noprune_cpu_s": scpu,
        "speedup_vs_noprune_wall": swall / fwall,
        "min_distance_mm": {k: (v or {}).get("min_mm") for k, v in rep.classes.items()},
    }
    print(f"collision gate, {n:,} samples x 2 arms (median of {args.repeats}):")
    print(f"  check (self + environment + arm-arm)  wall {wall:6.2f} s  CPU {cpu:6.2f} s")
    print(f"  kinematics (capsules + motion bound)  wall {kwall:6.2f} s  CPU {kcpu:6.2f} s")
    print(
        f"  total                                  wall {wall + kwall:6.2f} s  CPU {cpu + kcpu:6.2f} s"
    )
    print(
        f"  arm-arm pairs: pruned {fwall:.2f} s wall ({fcpu:.2f} CPU) vs baseline without pruning "
        f"{swall:.2f} s ({scpu:.2f} CPU): x{swall / fwall:.1f}"
    )
    print(f"  min distances (mm): {res['min_distance_mm']}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
