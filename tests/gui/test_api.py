"""The web app without a browser: the job queue, the endpoints, the run folders, the checks."""

from __future__ import annotations

import io
import json
import shutil
import threading
import time
import zipfile
from pathlib import Path

import pytest

from tspbot.errors import TspBotError

pytest.importorskip("starlette", reason="the gui extra (starlette) is not installed")
pytest.importorskip("sse_starlette", reason="the gui extra (sse-starlette) is not installed")


@pytest.fixture(scope="module", autouse=True)
def _helpers(gui):
    global events, make_client, start_run, CANVAS
    events, make_client, start_run = gui.events, gui.make_client, gui.start_run
    CANVAS = gui.canvas


# --- the job queue on its own --------------------------------------------------------------------
def test_queue_runs_jobs_in_order_and_cancels_at_a_boundary():
    from tspbot.gui.jobs import JobQueue

    q = JobQueue()
    order: list[str] = []
    gate = threading.Event()

    def slow(job):
        for i in range(200):  # 200 "stages"; cancellation lands at one of their boundaries
            job.emit("stage", stage=str(i))
            job.check()
            gate.set()
            time.sleep(0.01)
        order.append("slow")

    def fast(job):
        order.append("fast")
        return {"ok": True}

    def broken(job):
        from tspbot.errors import ParameterError

        raise ParameterError("--points must be positive")

    a = q.submit("r1", "art", slow)
    b = q.submit("r2", "art", fast)
    c = q.submit("r3", "art", broken)
    assert gate.wait(5)
    q.cancel(a.id)
    for j in (a, b, c):
        deadline = time.time() + 10
        while j.state in ("queued", "running") and time.time() < deadline:
            time.sleep(0.01)
    assert (a.state, b.state, c.state) == ("cancelled", "done", "failed")
    assert order == ["fast"]  # the slow job stopped, the next ones ran after it
    assert b.result == {"ok": True}
    assert c.error == "error: --points must be positive"  # the CLI's one line
    deadline = time.time() + 10
    seen, ended = a.wait_events(0, 0.1)
    while not ended and time.time() < deadline:  # "end" follows the state change by a moment
        seen, ended = a.wait_events(len(seen), 0.1)
        seen = a.events
    assert ended
    assert seen[-1]["type"] == "end"
    assert seen[-1]["state"] == "cancelled"
    q.close()


def test_error_lines_are_the_clis():
    import errno

    from tspbot.errors import InputError
    from tspbot.gui.jobs import error_line

    assert error_line(InputError("image x does not exist")) == "error: image x does not exist"
    line = error_line(OSError(errno.ENOSPC, "No space left on device", "/out/art.svg"))
    assert line == "error: /out/art.svg: no space left on the device; free some space and rerun " \
                   "(earlier outputs are kept)"
    assert error_line(RuntimeError("boom")).startswith("internal error: RuntimeError: boom")


# --- endpoints ---------------------------------------------------------------------------------
#: Pens edited in the page, the first named with markup.
MY_PENS = [{"name": '<i>deep</i> "blue" & co', "color": "#1a3a8a", "width_mm": 0.5},
           {"name": "black", "color": "#111111", "width_mm": 0.3}]


@pytest.fixture(scope="module")
def two_tabs(tmp_path_factory, small_png):
    """Two runs started at once, as from two browser tabs, both finished: one in CMYK, one with
    the pens edited in the page (one named with markup)."""
    runs = tmp_path_factory.mktemp("runs")
    with make_client(runs) as client:
        a = start_run(client, small_png, name="tab <one>.png", points=1000)
        b = start_run(client, small_png, name="../../tab two.png", pens=MY_PENS, palette="custom",
                      points=200)
        ev_a, ev_b = events(client, a["job"]["id"]), events(client, b["job"]["id"])
        yield client, runs, (a, ev_a), (b, ev_b)


