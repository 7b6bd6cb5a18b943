"""Fixtures of the web app's tests: the app on a temporary runs folder, small images, job events."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

SAMPLE = Path(__file__).resolve().parents[2] / "src/tspbot/data/starry_night_576x448.jpg"
#: The canvas of the API tests' runs: writing the outputs (preview, fidelity, stage pictures at
#: 150 dpi) costs by the canvas' area, and nothing these tests check depends on its size.
CANVAS = "80x62.5mm"


@pytest.fixture(scope="session")
def small_png() -> bytes:
    """Starry Night at 96 x 75 px: every stage runs in well under a second."""
    from PIL import Image

    buf = io.BytesIO()
    Image.open(SAMPLE).convert("RGB").resize((96, 75)).save(buf, format="PNG")
    return buf.getvalue()


class Helpers:
    """The helpers below, as a fixture (test modules import nothing from each other)."""

    @staticmethod
    def make_client(runs: Path, **settings):
        return make_client(runs, **settings)

    @staticmethod
    def events(client, job_id: str) -> list[dict]:
        return events(client, job_id)

    canvas = CANVAS

    @staticmethod
    def start_run(client, image: bytes, name: str = "starry.png", pens=None, **options) -> dict:
        return start_run(client, image, name, pens, **options)


@pytest.fixture(scope="session")
def gui() -> Helpers:
    return Helpers()


def make_client(runs: Path, **settings):
    from starlette.testclient import TestClient

    from tspbot.gui.server import Settings, create_app

    return TestClient(create_app(Settings(runs, **settings)))


def events(client, job_id: str) -> list[dict]:
    """Every event of the job, read from its server-sent event stream until the job ends."""
    out = []
    with client.stream("GET", f"/api/jobs/{job_id}/events") as resp:
        assert resp.status_code == 200
        assert resp.headers["content-type"].startswith("text/event-stream")
        for line in resp.iter_lines():
            if line.startswith("data:"):
                out.append(json.loads(line[5:]))
    return out


def start_run(client, image: bytes, name: str = "starry.png", pens=None, **options) -> dict:
    """Upload ``image`` and start a run of it (``pens``: the page's own pens, for palette
    "custom")."""
    r = client.post(f"/api/images?name={name}", content=image)
    assert r.status_code == 200, r.text
    body = {"image": r.json()["image"], "name": name,
            "options": {"points": 250, "canvas": CANVAS, **options}}
    if pens is not None:
        body["pens"] = pens
    r = client.post("/api/runs", json=body)
    assert r.status_code == 200, r.text
    return r.json()
