"""Colour separation benchmark: which palette mode reproduces the image best, and how fast.

    python benchmarks/bench_colour.py            # native-size images, 5 timing repeats, 1 MP timing
    python benchmarks/bench_colour.py --quick    # images shrunk to <= 0.1 MP, 3 repeats
    python benchmarks/bench_colour.py --plan     # only the drawable plan (below)

Modes: naive CMYK (no black generation: K = 0; the baseline), CMYK with full grey-component
replacement, the ink model onto the same ideal CMYK pens (cmyk-ink) and onto the presets cmy+k /
stabilo88 / triplus, and kmeans:4 / kmeans:6.
Images: the bundled Starry Night and skimage.data's astronaut, coffee and chelsea.

Fidelity: the channels rebuilt with the subtractive ink model, blurred (in linear light) at the stipple
spacing ``s = sqrt(H * W / N)`` of an N = 20,000-point drawing, CIEDE2000 against the input
(``tspbot.colour.separation_fidelity``). Time: median wall and CPU seconds of ``separate`` (numba compiled
beforehand). Writes ``benchmarks/results/colour.json``.

Drawable plan (the art pipeline's colour stage with ``tone="drawn"``: ``tone.drawable_plan``, the priced
separation solved per quantised colour and the price searched for the point budget): Starry Night at
the pipeline's work size on the 315 x 250 mm canvas, for 81k / 10k / auto points (cmyk) and kmeans:6 and
stabilo88; CPU of the compiled solver against the numpy one (``tone._priced_solve_reference``) in the
same process, and how far their plans part (the points per pen must be equal).
"""

from __future__ import annotations

import argparse
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from _timing import timed

RESULTS = Path(__file__).resolve().parent / "results"
N_POINTS = 20_000
MODES = ["cmyk-naive", "cmyk", "cmyk-ink", "cmy+k", "stabilo88", "triplus", "kmeans:4", "kmeans:6"]


def _images(quick: bool) -> dict[str, np.ndarray]:
    from skimage import data

    from tspbot.imageio import downscale_to, load_image

    imgs = {"starry_night": load_image(str(resources.files("tspbot") / "data" / "starry_night_576x448.jpg"))}
    for name in ("astronaut", "coffee", "chelsea"):
        imgs[name] = load_image(getattr(data, name)())
    if quick:
        imgs = {k: downscale_to(v, 100_000) for k, v in imgs.items()}
    return imgs


def _separate(rgb: np.ndarray, mode: str):
    from tspbot.colour import Separation, load_palette, rgb_to_cmyk, separate
    from tspbot.colour.palette import preset_path

    if mode == "cmyk-naive":
        return Separation(pens=load_palette("cmyk").pens, channels=rgb_to_cmyk(rgb, gcr=0.0),
                          mode="cmyk-naive")
    if mode == "cmyk-ink":  # the same four ideal process pens, separated with the ink model
        return separate(rgb, preset_path("cmyk"))
    return separate(rgb, mode, rng=0)


PLAN_CASES = {"cmyk 81k": {"points": 81000}, "cmyk 10k": {"points": 10000}, "cmyk auto": {"points": "auto"},
              "kmeans:6 20k": {"points": 20000, "palette": "kmeans:6"},
              "stabilo88 30k": {"points": 30000, "palette": "stabilo88"}}