def test_a_run_streams_its_stages_and_writes_its_folder(two_tabs):
    client, runs, (a, ev), _ = two_tabs
    assert ev[-1]["type"] == "end", ev[-1]
    assert ev[-1]["state"] == "done", ev[-1]
    stages = [e["stage"] for e in ev if e["type"] == "stage"]
    assert stages[0] == "colour"
    assert {"stipple", "tour", "path", "write"} <= set(stages)
    fractions = [e["fraction"] for e in ev if e["type"] == "stage"]
    assert fractions == sorted(fractions)
    assert 0 < fractions[0] < 1
    assert all(e["remaining_s"] >= 0 for e in ev if e["type"] == "stage")
    assert all(e["next"] and e["next_s"] >= 0 for e in ev if e["type"] == "stage"
               and e["stage"] in ("colour", "stipple", "tour", "path"))
    pictures = {e["image"].split("?")[0] for e in ev if e["type"] == "picture"}
    assert pictures == {f"live/{n}.png" for n in ("channels", "stipples", "tours", "preview")}
    done = next(i for i, e in enumerate(ev) if e["type"] == "stage" and e["stage"] == "write")
    assert any(e["type"] == "picture" and e["stage"] == "preview" for e in ev[:done])
    rid = a["run"]["id"]
    folder = runs / rid
    # a slug of the name, with an id
    assert folder.parent == runs
    assert rid.endswith("-tab-one")
    for name in ("art.svg", "preview.png", "drawing.json", "report.json", ".tspbot-manifest.json"):
        assert (folder / "art" / name).is_file()
    meta = json.loads((folder / "run.json").read_text())
    assert meta["state"] == "done"
    assert meta["first_preview_s"] > 0
    r = client.get(f"/api/runs/{rid}/files/art/art.svg")
    assert r.status_code == 200
    assert r.content.startswith(b"<?xml")
    assert r.headers["content-security-policy"].startswith("sandbox")
    r = client.get(f"/api/runs/{rid}/files/art/art.svg?download=1")
    assert "attachment" in r.headers["content-disposition"]


def test_two_tabs_get_their_own_folders(two_tabs):
    client, runs, (a, _), (b, ev_b) = two_tabs
    assert ev_b[-1]["state"] == "done"
    ra, rb = a["run"]["id"], b["run"]["id"]
    # "../../" gave no path
    assert ra != rb
    assert rb.endswith("-tab-two")
    assert sorted(p.name for p in runs.iterdir() if not p.name.startswith(".")) == sorted([ra, rb])
    pens_a = json.loads((runs / ra / "art" / "report.json").read_text())["palette"]["pens"]
    pens_b = json.loads((runs / rb / "art" / "report.json").read_text())["palette"]["pens"]
    assert [p["name"] for p in pens_a] == ["cyan", "magenta", "yellow", "black"]
    # b drew with the page's pens, kept as the run's palette TOML
    assert [(p["name"], p["color"], p["width_mm"]) for p in pens_b] == \
           [(p["name"], p["color"], p["width_mm"]) for p in MY_PENS]
    assert (runs / rb / "palette.toml").is_file()
    listed = client.get("/api/runs").json()["runs"]
    assert {r["id"] for r in listed} == {ra, rb}
    assert all(r["state"] == "done" and r["figures"]["points"] > 0 for r in listed)


def test_pen_names_stay_text_in_every_page(two_tabs):
    """The markup in a pen's name is escaped in the run's report page and SVG, and is plain data
    in the API."""
    import xml.etree.ElementTree as ET

    client, _runs, _, (b, _) = two_tabs
    rid, name = b["run"]["id"], MY_PENS[0]["name"]
    html = client.get(f"/api/runs/{rid}/files/art/report.html").text
    assert "&lt;i&gt;deep&lt;/i&gt;" in html
    assert "<i>deep" not in html
    svg = ET.fromstring(client.get(f"/api/runs/{rid}/files/art/art.svg").content)
    labels = [g.get("{http://www.inkscape.org/namespaces/inkscape}label")
              for g in svg.iter("{http://www.w3.org/2000/svg}g")]
    assert f"1 {name}" in labels
    info = client.get(f"/api/runs/{rid}").json()
    assert info["figures"]["pens"][0]["name"] == name
    assert info["pens"][0]["name"] == name


