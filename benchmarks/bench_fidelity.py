"""Fidelity benchmark (issue 25): how much the *drawing* looks like its input, today's method beside the new.

    python -m benchmarks fidelity --quick   # Starry Night, cmyk, 10k points, both methods (~1 min)
    python -m benchmarks fidelity           # Starry Night, cmyk, 10k / 80k / auto points (~15 min here)
    python -m benchmarks fidelity --full    # + astronaut, coffee, chelsea and every palette preset (hours)
    python -m benchmarks fidelity --fit     # refit the coverage model from patch renders (~3 min)
    python -m benchmarks fidelity --planned --points 80000,400000,auto --kappa-eps 8 --d-eps 0.1
                                            # what the plan alone predicts, no tours (~10 s a row)

Methods: ``legacy`` (stipple density proportional to the separation's channel, the pipeline before issue
25) and ``drawn`` (line density from the coverage model, a drawable-gamut separation, ``--points auto``
available), each through ``tspbot.pipeline.art`` with the same seed and settings.

Figures: those of ``report.json``'s ``color_fidelity.drawing`` (``tspbot.sim._fidelity.art_fidelity``: the
150 dpi preview box-averaged in linear light onto the image's pixels, both blurred in linear light at the
stipple spacing ``sqrt(H W / N)`` px; ΔE00 mean / p95, grey PSNR and SSIM on darkness, the tone curve per
input-darkness bin; tests/colour/test_tone.py checks that the two agree). Also:
points, tour metres, stippling CPU/wall seconds, the darkest tone the plan reaches. Writes
``benchmarks/results/fidelity.json``.
"""

from __future__ import annotations

import argparse
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
PALETTES_FULL = ["cmyk", "cmy+k", "stabilo88", "triplus", "kmeans:6"]


def images(names: list[str]) -> dict[str, np.ndarray]:
    """The bundled Starry Night and scikit-image's colour images, as sRGB floats."""
    from tspbot.imageio import load_image

    out: dict[str, np.ndarray] = {}
    for n in names:
        if n == "starry_night":
            out[n] = load_image(str(resources.files("tspbot") / "data" / "starry_night_576x448.jpg"))
        else:
            from skimage import data

            out[n] = load_image(getattr(data, n)())
    return out


def measure(result: Any) -> dict[str, Any]:
    """The fidelity figures of an :class:`~tspbot.pipeline.ArtResult`, by the report's own definition
    (``report.json`` ``color_fidelity.drawing``, written by ``write_art``)."""
    from tspbot.sim._fidelity import art_fidelity

    return art_fidelity(result)


def run_one(rgb: np.ndarray, *, palette: str, points: Any, tone: str, d_eps: float = 0.5,
            kappa_eps: float = 2.0, seed: int = 0) -> dict[str, Any]:
    from tspbot.colour.fidelity import tone_curve_error
    from tspbot.pipeline import ArtOptions, art

    w0, c0 = time.perf_counter(), time.process_time()
    res = art(rgb, ArtOptions(palette=palette, points=points, tone=tone, d_eps=d_eps,
                              kappa_eps=kappa_eps, seed=seed))
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    f = measure(res)
    t = res.report["totals"]
    tone_rep = res.report.get("tone", {})
    err = tone_curve_error(f["tone_curve"])
    return {
        "palette": palette, "points_asked": points, "tone": tone, "d_eps": d_eps, "kappa_eps": kappa_eps,
        "points": t["points"], "tour_m": t["tour_length_mm"] / 1000.0,
        "stipple_cpu_s": t["stipple_s"], "stipple_wall_s": t["stipple_wall_s"], "tsp_s": t["tsp_s"],
        "wall_s": wall, "cpu_s": cpu,
        "delta_e_mean": f["delta_e_mean"], "delta_e_p95": f["delta_e_p95"], "psnr_grey": f["psnr_grey"],
        "ssim_grey": f["ssim_grey"], "darkness_mean": f["darkness_mean"],
        "darkness_mean_input": f["darkness_mean_reference"], "tone_curve": f["tone_curve"],
        "tone_max_abs_0.2_0.9": err["max_abs"], "tone_monotonic": err["monotonic"],
        "darkest_darkness": tone_rep.get("darkest_darkness"),
        "points_full_tone": tone_rep.get("points_full_tone"),
    }


