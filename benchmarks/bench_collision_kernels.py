"""Collision kernels benchmark: capsule-pair timelines and swept-set distances of two arms.

    python benchmarks/bench_collision_kernels.py            # 1,000,000 samples, 3 repeats
    python benchmarks/bench_collision_kernels.py --quick    # 100,000 samples

Two arm-like chains of 9 capsules (UR5e-like link lengths 0.09-0.42 m, radii 0.02-0.075 m) on
bases 1.6 m apart wander smoothly (sums of sinusoids per link direction, each arm leaning towards
the other), so most of the 81 capsule pairs are far apart and the arms come within 5 cm at a few
per cent of the samples. Each capsule carries a random per-sample inflation of up to 2 mm (the
inter-sample motion bound).

Timed: ``pairs_min`` (all 81 pairs per sample) against ``pairs_min_noprune`` (the same kernel with
every exact segment distance computed), both parallel over samples; and ``sets_min`` on two
5,000-sample windows of the two timelines (exact minimum, and the early-stop query ``stop = 0``)
against a brute force over every sample pair (parallel, extrapolated from a subset of A's samples).
Medians of wall and CPU seconds (``time.process_time``, all threads); the results agree exactly
with the baselines or the run fails. Writes ``benchmarks/results/collision_kernels.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numba
import numpy as np
from _timing import timed

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from tspbot.collision._kernels import _capsule_d, pairs_min, pairs_min_noprune, sets_min
from tspbot.fsutil import write_json

RESULTS = Path(__file__).resolve().parent / "results"

LENGTHS = np.array([0.16, 0.14, 0.42, 0.12, 0.39, 0.10, 0.10, 0.09, 0.15])
RADII = np.array([0.075, 0.065, 0.055, 0.05, 0.045, 0.045, 0.045, 0.04, 0.02])


def arm_timeline(T: int, base: np.ndarray, toward: float, *, seed: int) -> np.ndarray:
    """Capsule endpoints (T, 9, 2, 3) m of a chain on ``base`` whose links sweep smoothly.

    The first link is a vertical pedestal; the others point in directions driven by sinusoids of
    random frequency (tens to hundreds of cycles over the timeline), biased towards azimuth
    ``toward`` rad so that the two arms meet now and then.
    """
    rng = np.random.default_rng(seed)
    L = len(LENGTHS)
    out = np.empty((T, L, 2, 3))
    block = 200_000
    f = rng.uniform(20.0, 300.0, (3, L)) / T
    ph = rng.uniform(0.0, 2.0 * np.pi, (3, L))
    for t0 in range(0, T, block):
        t = np.arange(t0, min(T, t0 + block), dtype=float)[:, None]
        # elevation and azimuth of each link; two frequencies so the motion does not repeat
        theta = 0.5 * np.pi + 0.8 * np.sin(2 * np.pi * f[0] * t + ph[0]) \
            + 0.4 * np.sin(2 * np.pi * f[2] * t + ph[2])
        phi = toward + 1.3 * np.sin(2 * np.pi * f[1] * t + ph[1])
        d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
        d[:, 0] = (0.0, 0.0, 1.0)
        ends = base + np.cumsum(d * LENGTHS[:, None], axis=1)
        out[t0 : t0 + len(t), :, 1] = ends
        out[t0 : t0 + len(t), 0, 0] = base
        out[t0 : t0 + len(t), 1:, 0] = ends[:, :-1]
    return out


@numba.njit(cache=True, nogil=True, parallel=True)
def sets_brute(A, ra, ia, B, rb, ib, pairs, n):
    """Least surface distance over A's first ``n`` samples, all of B's, all pairs; no pruning."""
    best = np.full(n, np.inf)
    for i in numba.prange(n):
        for j in range(B.shape[0]):
            for q in range(pairs.shape[0]):
                a, b = pairs[q, 0], pairs[q, 1]
                dd = _capsule_d(A, i, a, B, j, b) - ((ra[a] + ia[i, a]) + (rb[b] + ib[j, b]))
                if dd < best[i]:
                    best[i] = dd
    return best


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="100,000 timeline samples")
    ap.add_argument("--samples", type=int, default=None, help="timeline samples (default 1M)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)

    T = args.samples or (100_000 if args.quick else 1_000_000)
    n_set = 5_000
    n_brute = 100 if args.quick else 400
    A = arm_timeline(T, np.zeros(3), 0.6, seed=1)
    B = arm_timeline(T, np.array([1.6, 0.0, 0.0]), np.pi - 0.6, seed=2)
    rng = np.random.default_rng(3)
    ia = rng.uniform(0.0, 0.002, (T, 9))
    ib = rng.uniform(0.0, 0.002, (T, 9))
    pairs = np.array([(a, b) for a in range(9) for b in range(9)], np.int64)

    # compile or load the numba cache outside the timing
    pairs_min(A[:600], RADII, ia[:600], B[:600], RADII, ib[:600], pairs)
    pairs_min_noprune(A[:600], RADII, ia[:600], B[:600], RADII, ib[:600], pairs)
    (d, _), wall, cpu = timed(lambda: pairs_min(A, RADII, ia, B, RADII, ib, pairs), args.repeats)
    (d0, _), wall0, cpu0 = timed(lambda: pairs_min_noprune(A, RADII, ia, B, RADII, ib, pairs),
                                 args.repeats)
    if not np.array_equal(d, d0):
        raise SystemExit(f"pairs_min differs from the unpruned one by {np.abs(d - d0).max():.3g}")
    # the separations the timeline has: all pairs' distances on a sample of the timeline
    sub = np.linspace(0, T - 1, min(T, 20_000)).astype(np.int64)
    every = np.stack([pairs_min(A[sub], RADII, ia[sub], B[sub], RADII, ib[sub], pairs[q : q + 1])[0]
                      for q in range(len(pairs))], 1)
    sep = {
        "min_distance_m": float(d.min()),
        "median_min_distance_m": float(np.median(d)),
        "samples_below_5cm": float(np.mean(d < 0.05)),
        "samples_in_contact": float(np.mean(d < 0.0)),
        "pairs_below_10cm": float(np.mean(every < 0.10)),
        "pairs_beyond_50cm": float(np.mean(every > 0.50)),
    }
    timeline = {
        "samples": T, "capsules": [9, 9], "pairs": len(pairs),
        "pairs_min": {"wall_s": wall, "cpu_s": cpu, "samples_per_s": T / wall},
        "pairs_min_noprune": {"wall_s": wall0, "cpu_s": cpu0, "samples_per_s": T / wall0},
        "speedup_wall": wall0 / wall, "speedup_cpu": cpu0 / cpu, "separations": sep,
    }

    # two swept sets: A around its closest approach, B over a later window of its own timeline
    t_star = int(np.clip(np.argmin(d), n_set // 2, T - n_set // 2 - 1))
    ja = slice(t_star - n_set // 2, t_star - n_set // 2 + n_set)
    jb0 = int(np.clip(t_star - n_set // 2 + n_set // 4, 0, T - n_set))
    SA, SIA = np.ascontiguousarray(A[ja]), np.ascontiguousarray(ia[ja])
    jb = slice(jb0, jb0 + n_set)
    SB, SIB = np.ascontiguousarray(B[jb]), np.ascontiguousarray(ib[jb])
    sets_min(SA[:40], RADII, SIA[:40], SB[:40], RADII, SIB[:40], pairs, -np.inf)
    sets_brute(SA, RADII, SIA, SB, RADII, SIB, pairs, 2)
    res, swall, scpu = timed(lambda: sets_min(SA, RADII, SIA, SB, RADII, SIB, pairs, -np.inf),
                             args.repeats)
    res0, swall0, scpu0 = timed(lambda: sets_min(SA, RADII, SIA, SB, RADII, SIB, pairs, 0.0),
                                args.repeats)
    brute, bwall, bcpu = timed(lambda: sets_brute(SA, RADII, SIA, SB, RADII, SIB, pairs, n_brute),
                               1)
    # the exact minimum must not exceed the brute force's over its subset, and matches at its sample
    if res[0] > brute.min() + 1e-12:
        raise SystemExit(f"sets_min {res[0]} above the brute force's {brute.min()}")
    if res[1] < n_brute and abs(brute[res[1]] - res[0]) > 1e-12:
        raise SystemExit("sets_min disagrees with the brute force at its own sample")
    scale = n_set / n_brute
    sets = {
        "samples": [n_set, n_set], "pairs": len(pairs),
        "windows": {"a": [ja.start, ja.stop], "b": [jb0, jb0 + n_set]},
        "exact": {"wall_s": swall, "cpu_s": scpu, "d_m": res[0], "i": res[1], "j": res[2],
                  "k": res[3]},
        "stop_0": {"wall_s": swall0, "cpu_s": scpu0, "d_m": res0[0]},
        "brute_force": {"subset_a_samples": n_brute, "subset_wall_s": bwall, "subset_cpu_s": bcpu,
                        "extrapolated_wall_s": bwall * scale, "extrapolated_cpu_s": bcpu * scale},
        "speedup_wall_vs_brute": bwall * scale / swall,
    }
    # other work on the machine shows in wall time (and, on shared cores, in CPU time too)
    results = {"quick": args.quick, "repeats": args.repeats, "threads": numba.get_num_threads(),
               "load_average_1min": os.getloadavg()[0], "pairs_min": timeline, "sets_min": sets}

    print(f"collision kernels, {T} samples x {len(pairs)} capsule pairs, {numba.get_num_threads()} "
          f"threads (median of {args.repeats}; load average {os.getloadavg()[0]:.2f})")
    print(f"{'kernel':<28} {'wall s':>9} {'CPU s':>9} {'samples/s':>12}")
    print(f"{'pairs_min':<28} {wall:9.4f} {cpu:9.4f} {T / wall:12.3e}")
    print(f"{'pairs_min_noprune':<28} {wall0:9.4f} {cpu0:9.4f} {T / wall0:12.3e}")
    print(f"pruning speed-up: {wall0 / wall:.1f}x wall, {cpu0 / cpu:.1f}x CPU; min distance "
          f"{sep['min_distance_m']:.4f} m, median {sep['median_min_distance_m']:.3f} m, "
          f"{100 * sep['samples_below_5cm']:.1f}% of samples below 5 cm, "
          f"{100 * sep['pairs_beyond_50cm']:.0f}% of pair distances beyond 50 cm")
    print(f"sets_min, {n_set} x {n_set} samples x {len(pairs)} pairs:")
    print(f"{'exact (stop = -inf)':<28} {swall:9.4f} {scpu:9.4f}   d = {res[0]:.5f} m")
    print(f"{'early stop (stop = 0)':<28} {swall0:9.4f} {scpu0:9.4f}   d = {res0[0]:.5f} m")
    print(f"{'brute force (extrapolated)':<28} {bwall * scale:9.3f} {bcpu * scale:9.3f}   "
          f"from {n_brute} of A's samples; speed-up {bwall * scale / swall:.0f}x wall")
    out = RESULTS / "collision_kernels.json"
    write_json(out, results)
    print(f"wrote {out}")
    return results


if __name__ == "__main__":
    main()