def test_the_live_preview_is_the_drawing(two_tabs):
    """The live preview, built pen by pen as each path is done, shows the finished drawing as
    rendering it whole does."""
    import numpy as np
    from PIL import Image

    from tspbot.drawing import Drawing
    from tspbot.sim import render_drawing

    _, runs, (a, _), _ = two_tabs
    folder = runs / a["run"]["id"]
    drawing = Drawing.load(folder / "art")
    live = np.asarray(Image.open(folder / "live" / "preview.png").convert("RGB"), dtype=float)
    whole = render_drawing(drawing, px_per_mm=800 / max(drawing.width_mm, drawing.height_mm))
    assert live.shape == whole.shape
    assert len(drawing.layers) == 4
    diff = np.abs(live - whole)
    # uint8 rounding only
    assert diff.max() <= 4, (diff.max(), diff.mean())
    assert diff.mean() < 0.2, (diff.max(), diff.mean())
    assert (whole < 250).any(axis=2).mean() > 0.01  # and there is ink to compare


def test_the_pages_palette_choices_reach_the_pipeline(tmp_path):
    """Presets, k-means with K inks and the page's own pens become the pipeline's palette (the
    pipeline's own tests draw with each); anything else is refused."""
    from tspbot.gui.server import art_options

    assert art_options({"palette": "kmeans:3"}, None)[0].palette == "kmeans:3"
    assert art_options({"palette": "cmy+k"}, None)[0].palette == "cmy+k"
    own = tmp_path / "palette.toml"
    opts, kept = art_options({"palette": "custom", "canvas": "a4", "points": "3,000"}, own)
    assert opts.palette == str(own)
    assert kept["palette"] == "custom"
    assert opts.canvas_mm == (210.0, 297.0)
    assert opts.points == 3000
    for bad in ({"palette": "kmeans:1"}, {"palette": "custom"}, {"colour": "red"}):
        with pytest.raises(TspBotError):
            art_options(bad, None)


def test_a_changed_parameter_reruns_only_the_stages_it_affects(two_tabs):
    client, runs, (a, _), _ = two_tabs
    r = client.post("/api/runs", json={"parent": a["run"]["id"],
                                       "options": {"points": 1000, "canvas": CANVAS,
                                                   "tsp_time": 0.2}})
    assert r.status_code == 200, r.text
    ev = events(client, r.json()["job"]["id"])
    assert ev[-1]["state"] == "done", ev[-1]
    lines = [e["message"] for e in ev if e["type"] == "stage" and e["stage"] in ("stipple", "tour")]
    stipples = [m for m in lines if m.startswith("stipple")]
    tours = [m for m in lines if m.startswith("tour")]
    # the stipples are reused
    # a new TSP budget: new tours
    assert stipples
    assert all(m.endswith("(cached)") for m in stipples)
    assert tours
    assert not any(m.endswith("(cached)") for m in tours)
    new = r.json()["run"]["id"]
    assert new != a["run"]["id"]
    assert (runs / new / "art" / "art.svg").is_file()
    assert json.loads((runs / new / "run.json").read_text())["parent"] == a["run"]["id"]


