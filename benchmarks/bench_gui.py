"""The web app's goal (issue 22): from dropping the bundled image to the first preview of the drawing.

    python benchmarks/bench_gui.py            # 3 fresh servers, the demo's 20,000 points
    python benchmarks/bench_gui.py --quick    # 1 fresh server
    python benchmarks/bench_gui.py --points 2000 --repeats 5

Each repeat starts ``tspbot gui --no-open`` in a process of its own (as an artist does: its warm-up
job and its compiling child included) on an empty runs folder, opens the page in a real browser
(Playwright driving Debian's chromium, as the browser tests do), waits until the page is ready, drops
the bundled Starry Night on the drop zone and presses Draw with the page's defaults. The clock runs
from the drop to the moment the drawing's preview image has loaded in the page. After the first
preview a **second drop on the same server** measures it warm (compiled kernels loaded, no stage
cache: a dropped image starts a run of its own).

Printed per repeat: the time to the first preview (wall), the CPU seconds of the server's process
tree over the same span, the moments (seconds after the job was created) at which the colour stage,
the first pen's stipples, tour and path, and the preview picture were done, and the load average.
The rest of each run is cancelled. Medians over the repeats at the end. Writes
``benchmarks/results/gui.json``. No time is asserted.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from importlib import resources
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"
GOAL_S = 15.0
_TESTS = Path(__file__).resolve().parents[1] / "tests"

_DROP_JS = """([b64, name, mime]) => {
    const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
    const dt = new DataTransfer();
    dt.items.add(new File([bytes], name, { type: mime }));
    document.querySelector("#drop").dispatchEvent(
        new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
}"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tree_cpu_s(pid: int) -> float:
    """User + system CPU seconds of ``pid`` and its live descendants (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    stats: dict[int, tuple[int, float]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            stats[int(d.name)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    keep, grew = {pid}, True
    while grew:
        more = {p for p, (pp, _) in stats.items() if pp in keep} - keep
        keep |= more
        grew = bool(more)
    return sum(stats[p][1] for p in keep if p in stats)


def _events(base: str, job: str) -> list[dict[str, Any]]:
    """Every event of a finished job, replayed by its server-sent event stream."""
    out = []
    with urllib.request.urlopen(f"{base}/api/jobs/{job}/events", timeout=600) as resp:
        for raw in resp:
            line = raw.decode().strip()
            if line.startswith("data:"):
                out.append(json.loads(line[5:]))
    return out


def _moments(events: list[dict[str, Any]]) -> dict[str, float | None]:
    """Seconds after the job was created at which each step up to the first preview was done."""
    def first(pred: Any) -> float | None:
        return next((e["t"] for e in events if pred(e)), None)

    return {
        "started": first(lambda e: e["type"] == "started"),
        "colour": first(lambda e: e["type"] == "stage" and e.get("stage") == "colour"),
        "stipple_1": first(lambda e: e["type"] == "stage" and e.get("stage") == "stipple"),
        "tour_1": first(lambda e: e["type"] == "stage" and e.get("stage") == "tour"),
        "path_1": first(lambda e: e["type"] == "stage" and e.get("stage") == "path"),
        "preview_picture": first(lambda e: e["type"] == "picture" and e.get("stage") == "preview"),
    }


def _one_drop(page: Any, base: str, image: bytes, name: str, points: int | None,
              server_pid: int) -> dict[str, Any]:
    page.evaluate("document.querySelector('#preview').hidden = true;"
                  "document.querySelector('#image-info').textContent = ''")
    if points is not None:
        page.fill("#points", str(points))
    w0, c0, load0 = time.perf_counter(), _tree_cpu_s(server_pid), os.getloadavg()[0]
    page.evaluate(_DROP_JS, [base64.b64encode(image).decode(), name, "image/jpeg"])
    page.wait_for_selector("#image-info:has-text(' px')", timeout=60_000)  # the upload is checked
    page.click("#run")
    page.wait_for_function("() => { const p = document.querySelector('#preview');"
                           " return !p.hidden && p.complete && p.naturalWidth > 0; }",
                           timeout=600_000, polling=50)
    wall, cpu = time.perf_counter() - w0, _tree_cpu_s(server_pid) - c0
    load1 = os.getloadavg()[0]
    job = page.evaluate("state.job")
    # the rest of the run is not measured: cancel it (at its next stage boundary)
    page.click("#cancel")
    page.wait_for_selector("#stage-line:text-is('cancelled'), #stage-line:text-is('done'), "
                           "#stage-line:text-is('failed')", timeout=600_000)
    ev = _events(base, job)
    if ev[-1].get("state") == "failed":
        raise SystemExit(f"the run failed: {ev[-1].get('error')}")
    return {"first_preview_s": wall, "cpu_s": cpu, "load_before": load0, "load_after": load1,
            "moments": _moments(ev)}


def _serve(runs: Path, port: int) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "tspbot.cli", "gui", "--no-open", "--port", str(port),
           "--runs", str(runs)]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    assert proc.stderr is not None
    for line in proc.stderr:  # "tspbot gui on URL ..." once it listens
        if line.startswith("tspbot gui on"):
            return proc
    raise SystemExit(f"tspbot gui did not start (exit {proc.wait()})")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one fresh server (about a minute)")
    ap.add_argument("--repeats", type=int, default=None, help="fresh servers (default 3; quick 1)")
    ap.add_argument("--points", type=int, default=None,
                    help="points typed into the page (default: the page's own, the demo's 20,000)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (1 if args.quick else 3)

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("playwright is not installed (pip install playwright): no browser, nothing measured")
        return {}
    sys.path.insert(0, str(_TESTS))
    from browser_support import BASE_ARGS, chromium_path

    exe = chromium_path()
    if exe is None:
        print("no chromium binary (apt-get install chromium): nothing measured")
        return {}
    from tspbot import fsutil

    sample = resources.files("tspbot") / "data" / "starry_night_576x448.jpg"
    image, name = sample.read_bytes(), "starry_night_576x448.jpg"
    rows: list[dict[str, Any]] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=BASE_ARGS)
        for rep in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                port = _free_port()
                base = f"http://127.0.0.1:{port}"
                proc = _serve(Path(tmp) / "runs", port)
                try:
                    page = browser.new_page()
                    page.goto(base + "/")
                    page.wait_for_selector("body[data-ready='1']")
                    points = args.points or int(page.input_value("#points"))
                    cold = _one_drop(page, base, image, name, args.points, proc.pid)
                    warm = _one_drop(page, base, image, name, args.points, proc.pid)
                    page.close()
                finally:
                    proc.terminate()
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(15)
                    if proc.poll() is None:
                        proc.kill()
            for kind, r in (("fresh server", cold), ("same server", warm)):
                rows.append({"repeat": rep, "kind": kind, "points_asked": points, **r})
                m = r["moments"]
                print(f"repeat {rep + 1} {kind:12s}: first preview {r['first_preview_s']:6.2f} s "
                      f"(server CPU {r['cpu_s']:6.2f} s; load {r['load_before']:.1f} -> "
                      f"{r['load_after']:.1f})")
                print("    done, seconds after the job was made: " + ", ".join(
                    f"{k} {v:.2f}" for k, v in m.items() if v is not None))
                if m["preview_picture"] is not None:  # upload, run creation, event, image load
                    print(f"    page and upload: {r['first_preview_s'] - m['preview_picture']:.2f} s")
        browser.close()

    cores = os.cpu_count()
    print(f"\ndrop -> first preview of the drawing, Starry Night at {points:,} points, {cores} "
          f"cores; medians of {repeats} (goal: under {GOAL_S:.0f} s)")
    summary = {}
    for kind in ("fresh server", "same server"):
        rs = [r for r in rows if r["kind"] == kind]
        med = {k: statistics.median(r[k] for r in rs) for k in ("first_preview_s", "cpu_s")}
        summary[kind] = med
        each = ", ".join(f"{r['first_preview_s']:.2f}" for r in rs)
        print(f"  {kind:12s} wall {med['first_preview_s']:6.2f} s  CPU {med['cpu_s']:6.2f} s  "
              f"(runs: {each} s)")
    load = [r["load_before"] for r in rows]
    print(f"  load average at the drops: {min(load):.1f} to {max(load):.1f} "
          "(other jobs on the machine when above 0)")
    result = {"benchmark": "gui", "quick": args.quick, "repeats": repeats, "points": points,
              "cores": cores, "goal_s": GOAL_S, "rows": rows, "medians": summary}
    RESULTS.mkdir(parents=True, exist_ok=True)
    fsutil.write_json(RESULTS / "gui.json", result)
    return result


if __name__ == "__main__":
    main()
