"""The 3D viewer's goal (issue 21): ``animation.html`` opens in under 2 s and plays at 30 fps or more in
headless Chromium for the Table I plans.

    python -m benchmarks viewer                      # Table I Starry Night (81k points, dual UR5e)
    python -m benchmarks viewer --quick              # the small two-pen test plan only
    python benchmarks/bench_viewer.py --art DIR      # plan this art folder (cached) and measure it
    python benchmarks/bench_viewer.py --html FILE    # the data of an existing animation.html
    python benchmarks/bench_viewer.py --baseline-js HEAD   # also the viewer.js of git HEAD, A/B

The plan: ``--art DIR`` places and plans the drawing of an art folder on ``--cell`` (as ``tspbot plan``
does, without validation or simulation) and caches the plan in ``--cache`` (pickle keyed by the
drawing file's size and time); without ``--art`` or ``--html`` the default is the Table I Starry Night
(``tspbot art`` of the bundled image at 81,591 points, then the plan: a few minutes the first time,
cached afterwards). ``--html FILE`` takes the data out of a viewer page and wraps them in the current
scripts (so an old plan folder measures the current viewer).

Per repeat (default 3), each on a fresh page of one headless Chromium (Debian's, SwiftShader software
WebGL, the browser tests' flags) at ``--size`` (1280x800): the **open time** from navigation to the
first rendered frame, then, playing at 16x after a 1 s warm-up, the **frames per second** over
``--seconds`` (default 3) and the CPU seconds of the browser's processes over the same span, the
pixel ratio the page's adaptive resolution settled at, and per frame the JS time of posing the scene
and of rendering it (``tspViewer.bench``, finished with a pixel read). Printed: medians, and with
``--baseline-js`` the ratios against the baseline script measured in the same browser, interleaved.
Writes ``benchmarks/results/viewer.json``. No time is asserted. Skips saying why without a browser.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]
#: The browser tests' flags (tests/browser_support.py): headless, SwiftShader WebGL.
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader"]
TABLE1_POINTS = 81_591


def chromium() -> str | None:
    for cand in (os.environ.get("TSPBOT_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                 shutil.which("chromium-browser")):
        if cand and Path(cand).is_file():
            return cand
    return None


# ------------------------------------------------------------------------------------------ the plans
def _planned(drawing_dir: Path, cell: str, cache: Path) -> tuple[Any, ...]:
    """(drawing, cell, placement, plan) of an art folder, planned once and cached."""
    from tspbot.drawing import Drawing

    src = next((drawing_dir / n for n in ("drawing.npz", "drawing.json") if (drawing_dir / n).is_file()),
               None)
    if src is None:
        raise SystemExit(f"{drawing_dir} holds no drawing.npz or drawing.json (an art folder?)")
    st = src.stat()
    key = cache / f"plan-{cell}-{st.st_size}-{int(st.st_mtime)}.pkl"
    if key.is_file():
        try:
            with key.open("rb") as f:
                return pickle.load(f)
        except (pickle.UnpicklingError, AttributeError, ImportError, EOFError, TypeError) as exc:
            # a cache written by other code: plan again
            print(f"  cached plan {key.name} unreadable ({type(exc).__name__}); planning again")
    from tspbot.cell import load_cell, place
    from tspbot.motion import plan_motion

    d = Drawing.load(drawing_dir)
    c = load_cell(cell)
    t0 = time.perf_counter()
    pl = place(d, c, canvas=d.size_mm, mode="shared", step_mm=1.0)
    plan = plan_motion(pl, c, speed_scale=0.2)
    print(f"  planned {drawing_dir} on {cell} in {time.perf_counter() - t0:.1f} s (cached in {key})")
    cache.mkdir(parents=True, exist_ok=True)
    tmp = key.with_suffix(".part")
    with tmp.open("wb") as f:
        pickle.dump((d, c, pl, plan), f, protocol=pickle.HIGHEST_PROTOCOL)
    tmp.replace(key)
    return d, c, pl, plan


def _table1_art(cache: Path) -> Path:
    """The Starry Night art folder at Table I's point count (made once into the cache)."""
    out = cache / "starry-table1-art"
    if (out / "drawing.npz").is_file() or (out / "drawing.json").is_file():
        return out
    from tspbot.pipeline import ArtOptions, art, write_art

    sample = resources.files("tspbot") / "data" / "starry_night_576x448.jpg"
    print(f"  making the Table I art ({TABLE1_POINTS:,} points; minutes, once) into {out}")
    t0 = time.perf_counter()
    write_art(art(Path(str(sample)), ArtOptions(points=TABLE1_POINTS)), out)
    print(f"  art done in {time.perf_counter() - t0:.0f} s")
    return out