def test_downloads_stay_inside_the_run(two_tabs, tmp_path):
    client, runs, (a, _), _ = two_tabs
    rid = a["run"]["id"]
    (tmp_path / "secret.txt").write_text("secret")
    (runs / rid / "art" / "link.txt").symlink_to(tmp_path / "secret.txt")
    try:
        for bad in ("../../secret.txt", "..%2F..%2Fsecret.txt", "art/.cache",
                    "art/.tspbot-manifest.json", "art/link.txt", "/etc/passwd", "art",
                    "art/../../x", "%2Fetc%2Fpasswd"):
            r = client.get(f"/api/runs/{rid}/files/{bad}")
            assert r.status_code == 404, bad
            assert b"secret" not in r.content
        for bad_run in ("..", "x", "%2E%2E", "0" * 12 + "-nope", rid + "%2F..%2F" + rid):
            assert client.get(f"/api/runs/{bad_run}").status_code == 404
    finally:
        (runs / rid / "art" / "link.txt").unlink()
    z = zipfile.ZipFile(io.BytesIO(client.get(f"/api/runs/{rid}/zip").content))
    names = z.namelist()
    assert f"{rid}/art/art.svg" in names
    assert f"{rid}/run.json" in names
    assert not any("/." in n for n in names)  # no cache, manifests or staging


def test_gcode_per_profile_and_unknown_profiles(two_tabs):
    from gcodeparser import parse_gcode_lines

    client, runs, (a, _), _ = two_tabs
    rid = a["run"]["id"]
    r = client.post(f"/api/runs/{rid}/gcode", json={"profile": "grbl"})
    assert r.status_code == 200, r.text
    files = [f for f in r.json()["files"] if f.endswith(".gcode")]
    layers = json.loads((runs / rid / "art" / "report.json").read_text())["layers"]
    assert len(files) == sum(1 for la in layers if la["points"]) >= 2
    assert "gcode-grbl/drawing.resume.json" in r.json()["files"]  # the index to resume a plot
    assert all(f.startswith("gcode-grbl/") for f in files)
    text = client.get(f"/api/runs/{rid}/files/{files[0]}").text
    assert any(line.command == ("G", 1) for line in parse_gcode_lines(text))
    r = client.post(f"/api/runs/{rid}/gcode", json={"profile": "../../etc/profile.toml"})
    assert r.status_code == 400
    assert r.json()["error"].startswith("error: unknown G-code profile")


