"""The page in a real browser: Playwright for Python driving Debian's chromium.

Without a browser (no playwright package, no chromium binary, or one that cannot start here) every
test here skips and says why; none passes without having run.
"""

from __future__ import annotations

import base64
import io
import json
import threading
import time
from pathlib import Path

import pytest
from browser_support import launched

pytest.importorskip("starlette", reason="the gui extra (starlette) is not installed")
pytest.importorskip("sse_starlette", reason="the gui extra (sse-starlette) is not installed")

SAMPLE = Path(__file__).resolve().parents[2] / "src/tspbot/data/starry_night_576x448.jpg"
MAX_UPLOAD = 1 * 2**20
MAX_PIXELS = 2_000_000


@pytest.fixture(scope="module")
def browser():
    with launched() as b:
        yield b


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    import uvicorn

    from tspbot.gui import listen
    from tspbot.gui.server import Settings, create_app

    runs = tmp_path_factory.mktemp("runs")
    sock = listen("127.0.0.1", 0)  # the port is the server's from here on: no race for it
    port = sock.getsockname()[1]
    app = create_app(Settings(runs, max_upload_bytes=MAX_UPLOAD, max_pixels=MAX_PIXELS))
    srv = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    t = threading.Thread(target=srv.run, kwargs={"sockets": [sock]}, daemon=True)
    t.start()
    deadline = time.time() + 20
    while not srv.started and time.time() < deadline:
        time.sleep(0.05)
    assert srv.started, "the app did not start"
    yield f"http://127.0.0.1:{port}", runs
    srv.should_exit = True
    t.join(10)
    sock.close()


@pytest.fixture
def page(browser, server):
    ctx = browser.new_context(accept_downloads=True)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    pg.goto(server[0] + "/")
    pg.wait_for_selector("body[data-ready='1']")
    yield pg
    ctx.close()
    assert not errors, errors  # no script error on the page


def drop(page, data: bytes, name: str, mime: str) -> None:
    """Drop a file on the drop zone, as a drag from the desktop does."""
    page.evaluate(
        """([b64, name, mime]) => {
            const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
            const dt = new DataTransfer();
            dt.items.add(new File([bytes], name, { type: mime }));
            document.querySelector("#drop").dispatchEvent(
                new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
        }""",
        [base64.b64encode(data).decode(), name, mime])


def test_drop_draw_and_download_the_svg(page, server, tmp_path):
    import vpype

    drop(page, SAMPLE.read_bytes(), SAMPLE.name, "image/jpeg")
    page.wait_for_selector("#image-info:has-text('576 × 448 px')")
    page.fill("#points", "2000")
    page.fill("#canvas", "120x100mm")  # a smaller page than the default: less to write
    page.click("#run")
    page.wait_for_selector("#stages figure[data-stage='channels'] img:not([hidden])",
                           timeout=60_000)
    page.wait_for_selector("#preview:not([hidden])", timeout=120_000)
    assert page.locator("#bar").evaluate("e => parseFloat(e.style.width)") > 0
    page.wait_for_selector("#stage-line:text-is('done')", timeout=120_000)
    # every stage's picture has loaded (the finished run's own pictures replace the live ones)
    page.wait_for_function("""() => [...document.querySelectorAll('#stages figure img')]
        .every((e) => !e.hidden && e.complete && e.naturalWidth > 0)""", timeout=60_000)
    assert page.locator("#run-error").text_content() == ""
    # the robot step shows the preset cell's reach and largest canvas before any plan
    page.wait_for_function("() => { const e = document.querySelector('#reach');"
                           " return !e.hidden && e.complete && e.naturalWidth > 100; }",
                           timeout=120_000)
    with page.expect_download() as dl:
        page.click("#downloads a[data-file='art.svg']")
    svg = tmp_path / "art.svg"
    dl.value.save_as(svg)
    doc = vpype.read_multilayer_svg(str(svg), quantization=0.1)
    assert len(doc.layers) == 4
    assert all(len(layer) > 0 for layer in doc.layers.values())
    w, h = doc.page_size
    # mm, as asked
    assert abs(w / 96 * 25.4 - 120) < 0.5
    assert abs(h / 96 * 25.4 - 100) < 0.5
    report = server[1] / page.evaluate("state.run.id") / "art" / "report.json"
    assert 1900 <= json.loads(report.read_text())["totals"]["points"] <= 2100


