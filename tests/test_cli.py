"""The CLI contract: every command's --help, one clear error line for bad input, no traceback."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from tspbot.cli import main

COMMANDS = [[], ["demo"], ["art"], ["stipple"], ["tsp"], ["plan"], ["export"], ["export", "gcode"],
            ["export", "svg"], ["cell"], ["cell", "show"], ["cell", "list"], ["palettes"], ["open"]]


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: " ".join(c) or "tspbot")
def test_help(cmd):
    r = CliRunner().invoke(main, [*cmd, "--help"])
    assert r.exit_code == 0, r.output
    assert "Usage:" in r.output


def _err(args, tmp_path):
    r = CliRunner().invoke(main, args, catch_exceptions=False)
    assert r.exit_code != 0
    assert "Traceback" not in r.output
    return r.output


def test_zero_byte_image(tmp_path):
    img = tmp_path / "empty.png"
    img.write_bytes(b"")
    out = _err(["art", str(img), "-o", str(tmp_path / "o"), "-q"], tmp_path)
    assert "error:" in out
    assert "empty" in out.lower()
    assert not (tmp_path / "o" / "art.svg").exists()


def test_text_named_png(tmp_path):
    img = tmp_path / "fake.png"
    img.write_text("hello, I am not an image\n")
    out = _err(["art", str(img), "-o", str(tmp_path / "o"), "-q"], tmp_path)
    assert "error:" in out
    assert "image" in out.lower()


def test_missing_image(tmp_path):
    out = _err(["art", str(tmp_path / "nope.jpg"), "-o", str(tmp_path / "o"), "-q"], tmp_path)
    assert "error:" in out


@pytest.mark.parametrize("args,word", [
    (["--points", "0"], "points"),
    (["--points", "-5"], "points"),
    (["--canvas", "0x10mm"], "canvas"),
    (["--palette", "nonsense-palette"], "palette"),
    (["--palette", "kmeans:0"], "kmeans"),
    (["--tsp-time", "-1"], "tsp-time"),
])
def test_bad_options(tmp_path, args, word):
    import numpy as np
    from PIL import Image

    img = tmp_path / "img.png"
    Image.fromarray((np.random.default_rng(0).uniform(size=(16, 16, 3)) * 255).astype("uint8")).save(img)
    out = _err(["art", str(img), "-o", str(tmp_path / "o"), "-q", *args], tmp_path)
    assert word in out.lower(), out
    assert not (tmp_path / "o" / "report.json").exists()


def test_unknown_cell():
    r = CliRunner().invoke(main, ["cell", "show", "no-such-cell"])
    assert r.exit_code != 0
    assert "Traceback" not in r.output
    assert "no-such-cell" in r.output