def _plan_rows(repeats: int, quick: bool) -> list[dict[str, Any]]:
    """The drawable plan's CPU, compiled against numpy, with the largest difference of their plans."""
    from tspbot import pipeline
    from tspbot.colour import separate
    from tspbot.colour import tone as tone_mod
    from tspbot.imageio import load_image

    img = load_image(str(resources.files("tspbot") / "data" / "starry_night_576x448.jpg"))
    compiled = tone_mod._priced_solve
    rows = []
    for name, case in (list(PLAN_CASES.items())[:2] if quick else PLAN_CASES.items()):
        opts = pipeline.ArtOptions(canvas_mm=(315.0, 250.0), **case)
        opts.check()
        work = pipeline._work_image(img, opts.max_work_pixels)
        toned = tone_mod.apply_tone_curve(work, gamma=opts.gamma, contrast=opts.contrast)
        sep = separate(toned, opts.palette, rng=opts.seed)
        _, scale, _ = pipeline.fit_image_to_canvas(work.shape[:2], opts.canvas_mm)
        kw = {"mm_per_px": scale, "d_eps": opts.d_eps, "kappa_eps": opts.kappa_eps, "white": opts.white,
              "n_points": None if opts.points == "auto" else int(opts.points),
              "max_points": opts.max_auto_points}
        got = {}
        try:
            for solver, fn in (("numpy", tone_mod._priced_solve_reference), ("compiled", compiled)):
                tone_mod._priced_solve = fn
                tone_mod.drawable_plan(sep, toned, **kw)  # (compiled outside the timings)
                got[solver] = timed(lambda sep=sep, toned=toned, kw=kw: tone_mod.drawable_plan(sep, toned, **kw),
                                    repeats)
        finally:
            tone_mod._priced_solve = compiled
        (_, ref), _, c0 = got["numpy"]
        (out, plan), _, c1 = got["compiled"]
        rows.append({"case": name, "pens": len(sep.pens), "work_px": list(work.shape[:2]),
                     "colours_solved": out.stats["drawable"]["colours_solved"],
                     "cpu_s_numpy": c0, "cpu_s_compiled": c1, "speedup_cpu": c0 / c1,
                     "counts": plan.counts, "counts_equal": plan.counts == ref.counts,
                     "price_equal": plan.stats["price"] == ref.stats["price"],
                     "max_channel_diff": float(np.abs(plan.channels - ref.channels).max()),
                     "max_coverage_diff": float(np.abs(plan.targets - ref.targets).max())})
    print(f"\ndrawable plan (tone.drawable_plan, Starry Night, 315 x 250 mm; median CPU of {repeats}):")
    print(f"  {'case':14s} {'pens':>4s} {'colours':>7s} {'numpy s':>8s} {'compiled s':>10s} {'x':>5s} "
          f"{'counts':>6s} {'|d channel|':>11s} {'|d coverage|':>12s}")
    for r in rows:
        print(f"  {r['case']:14s} {r['pens']:4d} {r['colours_solved']:7d} {r['cpu_s_numpy']:8.3f} "
              f"{r['cpu_s_compiled']:10.3f} {r['speedup_cpu']:5.2f} {'same' if r['counts_equal'] else 'DIFF':>6s} "
              f"{r['max_channel_diff']:11.1e} {r['max_coverage_diff']:12.1e}")
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small images, fewer repeats (< 1 min)")
    ap.add_argument("--plan", action="store_true", help="only the drawable plan's timing")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else 5
    if args.plan:
        return {"benchmark": "colour", "drawable_plan": _plan_rows(3, args.quick)}

    from tspbot import fsutil
    from tspbot.colour import separation_fidelity, stipple_spacing

    imgs = _images(args.quick)
    _separate(next(iter(imgs.values()))[:8, :8], "cmy+k")  # compile the kernel outside the timings

    rows: list[dict[str, Any]] = []
    for iname, rgb in imgs.items():
        sigma = stipple_spacing(rgb.shape, N_POINTS)
        base = None
        for mode in MODES:
            sep, wall, cpu = timed(lambda rgb=rgb, mode=mode: _separate(rgb, mode), repeats)
            fid = separation_fidelity(rgb, sep, sigma_px=sigma)
            row = {"image": iname, "shape": list(rgb.shape[:2]), "mode": mode, "pens": len(sep.pens),
                   "sigma_px": sigma, **fid, "wall_s": wall, "cpu_s": cpu}
            if base is None:
                base = row
            row["de_mean_vs_naive"] = fid["delta_e_mean"] / base["delta_e_mean"]
            row["time_vs_naive"] = wall / base["wall_s"]
            rows.append(row)

    print(f"N = {N_POINTS} points -> blur sigma = stipple spacing; medians of {repeats} runs; "
          "ratios against naive CMYK (no GCR) on the same image")
    hdr = f"{'image':13s} {'mode':11s} {'pens':>4s} {'dE mean':>8s} {'dE p95':>7s} {'xnaive':>7s} " \
          f"{'wall s':>8s} {'CPU s':>8s} {'t xnaive':>8s}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['image']:13s} {r['mode']:11s} {r['pens']:4d} {r['delta_e_mean']:8.2f} "
              f"{r['delta_e_p95']:7.2f} {r['de_mean_vs_naive']:7.2f} {r['wall_s']:8.4f} {r['cpu_s']:8.4f} "
              f"{r['time_vs_naive']:8.1f}")

    # separation time at one megapixel (the working-resolution budget: under ~1 s)
    from skimage.transform import resize

    mp = resize(imgs["astronaut"], (1000, 1000, 3), order=1)
    timing = []
    for mode in (["cmyk", "cmy+k", "kmeans:6"] if args.quick else MODES):
        _, wall, cpu = timed(lambda mode=mode: _separate(mp, mode), repeats)
        timing.append({"mode": mode, "megapixels": 1.0, "wall_s": wall, "cpu_s": cpu})
    print("\nseparation of a 1-megapixel image (astronaut resized to 1000 x 1000):")
    for t in timing:
        print(f"  {t['mode']:11s} wall {t['wall_s']:.3f} s  CPU {t['cpu_s']:.3f} s")

    plan = _plan_rows(3, args.quick)
    result = {"benchmark": "colour", "quick": args.quick, "n_points": N_POINTS, "repeats": repeats,
              "rows": rows, "one_megapixel": timing, "drawable_plan": plan}
    RESULTS.mkdir(parents=True, exist_ok=True)
    fsutil.write_json(RESULTS / "colour.json", result)
    return result


if __name__ == "__main__":
    main()