def test_cancel_a_job(page, server):
    from PIL import Image

    buf = io.BytesIO()  # a small image: the job's first stage boundary comes soon
    Image.open(SAMPLE).resize((96, 75)).save(buf, format="PNG")
    drop(page, buf.getvalue(), "cancel me.png", "image/png")
    page.wait_for_selector("#image-info:has-text('96 × 75 px')")
    page.fill("#points", "2000")
    page.click("#run")
    page.wait_for_selector("#cancel:not([disabled])")
    page.click("#cancel")
    page.wait_for_selector("#stage-line:text-is('cancelled')", timeout=60_000)
    assert page.locator("#run-error").text_content() == ""
    run = next(p for p in server[1].iterdir() if p.name.endswith("-cancel-me"))
    assert json.loads((run / "run.json").read_text())["state"] == "cancelled"
    assert not (run / "art" / "report.json").exists()
    page.wait_for_selector(f"#runs li[data-run='{run.name}'] .state:text-is('cancelled')")


def test_oversized_and_non_image_uploads_show_their_error(page):
    from PIL import Image

    err = page.locator("#image-error")
    # refused in the page, before any upload
    drop(page, b"\x89PNG" + b"\0" * (MAX_UPLOAD + 10), "huge.png", "image/png")
    page.wait_for_selector("#image-error:has-text('above the upload limit of 1 MiB')")
    assert page.locator("#run").is_disabled()
    drop(page, b"these are notes, not a picture", "notes.png", "image/png")  # refused by the server
    page.wait_for_selector("#image-error:has-text('not an image that can be read')")
    assert err.text_content().startswith("error: ")
    buf = io.BytesIO()
    Image.new("RGB", (2000, 1500), "white").save(buf, format="PNG")  # small file, too many pixels
    drop(page, buf.getvalue(), "wide.png", "image/png")
    page.wait_for_selector("#image-error:has-text('megapixels, above the limit of 2')")
    drop(page, b"plain text", "notes.txt", "text/plain")
    page.wait_for_selector("#image-error:has-text('notes.txt is not an image')")
    assert page.locator("#run").is_disabled()


def test_a_pen_name_with_markup_shows_as_text(page, tmp_path):
    import tomllib

    evil = '<img src=x onerror="window.__pwned=1"><b>bold</b>'
    page.select_option("#palette", "cmy+k")
    page.click("#pen-edit")
    page.locator("#pens tbody tr").first.locator("input").first.fill(evil)
    first = page.locator("#swatches .swatch").first
    assert first.text_content() == evil
    assert page.locator("#swatches b, #swatches img, #pens b").count() == 0
    assert page.evaluate("window.__pwned") is None
    with page.expect_download() as dl:
        page.click("#pen-save")
    path = tmp_path / "palette.toml"
    dl.value.save_as(path)
    pens = tomllib.loads(path.read_text())["pen"]
    assert pens[0]["name"] == evil
    assert len(pens) == 4


def test_compare_two_runs_side_by_side(page, server):
    """Two runs of one image, the second from the first with another d_eps, ticked in the runs
    list: the page shows both drawings with their parameters side by side."""
    from PIL import Image

    base = server[0]
    buf = io.BytesIO()
    Image.open(SAMPLE).resize((96, 75)).save(buf, format="PNG")
    token = page.request.post(f"{base}/api/images?name=pair.png", data=buf.getvalue()).json()

    def run(**body):
        res = page.request.post(f"{base}/api/runs", data=body).json()
        page.request.get(f"{base}/api/jobs/{res['job']['id']}/events", timeout=300_000)  # once it ended
        return res["run"]["id"]

    opts = {"points": 200, "canvas": "80x62.5mm", "d_eps": 0.5}
    first = run(image=token["image"], name="pair.png", options=opts)
    second = run(parent=first, options={**opts, "d_eps": 0.3})
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    for rid in (first, second):
        page.check(f"#runs li[data-run='{rid}'] input")
    page.wait_for_selector("#compare:not([hidden])")
    sides = page.locator("#compare .side")
    assert sides.count() == 2
    shown = set()
    for i in range(2):
        side = sides.nth(i)
        assert side.locator("h3").text_content() == "pair.png"
        rows = dict(zip(side.locator("dt").all_text_contents(), side.locator("dd").all_text_contents(), strict=True))
        shown.add(rows["d_eps"])
        assert rows["points"] == "200"
        assert int(rows["stipples"]) > 0
        side.locator("img").evaluate("e => e.decode()")  # the drawing's picture has loaded
        assert side.locator("img").evaluate("e => e.naturalWidth") > 0
    assert shown == {"0.5", "0.3"}