def test_gcode_on_a_page_with_pen_wear_and_its_estimate(two_tabs):
    from gcodeparser import parse_gcode_lines

    client, _runs, (a, _), _ = two_tabs
    rid = a["run"]["id"]
    r = client.post(f"/api/runs/{rid}/gcode", json={"profile": "marlin", "paper": "a5", "fit": True,
                                                   "pen_length_m": 0.5})
    assert r.status_code == 200, r.text
    est = r.json()["estimate"]
    assert est["plotter_min"] >= est["naive_min"] > 0
    assert est["pens"]
    files = [f for f in r.json()["files"] if f.endswith(".gcode")]
    xs, ys = [], []
    for f in files:
        text = client.get(f"/api/runs/{rid}/files/{f}").text
        for ln in parse_gcode_lines(text):
            if ln.command in (("G", 0), ("G", 1)) and "X" in ln.params:
                xs.append(ln.params["X"])
                ys.append(ln.params["Y"])
    # on the A5 page
    assert min(xs) >= 0
    assert max(xs) <= 148
    assert min(ys) >= 0
    assert max(ys) <= 210
    inks = [p["ink_m"] for p in est["pens"]]
    text = "".join(client.get(f"/api/runs/{rid}/files/{f}").text for f in files)
    assert text.count("fit a fresh") >= sum(int(m // 0.5) for m in inks) - len(inks)
    for bad in ({"paper": "huge"}, {"pen_length_m": -1}, {"fit": "yes"}):
        r = client.post(f"/api/runs/{rid}/gcode", json={"profile": "grbl", **bad})
        assert r.status_code == 400
        assert r.json()["error"].startswith("error:")


def test_a_restarted_server_lists_the_earlier_runs(two_tabs):
    _, runs, (a, _), _ = two_tabs
    rid = a["run"]["id"]
    meta = json.loads((runs / rid / "run.json").read_text())
    with make_client(runs) as again:
        listed = {r["id"]: r for r in again.get("/api/runs").json()["runs"]}
        assert rid in listed
        assert listed[rid]["state"] == "done"
        assert listed[rid]["options"] == meta["options"]
        assert "art.svg" in listed[rid]["outputs"]["art"]


def test_a_run_left_running_by_a_dead_server_reads_as_interrupted(two_tabs, tmp_path):
    _, runs, (a, _), _ = two_tabs
    rid = a["run"]["id"]
    shutil.copytree(runs / rid, tmp_path / rid, symlinks=True)
    meta = json.loads((tmp_path / rid / "run.json").read_text())
    meta["state"] = "running"
    (tmp_path / rid / "run.json").write_text(json.dumps(meta))
    (tmp_path / "not-a-run").mkdir()
    (tmp_path / "0123456789ab-broken").mkdir()
    (tmp_path / "0123456789ab-broken" / "run.json").write_text("{not json")
    with make_client(tmp_path) as client:
        listed = client.get("/api/runs").json()["runs"]
        assert [r["id"] for r in listed] == [rid]
        assert listed[0]["state"] == "interrupted"
        assert "server stopped" in listed[0]["error"]
    assert json.loads((tmp_path / rid / "run.json").read_text())["state"] == "interrupted"


def test_cancel_keeps_the_outputs_whole(two_tabs):
    client, runs, (a, _), _ = two_tabs
    before = (runs / a["run"]["id"] / "art" / "art.svg").read_bytes()
    # a rerun of a, cancelled as it starts (it stops at its first stage boundary), and one queued
    # behind it, cancelled before it starts
    r = client.post("/api/runs", json={"parent": a["run"]["id"],
                                       "options": {"points": 500, "canvas": CANVAS}})
    queued = client.post("/api/runs", json={"parent": a["run"]["id"],
                                            "options": {"points": 600, "canvas": CANVAS}})
    job, other = r.json()["job"]["id"], queued.json()["job"]["id"]
    assert client.post(f"/api/jobs/{other}/cancel").status_code == 200
    with client.stream("GET", f"/api/jobs/{job}/events") as resp:
        for line in resp.iter_lines():
            if line.startswith("data:") and json.loads(line[5:]).get("type") == "started":
                assert client.post(f"/api/jobs/{job}/cancel").status_code == 200
    snap = client.get(f"/api/jobs/{job}").json()
    assert snap["state"] == "cancelled"
    assert snap["error"] is None
    assert events(client, other)[-1]["state"] == "cancelled"
    for resp in (r, queued):
        folder = runs / resp.json()["run"]["id"]
        assert json.loads((folder / "run.json").read_text())["state"] == "cancelled"
        art = folder / "art"
        assert not (art / "report.json").exists()  # nothing half written
        assert not list(art.glob(".tspbot-*"))  # no staging left
    assert (runs / a["run"]["id"] / "art" / "art.svg").read_bytes() == before
    assert client.post("/api/jobs/0000/cancel").status_code == 404


def test_a_run_does_not_wait_for_the_warm_up(tmp_path, small_png):
    """The server's warm-up job (kernels and picture libraries loaded on a tiny drawing) gives
    way as soon as a real job is asked for."""
    with make_client(tmp_path) as client:
        seen = threading.Event()

        def warm_up(job):  # as long as it is let run
            for _ in range(3000):
                job.check()
                seen.set()
                time.sleep(0.01)

        jobs = client.app.state.jobs
        warm = jobs.submit("-", "warm-up", warm_up)
        assert seen.wait(10)
        run = start_run(client, small_png, name="first.png")
        assert events(client, warm.id)[-1]["state"] == "cancelled"  # not its 30 s
        job = run["job"]["id"]
        assert client.post(f"/api/jobs/{job}/cancel").status_code == 200  # enough seen
        assert events(client, job)[-1]["state"] in ("cancelled", "done")


def test_pipeline_errors_are_one_line(tmp_path, small_png):
    with make_client(tmp_path) as client:
        # refused before a run folder exists: the ArtOptions check, as on the CLI
        tok = client.post("/api/images?name=a.png", content=small_png).json()["image"]
        r = client.post("/api/runs", json={"image": tok, "options": {"kappa_eps": 0.001}})
        assert r.status_code == 400
        assert r.json()["error"].startswith("error: --kappa-eps must be a curvature from 0.1")
        for pal in ("/etc/passwd", "../x.toml", "kmeans:99"):
            r = client.post("/api/runs", json={"image": tok, "options": {"palette": pal}})
            assert r.status_code == 400
            assert r.json()["error"].startswith("error: unknown palette")
        assert not any(p.name != ".uploads" for p in tmp_path.iterdir())
        # a truncated PNG passes the header check and fails in the pipeline: the same one line
        r = client.post("/api/images?name=cut.png", content=small_png[: len(small_png) // 2])
        r = client.post("/api/runs", json={"image": r.json()["image"],
                                           "options": {"points": 300, "canvas": CANVAS}})
        ev = events(client, r.json()["job"]["id"])
        err = ev[-1]["error"]
        assert ev[-1]["state"] == "failed"
        assert err.startswith("error: cannot decode image ")
        assert "\n" not in err
        assert "truncated" in err


def test_uploads_are_checked_before_work(tmp_path, small_png):
    from PIL import Image

    with make_client(tmp_path, max_upload_bytes=200_000, max_pixels=10_000) as client:
        r = client.post("/api/images?name=notes.png", content=b"just some text, not an image")
        assert r.status_code == 400
        assert "not an image" in r.json()["error"]
        r = client.post("/api/images?name=big.bin", content=b"\0" * 200_001)
        assert r.status_code == 413
        assert r.json()["error"] == ("error: the file is 0.191 MiB, above the upload limit of "
                                     "0.191 MiB; choose a smaller image")
        buf = io.BytesIO()
        Image.new("RGB", (200, 100), "white").save(buf, format="PNG")
        r = client.post("/api/images?name=wide.png", content=buf.getvalue())
        assert r.status_code == 400
        assert "megapixels, above the limit" in r.json()["error"]
        buf = io.BytesIO()
        Image.new("RGB", (8, 8)).save(buf, format="ICO")
        r = client.post("/api/images?name=x.ico", content=buf.getvalue())
        assert r.status_code == 400
        assert "not accepted" in r.json()["error"]
        r = client.post("/api/images?name=ok.png", content=small_png)
        assert r.status_code == 200
        assert (r.json()["width"], r.json()["height"]) == (96, 75)
        assert sorted(p.name for p in (tmp_path / ".uploads").iterdir()) == [r.json()["image"]]


def test_cross_site_requests_are_refused(tmp_path, small_png):
    with make_client(tmp_path) as client:
        r = client.post("/api/images?name=a.png", content=small_png,
                        headers={"origin": "http://evil.example"})
        assert r.status_code == 403
        r = client.get("/api/runs", headers={"host": "evil.example"})
        assert r.status_code == 400  # DNS rebinding: not the bound host
        r = client.get("/")
        assert "script-src 'self'" in r.headers["content-security-policy"]
        assert r.headers["x-content-type-options"] == "nosniff"
        page = client.get("/static/app.js").text
        assert "innerHTML" not in page
        assert "insertAdjacentHTML" not in page


def test_the_page_loads_nothing_from_elsewhere():
    """Works offline: the page's scripts, styles and images are the package's own (no CDN)."""
    import re
    from importlib import resources

    static = resources.files("tspbot") / "gui" / "static"
    html = (static / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"]*)"', html)
    assert "/static/app.js" in refs
    assert "/static/style.css" in refs
    assert all(r.startswith(("/static/", "data:")) for r in refs), refs
    for name in ("index.html", "app.js", "style.css"):
        text = (static / name).read_text()
        assert not re.search(r"https?://|@import|url\(", text), name


def test_palette_toml_from_the_page_keeps_names_as_data(tmp_path):
    import tomllib

    from tspbot.colour.palette import parse_palette

    pens = [{"name": '<b>red</b> "quoted" = x', "color": "#CC2200", "width_mm": 0.5},
            {"name": "blue", "color": "#0033aa", "width_mm": 0.3}]
    with make_client(tmp_path) as client:
        r = client.post("/api/palette", json={"pens": pens})
        assert r.status_code == 200
        assert "attachment" in r.headers["content-disposition"]
        pal = parse_palette(tomllib.loads(r.text))
        assert [(p.name, p.color, p.width_mm) for p in pal.pens] == \
               [('<b>red</b> "quoted" = x', "#cc2200", 0.5), ("blue", "#0033aa", 0.3)]
        for bad, what in (([{"name": "x\u202e", "color": "#000000"}], "invisible"),
                          ([{"name": "x", "color": "red; rm"}], "hex colour"),
                          ([], "no pens"),
                          ([{"name": "w", "color": "#ffffff"}], "as light as the paper")):
            r = client.post("/api/palette", json={"pens": bad})
            assert r.status_code == 400, r.json()
            assert what in r.json()["error"], r.json()
        cfg = client.get("/api/config").json()
        assert "cmy+k" in cfg["palettes"]
        assert "dual-ur5e" in cfg["cells"]
        assert "grbl" in cfg["gcode_profiles"]


def test_kmeans_suggests_pens(tmp_path, small_png):
    with make_client(tmp_path) as client:
        tok = client.post("/api/images?name=a.png", content=small_png).json()["image"]
        r = client.post(f"/api/images/{tok}/kmeans", json={"k": 3})
        assert r.status_code == 200
        assert len(r.json()["pens"]) <= 3
        assert all(p["color"].startswith("#") for p in r.json()["pens"])
        assert client.post("/api/images/../x/kmeans", json={"k": 3}).status_code == 404
        r = client.post("/api/images/0123456789abcdef01234567.png/kmeans", json={"k": 3})
        assert r.status_code == 400
        assert "drop the image again" in r.json()["error"]


@pytest.mark.slow
def test_plan_in_a_cell(two_tabs, tmp_path):
    client, runs, (a, _), (b, _) = two_tabs
    rid = a["run"]["id"]
    r = client.post(f"/api/runs/{rid}/plan", json={"cell": "../cells/x"})
    assert r.status_code == 400
    assert "unknown cell" in r.json()["error"]
    r = client.post(f"/api/runs/{rid}/plan", json={"cell_toml": "not = [toml"})
    assert r.status_code == 400
    assert "not valid TOML" in r.json()["error"]
    # a cell file from the page: the dual-UR5e preset under a name of its own
    from importlib import resources

    preset = (resources.files("tspbot") / "data" / "cells" / "dual-ur5e.toml").read_text()
    cell_toml = preset.replace('name = "dual-ur5e"', 'name = "studio-cell"', 1)
    r = client.post(f"/api/runs/{rid}/plan", json={"cell_toml": cell_toml, "speed": 1.0})
    assert r.status_code == 200, r.text
    # a preset plan asked for meanwhile waits in the queue; cancelled there, it changes nothing
    queued = client.post(f"/api/runs/{rid}/plan", json={"cell": "dual-ur5e"}).json()["job"]["id"]
    assert client.post(f"/api/jobs/{queued}/cancel").status_code == 200
    ev = events(client, r.json()["job"]["id"])
    assert ev[-1]["state"] == "done", ev[-1]
    assert [e["stage"] for e in ev if e["type"] == "stage"] == \
           ["place", "motion", "validate", "simulate", "wrote"]
    assert next(e["message"] for e in ev if e.get("stage") == "place").split()[1] == "studio-cell:"
    assert events(client, queued)[-1]["state"] == "cancelled"
    info = client.get(f"/api/runs/{rid}").json()
    for name in ("reach.png", "sim.png", "animation.html", "report.html", "programs"):
        assert name in info["outputs"]["plan"]
    # the latest plan job
    assert info["outputs"]["programs"]
    assert info["plan_cell"] == "cell file"
    assert info["plan_state"] == "cancelled"
    assert info["plan_error"] is None
    assert json.loads((runs / rid / "plan" / "report.json").read_text())["cell"] == "studio-cell"
    page = client.get(f"/api/runs/{rid}/files/plan/animation.html")
    assert page.status_code == 200
    assert page.headers["content-security-policy"].startswith("sandbox")
    assert Path(runs / rid / "plan" / "report.json").is_file()
    _check_bag_download(client, runs / rid, tmp_path)
    # the other plan folders download the same way; a run without a plan has none
    r = client.get(f"/api/runs/{rid}/zip/trajectories")
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    assert {"trajectories/left.csv", "trajectories/right.csv"} <= set(names)
    assert all(n.startswith("trajectories/") for n in names)
    other = b["run"]["id"]
    r = client.get(f"/api/runs/{other}/zip/rosbag2_plan")
    assert r.status_code == 404
    assert "plan it first" in r.json()["error"]
    for bad in ("%2E%2E", "..%2Fart", "art", "rosbag2_plan%2F..", ".cache", "plan"):
        assert client.get(f"/api/runs/{rid}/zip/{bad}").status_code == 404, bad


def _check_bag_download(client, run_dir: Path, tmp_path: Path) -> None:
    """The bag downloads on its own as a zip that unzips to a rosbag2 folder, which rosbags'
    AnyReader reads back with the plan's own messages (what ``ros2 bag play`` would replay)."""
    from rosbags.highlevel import AnyReader

    r = client.get(f"/api/runs/{run_dir.name}/zip/rosbag2_plan")
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/zip"
    assert f'filename="{run_dir.name}-rosbag2_plan.zip"' in r.headers["content-disposition"]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    names = z.namelist()
    assert "rosbag2_plan/metadata.yaml" in names
    assert all(n.startswith("rosbag2_plan/") for n in names)
    z.extractall(tmp_path / "unzipped")
    bag = tmp_path / "unzipped" / "rosbag2_plan"
    original = run_dir / "plan" / "rosbag2_plan"
    assert sorted(p.name for p in bag.iterdir()) == sorted(p.name for p in original.iterdir())

    def read(folder: Path) -> dict[str, list]:
        out: dict[str, list] = {}
        with AnyReader([folder]) as reader:
            for conn, stamp, raw in reader.messages():
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.msgtype == "trajectory_msgs/msg/JointTrajectory":
                    out.setdefault(conn.topic, []).append(
                        (stamp, list(msg.joint_names), [list(p.positions) for p in msg.points]))
                else:
                    out.setdefault(conn.topic, []).append((stamp, conn.msgtype))
        return out

    got = read(bag)
    trajectories = {t: m for t, m in got.items() if m and len(m[0]) == 3}
    assert len(trajectories) == 2  # one joint trajectory topic per arm of the dual-UR5e cell
    assert all(len(p) > 0 for msgs in trajectories.values() for _, _, p in msgs)
    assert got == read(original)


def test_reach_of_a_preset_before_planning(tmp_path):
    """The reachability figure of a preset cell, before any plan; only preset names are accepted."""
    with make_client(tmp_path) as client:
        _check_reach(client)


def _check_reach(client):
    import numpy as np
    from PIL import Image

    r = client.get("/api/cells/dual-ur5e/reach.png")
    assert r.status_code == 200
    assert r.headers["content-type"] == "image/png"
    im = np.asarray(Image.open(io.BytesIO(r.content)).convert("RGB"))
    assert im.shape[0] > 100
    assert im.shape[1] > 100
    # the two arms' colours and the shared (red) region are all in the figure, and the canvas outline
    assert (np.all(im == [0, 0, 0], axis=2)).any()
    assert len(np.unique(im.reshape(-1, 3), axis=0)) >= 4
    for bad in ("..%2F..%2Fetc", "no-such-cell", "dual-ur5e.toml"):
        assert client.get(f"/api/cells/{bad}/reach.png").status_code == 404