def _quick_data() -> dict[str, Any]:
    sys.path.insert(0, str(REPO / "tests" / "sim"))
    from viewer_fixtures import dual_plan

    from tspbot.sim.viewer import viewer_data

    d, c, pl, plan = dual_plan()
    return viewer_data(plan, c, d, placement=pl, title="two-pen test plan: 3D cell viewer")


def case_data(args: argparse.Namespace) -> tuple[str, dict[str, Any], float]:
    """(label, viewer data, seconds viewer_data took) of the plan the arguments name."""
    from tspbot.sim.animate import page_data
    from tspbot.sim.viewer import viewer_data

    if args.html:
        return Path(args.html).name, page_data(Path(args.html).read_text(encoding="utf-8")), float("nan")
    if args.quick:
        t0 = time.perf_counter()
        data = _quick_data()
        return "two-pen test plan", data, time.perf_counter() - t0
    art_dir = Path(args.art) if args.art else _table1_art(Path(args.cache))
    d, c, pl, plan = _planned(art_dir, args.cell, Path(args.cache))
    t0 = time.perf_counter()
    data = viewer_data(plan, c, d, placement=pl, title=f"{art_dir.name}: 3D cell viewer")
    return f"{art_dir.name} ({c.name})", data, time.perf_counter() - t0


