"""Stippling benchmark: speed and every metric of BENCHMARKS.md ("Stippling") on astro1024.

Runs, at N = 10k, 50k and 100k (``--quick``: 10k only):

- ``lbg``: :func:`tspbot.stipple.stipple`, the default (weighted LBG on the compiled raster kernel);
- ``wvs``: the same machinery with weighted Lloyd iterations at fixed N;
- ``iid``: i.i.d. sampling proportional to darkness (the quality floor);
- ``ckdtree-lbg`` (10k only): the same LBG rule with plain scipy ``cKDTree`` assignment and
  ``bincount`` moments (the speed baseline the ratios refer to).

Also: blue-noise ``e_low`` on constant grey, tone-ramp error, and (not in ``--quick``) a CMYK image
with 100k points in total through :func:`tspbot.stipple.stipple_channels`. Prints a table (medians
of repeated runs, wall and CPU seconds) and writes ``benchmarks/results/stipple.json``.

Usage: ``python benchmarks/bench_stipple.py [--quick] [--repeat R]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from _timing import timed

from tspbot.stipple import _reference, metrics, stipple, stipple_channels
from tspbot.stipple._core import (
    _TARGET_BIAS,
    available_threads,
    choose_supersample,
    iid_points,
    stratified_points,
)

RESULTS = Path(__file__).resolve().parent / "results" / "stipple.json"
GOAL = {
    "wall_s": 5.0,
    "cpu_s": 8.0,
    "psnr1": 32.0,
    "ssim1": 0.92,
    "count_err": 0.03,
    "lrho_avg": 0.85,
}


def astro1024() -> tuple[np.ndarray, np.ndarray]:
    """``(darkness (1024, 1024), rgb (1024, 1024, 3) in [0, 1])`` of skimage's astronaut, as
    BENCHMARKS.md says."""
    import skimage.data
    from PIL import Image

    img = Image.fromarray(skimage.data.astronaut())
    grey = img.convert("L").resize((1024, 1024), Image.BICUBIC)
    rgb = np.asarray(img.resize((1024, 1024), Image.BICUBIC), dtype=np.float64) / 255.0
    return 1.0 - np.asarray(grey, dtype=np.float64) / 255.0, rgb


def naive_cmyk(rgb: np.ndarray) -> np.ndarray:
    """(4, H, W) textbook CMYK with full black generation; enough to time a four-channel run."""
    k = 1.0 - rgb.max(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        cmy = np.where(k[..., None] < 1.0, (1.0 - rgb - k[..., None]) / (1.0 - k[..., None]), 0.0)
    return np.clip(np.concatenate([np.moveaxis(cmy, 2, 0), k[None]], axis=0), 0.0, 1.0)


def _run(
    name: str, fn: Callable[[], Any], darkness: np.ndarray, n: int, repeat: int
) -> dict[str, Any]:
    walls, cpus = [], []
    res = None
    for _ in range(repeat):
        res, w, c = timed(fn)
        walls.append(w)
        cpus.append(c)
    pts, iters = res if isinstance(res, tuple) else (res.points, res.iterations)
    row: dict[str, Any] = {
        "method": name,
        "N": n,
        "wall_s": statistics.median(walls),
        "cpu_s": statistics.median(cpus),
        "repeats": repeat,
        "iterations": iters,
    }
    row.update(metrics.all_metrics(pts, darkness, n))
    return row


def _ckdtree_lbg(darkness: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, int]:
    sub = choose_supersample(int(np.count_nonzero(darkness)), n, "auto")
    start = stratified_points(darkness, n, np.random.default_rng(seed))
    # same start, sub-sampling and target calibration as stipple(): only the assignment differs
    return _reference.lbg(darkness, start, n, sub=sub, target_bias=_TARGET_BIAS)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 10k only, fewer repeats (< 60 s)")
    ap.add_argument(
        "--repeat", type=int, default=None, help="timed runs per method (median reported)"
    )
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    repeat = args.repeat or (2 if args.quick else 3)
    sizes = [10_000] if args.quick else [10_000, 50_000, 100_000]

    d, rgb = astro1024()
    stipple(d[:32, :32], 20, rng=0)  # compile (or load cached) kernels outside the timings
    stipple(d[:32, :32], 20, method="wvs", rng=0)
    rows: list[dict[str, Any]] = []
    for n in sizes:
        rows.append(_run("lbg", lambda n=n: stipple(d, n, rng=1), d, n, repeat))
        rows.append(_run("wvs", lambda n=n: stipple(d, n, method="wvs", rng=1), d, n, repeat))
        rows.append(
            _run("iid", lambda n=n: (iid_points(d, n, np.random.default_rng(1)), 0), d, n, 1)
        )
        if n == 10_000:
            rows.append(_run("ckdtree-lbg", lambda n=n: _ckdtree_lbg(d, n, 1), d, n, 1))

    # blue noise on constant grey and the tone ramp, at 10 px per point (the supersampled regime)
    grey = np.full((512, 512), 0.5)
    ramp = metrics.tone_ramp(256, 1024)
    extra: dict[str, Any] = {}
    for name, fn in (
        ("lbg", lambda dd, k: stipple(dd, k, rng=2).points),
        ("wvs", lambda dd, k: stipple(dd, k, method="wvs", rng=2).points),
        ("iid", lambda dd, k: iid_points(dd, k, np.random.default_rng(2))),
    ):
        extra[name] = {
            "e_low_grey": metrics.blue_noise_e_low(fn(grey, 26_214), grey.shape),
            "tone_ramp_err": metrics.tone_ramp_error(fn(ramp, 26_214), ramp),
        }

    cmyk_row: dict[str, Any] | None = None
    if not args.quick:  # the four-channel run alone takes ~7 s CPU
        cmyk = naive_cmyk(rgb)
        ink = cmyk.reshape(4, -1).sum(axis=1)
        counts = [int(np.rint(100_000 * v / ink.sum())) for v in ink]
        chans, w, c = timed(lambda: stipple_channels(cmyk, counts, rng=3))
        cmyk_row = {
            "counts": counts,
            "got": [r.points.shape[0] for r in chans],
            "wall_s": w,
            "cpu_s": c,
        }

    base = next((r for r in rows if r["method"] == "ckdtree-lbg"), None)
    print(
        f"astro1024, threads={available_threads()}, "
        f"medians of {repeat} runs (iid and ckdtree-lbg: 1)"
    )
    hdr = (
        f"{'method':<12}{'N':>8}{'wall s':>8}{'CPU s':>8}{'x base':>8}{'it':>4}"
        f"{'PSNR1':>7}{'SSIM1':>7}"
        f"{'PSNR2':>7}{'lrho':>6}{'count':>8}"
    )
    print(hdr)
    for r in rows:
        ratio = (
            base["cpu_s"] / r["cpu_s"]
            if base and r["N"] == base["N"] and r["cpu_s"] > 0
            else float("nan")
        )
        r["speedup_cpu_vs_ckdtree"] = ratio
        print(
            f"{r['method']:<12}{r['N']:>8}{r['wall_s']:>8.2f}{r['cpu_s']:>8.2f}{ratio:>8.1f}"
            f"{r['iterations']:>4}{r['psnr1']:>7.2f}{r['ssim1']:>7.3f}{r['psnr2']:>7.2f}"
            f"{r['lrho_avg']:>6.3f}{r['count_err']:>+8.2%}"
        )
    print("constant grey 512x512 (N=26214) and 1024-wide ramp (N=26214):")
    for name, e in extra.items():
        print(f"  {name:<5} e_low {e['e_low_grey']:.3f}   tone ramp error {e['tone_ramp_err']:.3f}")
    if cmyk_row is not None:
        print(
            f"CMYK 100k total via stipple_channels: wall {cmyk_row['wall_s']:.2f} s, "
            f"CPU {cmyk_row['cpu_s']:.2f} s, points {cmyk_row['got']} for {cmyk_row['counts']}"
        )
    goal_row = next((r for r in rows if r["method"] == "lbg" and r["N"] == 100_000), None)
    verdict = None
    if goal_row:
        verdict = {
            "wall_s": goal_row["wall_s"] <= GOAL["wall_s"],
            "cpu_s": goal_row["cpu_s"] <= GOAL["cpu_s"],
            "psnr1": goal_row["psnr1"] >= GOAL["psnr1"],
            "ssim1": goal_row["ssim1"] >= GOAL["ssim1"],
            "count_err": abs(goal_row["count_err"]) <= GOAL["count_err"],
            "lrho_avg": goal_row["lrho_avg"] >= GOAL["lrho_avg"],
            "cmyk_wall_s": cmyk_row is not None and cmyk_row["wall_s"] <= 10.0,
        }
        print(
            "goal at 100k:", ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in verdict.items())
        )
    out = {
        "image": "astro1024",
        "threads": available_threads(),
        "quick": args.quick,
        "rows": rows,
        "grey_and_ramp": extra,
        "cmyk": cmyk_row,
        "goal": GOAL,
        "goal_met": verdict,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2, default=float))
    tmp.replace(args.out)
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
    sys.exit(0)