def planned(rgb: np.ndarray, *, palette: str, points: Any, d_eps: float, kappa_eps: float,
            seed: int = 0) -> dict[str, Any]:
    """The fidelity the plan alone predicts: the planned area coverages laid as overlapping inks
    (:func:`tspbot.colour.tone.reconstruct_area`), measured like a drawing at the stipple spacing of
    the planned points. No stipples, tours or render, so a sweep over budgets takes seconds; it
    matched the rendered drawings of Starry Night within 0.2-1 ΔE00 (docs/tone.md)."""
    from tspbot.colour import separate
    from tspbot.colour.fidelity import fidelity, stipple_spacing, tone_curve_error
    from tspbot.colour.tone import drawable_plan, reconstruct_area
    from tspbot.pipeline import ArtOptions, _work_image, fit_image_to_canvas

    opts = ArtOptions(palette=palette, points=points, d_eps=d_eps, kappa_eps=kappa_eps, seed=seed)
    work = _work_image(rgb, opts.max_work_pixels)
    sep = separate(work, palette, rng=seed)
    _, scale, _ = fit_image_to_canvas(work.shape[:2], opts.canvas_mm)
    c0 = time.process_time()
    sep2, plan = drawable_plan(sep, work, mm_per_px=scale, d_eps=d_eps, kappa_eps=kappa_eps,
                               n_points=None if points == "auto" else int(points),
                               max_points=opts.max_auto_points, white=opts.white)
    cpu = time.process_time() - c0
    n = max(1, sum(plan.counts))
    f = fidelity(work, reconstruct_area(sep2.pens, plan.targets, paper=sep2.paper),
                 sigma_px=stipple_spacing(work.shape, n))
    err = tone_curve_error(f["tone_curve"])
    return {"palette": palette, "points_asked": points, "tone": "planned", "d_eps": d_eps,
            "kappa_eps": kappa_eps, "points": n, "pen_points": dict(zip([p.name for p in sep2.pens],
                                                                          plan.counts, strict=True)),
            "points_full_tone": plan.stats["points_full_tone"], "plan_cpu_s": cpu,
            "delta_e_mean": f["delta_e_mean"], "delta_e_p95": f["delta_e_p95"],
            "psnr_grey": f["psnr_grey"], "ssim_grey": f["ssim_grey"], "darkness_mean": f["darkness_mean"],
            "darkness_mean_input": f["darkness_mean_reference"], "tone_curve": f["tone_curve"],
            "tone_max_abs_0.2_0.9": err["max_abs"], "tone_monotonic": err["monotonic"]}