def baseline_js(spec: str) -> str:
    """A viewer.js to compare with: a file, or ``HEAD`` / a git revision (read with ``git show``)."""
    p = Path(spec)
    if p.is_file():
        return p.read_text(encoding="utf-8")
    try:
        return subprocess.run(["git", "show", f"{spec}:src/tspbot/data/viewer/viewer.js"], cwd=REPO,
                              check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        raise SystemExit(f"--baseline-js {spec}: neither a file nor a git revision ({exc})") from None


# ------------------------------------------------------------------------------------------ measuring
def _browser_cpu() -> float:
    """CPU seconds so far of this process's chromium descendants (renderer, GPU and browser processes)."""
    import psutil

    total = 0.0
    for ch in psutil.Process().children(recursive=True):
        try:
            if "chrom" in ch.name().lower():
                t = ch.cpu_times()
                total += t.user + t.system
        except psutil.Error:
            pass
    return total


def _fps(page: Any, seconds: float) -> tuple[float, float]:
    """(frames/s, browser CPU s/s) over ``seconds`` of the page playing."""
    r0, c0, w0 = page.evaluate("tspViewer.stats.renders"), _browser_cpu(), time.perf_counter()
    page.wait_for_timeout(int(seconds * 1000))
    r1, c1, w1 = page.evaluate("tspViewer.stats.renders"), _browser_cpu(), time.perf_counter()
    return (r1 - r0) / (w1 - w0), (c1 - c0) / (w1 - w0)


def measure(browser: Any, url: str, *, size: tuple[int, int], seconds: float, speed: float,
            shadows: bool = False) -> dict[str, Any]:
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        t0 = time.perf_counter()
        page.goto(url)
        page.wait_for_function("window.tspViewer && tspViewer.stats.renders > 0", timeout=60_000,
                               polling=10)
        opened = time.perf_counter() - t0
        page.evaluate(f"tspViewer.seek(0); tspViewer.state.speed = {speed}; tspViewer.play()")
        page.wait_for_timeout(1000)
        fps, cpu = _fps(page, seconds)
        ratio = page.evaluate("tspViewer.renderer.getPixelRatio()")
        calls = page.evaluate("tspViewer.renderer.info.render.calls")
        tris = page.evaluate("tspViewer.renderer.info.render.triangles")
        out = {"open_s": opened, "fps": fps, "browser_cpu_per_s": cpu, "cpu_ms_per_frame": 1000 * cpu / max(fps, 1e-9),
               "pixel_ratio": ratio,
               "draw_calls": calls, "triangles": tris, "errors": errors}
        # per frame, as played at this speed (pages since issue 21's rework; older ones lack it)
        nan = float("nan")
        out.update(pose_ms=nan, render_ms=nan, full_ms=nan, drawn_share=nan, shadow_full_ms=nan,
                   shadow_fps=nan)
        if page.evaluate("'redrawAll' in tspViewer"):
            out["drawn_share"] = page.evaluate("tspViewer.stats.drawnShare")
            page.evaluate("tspViewer.pause(); tspViewer.renderer.setPixelRatio(1); tspViewer.redrawAll()")
            b = page.evaluate("tspViewer.bench(30)")
            f = page.evaluate("tspViewer.bench(30, {full: true})")
            out.update(pose_ms=b["pose_ms"], render_ms=b["render_ms"], full_ms=f["render_ms"])
            if shadows:
                page.evaluate("tspViewer.shadows(true)")
                out["shadow_full_ms"] = page.evaluate("tspViewer.bench(30, {full: true})")["render_ms"]
                page.evaluate("tspViewer.play()")
                page.wait_for_timeout(1000)
                out["shadow_fps"] = _fps(page, seconds)[0]
        return out
    finally:
        page.close()


def _med(rows: list[dict[str, Any]], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the small two-pen test plan only")
    ap.add_argument("--art", help="an art folder to plan (cached) and view")
    ap.add_argument("--html", help="an existing animation.html: its data with the current scripts")
    ap.add_argument("--cell", default="dual-ur5e", help="the cell for --art (default dual-ur5e)")
    ap.add_argument("--cache", default=os.environ.get("TSPBOT_BENCH_CACHE",
                                                      str(Path(tempfile.gettempdir()) / "tspbot-bench-viewer")),
                    help="where plans (and the Table I art) are kept between runs")
    ap.add_argument("--baseline-js", help="also measure this viewer.js (a file, or a git revision: HEAD)")
    ap.add_argument("--size", default="1280x800", help="viewport WxH (default 1280x800)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0, help="frames counted over this long")
    ap.add_argument("--speed", type=float, default=16.0, help="playback speed while counting (default 16x)")
    ap.add_argument("--keep", help="write the measured page(s) into this folder")
    ap.add_argument("--shadows", action="store_true",
                    help="also time frames with the sun's shadows on (whole view each frame)")
    args = ap.parse_args(argv)
    exe = chromium()
    try:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("viewer benchmark skipped: playwright is not installed (pip install playwright)")
        return {"skipped": "no playwright"}
    if exe is None:
        print("viewer benchmark skipped: no chromium binary (apt-get install chromium or $TSPBOT_CHROMIUM)")
        return {"skipped": "no chromium"}
    w, h = (int(v) for v in args.size.lower().split("x"))

    from tspbot.sim.animate import page_html

    label, data, data_s = case_data(args)
    variants = {"current": page_html(data)}
    if args.baseline_js:
        variants["baseline"] = page_html(data, viewer_js=baseline_js(args.baseline_js))
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="tspbot-bench-viewer-"))
    folder.mkdir(parents=True, exist_ok=True)
    urls = {}
    for name, html in variants.items():
        p = folder / f"animation-{name}.html"
        p.write_text(html, encoding="utf-8")
        urls[name] = p.resolve().as_uri()
    n_ink = sum(a["ink"]["t"]["shape"][0] for a in data["arms"])
    print(f"viewer: {label}: {data['frames']:,} keyframes, {n_ink:,} ink points, "
          f"page {len(variants['current'].encode()) / 1e6:.2f} MB (viewer_data {data_s:.1f} s); "
          f"{w}x{h}, {args.repeats} repeats, {args.seconds:g} s at {args.speed:g}x")
    rows: dict[str, list[dict[str, Any]]] = {k: [] for k in variants}
    pw = sync_playwright().start()
    try:
        try:
            browser = pw.chromium.launch(executable_path=exe, args=ARGS)
        except PlaywrightError as exc:
            print(f"viewer benchmark skipped: chromium at {exe} does not start ({str(exc).splitlines()[0]})")
            return {"skipped": "chromium does not start"}
        try:
            for i in range(args.repeats):
                for name in variants:  # interleaved, so that load changes hit both alike
                    r = measure(browser, urls[name], size=(w, h), seconds=args.seconds, speed=args.speed,
                                shadows=args.shadows)
                    r["load"] = os.getloadavg()[0]
                    rows[name].append(r)
                    print(f"  {name:8s} #{i + 1}: open {r['open_s']:.2f} s, {r['fps']:.1f} fps "
                          f"(browser CPU {r['browser_cpu_per_s']:.2f} s/s = {r['cpu_ms_per_frame']:.0f} ms a frame, pixel ratio {r['pixel_ratio']:.2f}, "
                          f"{r['draw_calls']} draw calls, {r['triangles']:,} triangles, "
                          f"{100 * r['drawn_share']:.0f} % of the view redrawn), per frame at ratio 1: JS "
                          f"{r['pose_ms']:.1f} ms, drawing {r['render_ms']:.1f} ms (whole view "
                          f"{r['full_ms']:.1f} ms"
                          + (f", with shadows {r['shadow_full_ms']:.1f} ms; {r['shadow_fps']:.1f} fps with shadows"
                             if args.shadows else "")
                          + f"); load {r['load']:.2f}"
                          + (f"; ERRORS {r['errors']}" if r["errors"] else ""))
        finally:
            browser.close()
    finally:
        pw.stop()
    summary: dict[str, Any] = {"case": label, "size": [w, h], "repeats": args.repeats, "rows": rows,
                               "median": {}}
    for name, rs in rows.items():
        m = {k: _med(rs, k) for k in ("open_s", "fps", "browser_cpu_per_s", "cpu_ms_per_frame", "pixel_ratio", "pose_ms",
                                       "render_ms", "full_ms", "shadow_full_ms", "shadow_fps")}
        summary["median"][name] = m
        print(f"  median {name:8s}: open {m['open_s']:.2f} s, {m['fps']:.1f} fps, browser CPU "
              f"{m['browser_cpu_per_s']:.2f} s/s ({m['cpu_ms_per_frame']:.0f} ms a frame), pixel ratio {m['pixel_ratio']:.2f}; per frame JS "
              f"{m['pose_ms']:.1f} ms, drawing {m['render_ms']:.1f} ms, whole view {m['full_ms']:.1f} ms"
              + (f", with shadows {m['shadow_full_ms']:.1f} ms, {m['shadow_fps']:.1f} fps" if args.shadows else ""))
    if "baseline" in summary["median"]:
        a, b = summary["median"]["current"], summary["median"]["baseline"]
        print(f"  current / baseline: open {a['open_s'] / b['open_s']:.2f}x, fps {a['fps'] / b['fps']:.2f}x")
    print(f"  load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "viewer.json").write_text(json.dumps(summary, indent=1))
    return summary


if __name__ == "__main__":
    main()