def fit(quick: bool) -> dict[str, Any]:
    """Refit :class:`tspbot.colour.tone.CoverageModel` to flat-patch renders over a settings grid."""
    from tspbot.sim.coverage import fit_coverage_model, measure_patch_coverage

    grid = [(2.0, 0.5), (8.0, 0.1)] if quick else [(k, d) for k in (1.0, 2.0, 4.0, 8.0)
                                                      for d in (0.1, 0.5, 1.0)]
    rhos = [0.25, 1.0, 4.0, 16.0] if quick else [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
    samples = []
    for k, d in grid:
        for r in rhos:
            s = measure_patch_coverage(r, d_eps=d, kappa_eps=k)
            samples.append(s)
            print(f"  kappa {k:4.1f}/mm d_eps {d:4.2f} mm density {s.density:6.2f}/mm² "
                  f"coverage {s.coverage:.3f}")
    model, res = fit_coverage_model(samples)
    print(f"fitted: {model.as_dict()}\nresiduals: rms {res['rms']:.4f}, max {res['max_abs']:.4f} "
          f"over {res['n']} patches")
    return {"model": model.as_dict(), "residuals": res,
            "samples": [s.__dict__ for s in samples]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from tspbot import fsutil

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--full", action="store_true", help="every image and palette preset")
    ap.add_argument("--fit", action="store_true", help="refit the coverage model instead")
    ap.add_argument("--planned", action="store_true",
                    help="the fidelity the plan predicts (coverage model, no tours), drawn method only")
    ap.add_argument("--images", default=None, help="comma-separated: starry_night,astronaut,coffee,chelsea")
    ap.add_argument("--palettes", default=None, help="comma-separated palettes")
    ap.add_argument("--points", default=None, help="comma-separated budgets, e.g. 10000,80000,auto")
    ap.add_argument("--d-eps", type=float, default=0.5)
    ap.add_argument("--kappa-eps", type=float, default=2.0)
    ap.add_argument("--methods", default="legacy,drawn")
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.fit:
        out = fit(args.quick)
        fsutil.write_json(RESULTS / "coverage_fit.json", out)
        return out
    names = (args.images.split(",") if args.images else
             ["starry_night", "astronaut", "coffee", "chelsea"] if args.full else ["starry_night"])
    palettes = args.palettes.split(",") if args.palettes else (PALETTES_FULL if args.full else ["cmyk"])
    budgets: list[Any] = (args.points.split(",") if args.points else
                          ["10000"] if args.quick else ["10000", "80000", "auto"])
    budgets = [b if b == "auto" else int(b) for b in budgets]
    methods = args.methods.split(",")
    if args.planned:
        rows = []
        print(f"planned (coverage model, no tours): d_eps {args.d_eps} mm, kappa_eps {args.kappa_eps}/mm")
        for name, rgb in images(names).items():
            for pal in palettes:
                for b in budgets:
                    r = planned(rgb, palette=pal, points=b, d_eps=args.d_eps, kappa_eps=args.kappa_eps)
                    r["image"] = name
                    rows.append(r)
                    print(f"{name:13s} {pal:10s} {b!s:>8s} N {r['points']:8d} (full tone "
                          f"{r['points_full_tone']:,}) dE {r['delta_e_mean']:6.2f} / {r['delta_e_p95']:5.1f} "
                          f"SSIM {r['ssim_grey']:.3f} dark {r['darkness_mean']:.3f} "
                          f"({r['darkness_mean_input']:.3f}) tone err {r['tone_max_abs_0.2_0.9']:.3f} "
                          f"rises {'yes' if r['tone_monotonic'] else 'no'} pens {r['pen_points']} "
                          f"plan CPU {r['plan_cpu_s']:.1f} s", flush=True)
        out = {"benchmark": "fidelity-planned", "d_eps": args.d_eps, "kappa_eps": args.kappa_eps,
               "rows": rows}
        fsutil.write_json(RESULTS / "fidelity_planned.json", out)
        return out
    rows = []
    hdr = (f"{'image':13s} {'palette':10s} {'points':>8s} {'method':7s} {'N':>8s} {'dE mean':>7s} "
           f"{'dE p95':>6s} {'PSNR':>5s} {'SSIM':>5s} {'dark':>5s} {'input':>5s} {'tone err':>8s} "
           f"{'mono':>4s} {'stip CPU':>8s} {'wall s':>7s}")
    print(f"d_eps {args.d_eps} mm, kappa_eps {args.kappa_eps}/mm, seed 0; legacy = today's method")
    print(hdr)
    print("-" * len(hdr))
    for name, rgb in images(names).items():
        for pal in palettes:
            for b in budgets:
                for m in methods:
                    if b == "auto" and m == "legacy":
                        continue  # today's method has no automatic budget
                    r = run_one(rgb, palette=pal, points=b, tone=m, d_eps=args.d_eps,
                                kappa_eps=args.kappa_eps)
                    r["image"] = name
                    rows.append(r)
                    print(f"{name:13s} {pal:10s} {b!s:>8s} {m:7s} {r['points']:8d} "
                          f"{r['delta_e_mean']:7.2f} {r['delta_e_p95']:6.1f} {r['psnr_grey']:5.2f} "
                          f"{r['ssim_grey']:5.3f} {r['darkness_mean']:5.3f} {r['darkness_mean_input']:5.3f} "
                          f"{r['tone_max_abs_0.2_0.9']:8.3f} {'yes' if r['tone_monotonic'] else 'no':>4s} "
                          f"{r['stipple_cpu_s']:8.2f} {r['wall_s']:7.1f}", flush=True)
    out = {"benchmark": "fidelity", "quick": args.quick, "full": args.full, "d_eps": args.d_eps,
           "kappa_eps": args.kappa_eps, "rows": rows}
    fsutil.write_json(RESULTS / "fidelity.json", out)
    plot_tone_curves(rows, RESULTS / "fidelity.png")
    return out


def plot_tone_curves(rows: list[dict[str, Any]], path: Path) -> None:
    """Tone curves of the first image and palette: drawn against input darkness, one line per run."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # the table is the result; the picture is a view of it
        return
    if not rows:
        return
    first = [r for r in rows if r["image"] == rows[0]["image"] and r["palette"] == rows[0]["palette"]]
    fig = Figure(figsize=(4.5, 3.6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1], [0, 1], color="0.7", lw=1, label="tone-true")
    for r in first:
        c = r["tone_curve"]
        ax.plot([b["input"] for b in c], [b["drawn"] for b in c], marker="o", ms=3,
                ls="-" if r["tone"] == "drawn" else "--",
                label=f"{r['tone']} {r['points_asked']} (N {r['points']:,}), ΔE {r['delta_e_mean']:.1f}")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("input darkness")
    ax.set_ylabel("drawn darkness")
    ax.set_title(f"{rows[0]['image']}, {rows[0]['palette']}, κ_eps {rows[0]['kappa_eps']:g}/mm, "
                 f"d_eps {rows[0]['d_eps']:g} mm", fontsize=8)
    ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
