"""Every error path of the CLI gives one clear line, a non-zero exit code, no traceback, no output.

Each case runs the real command through ``click.testing.CliRunner`` on :data:`tspbot.cli.main`; one
case runs the installed ``tspbot`` in a subprocess to check that nothing reaches stderr but the line.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from robust_helpers import (
    assert_clean_error,
    bomb_png,
    invoke,
    leftovers,
    part_files,
    png_bytes,
    sample_image,
)

CELLS = Path(__file__).resolve().parents[2] / "src" / "tspbot" / "data" / "cells"


# --- bad images ------------------------------------------------------------------------------------
def _make_bad_image(kind: str, tmp_path: Path) -> Path:
    good = png_bytes(sample_image())
    p = tmp_path / f"{kind}.png"
    if kind == "zero-byte":
        p.write_bytes(b"")
    elif kind == "text":
        p.write_text("this is a text file, not a picture\n")
    elif kind == "truncated":
        p.write_bytes(good[: len(good) // 2])
    elif kind == "corrupt":
        p.write_bytes(good[:8] + bytes(len(good) - 8))  # valid signature, zeroed chunks
    elif kind == "directory":
        p.mkdir()
    elif kind == "missing":
        pass
    elif kind == "dangling-link":
        p.symlink_to(tmp_path / "no-such-target.png")
    else:  # pragma: no cover
        raise AssertionError(kind)
    return p


@pytest.mark.parametrize("kind,words", [
    ("zero-byte", ["empty"]),
    ("text", ["not an image"]),
    ("truncated", ["truncated"]),
    ("corrupt", ["corrupt.png"]),
    ("directory", ["directory"]),
    ("missing", ["missing.png"]),
    ("dangling-link", ["dangling-link.png"]),
])
def test_bad_image(tmp_path, kind, words):
    img = _make_bad_image(kind, tmp_path)
    out = tmp_path / "out"
    r = invoke(["art", img, "-o", out, "-q", "--points", "50"])
    assert_clean_error(r, *words)
    assert leftovers(out) == []
    assert part_files(tmp_path) == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="running as root: file permissions do not stop reading")
def test_unreadable_image(tmp_path):
    img = tmp_path / "secret.png"
    img.write_bytes(png_bytes(sample_image()))
    img.chmod(0)
    try:
        r = invoke(["art", img, "-o", tmp_path / "out", "-q", "--points", "50"])
        assert_clean_error(r, "secret.png")
    finally:
        img.chmod(0o600)


def test_decompression_bomb_is_refused(tmp_path):
    img = tmp_path / "bomb.png"
    img.write_bytes(bomb_png(100_000, 100_000))
    out = tmp_path / "out"
    line = assert_clean_error(invoke(["art", img, "-o", out, "-q"]), "megapixels")
    assert leftovers(out) == []
    # the size it claims is stated (100,000 x 100,000 px = 1e+04 megapixels)
    assert any(s in line for s in ("1e+04", "10000", "10,000", "100000", "100,000")), line


def test_decompression_bomb_override_is_a_cli_flag(tmp_path):
    """The refusal must name an override the *CLI user* can type, and that flag must exist."""
    from tspbot.cli import main

    img = tmp_path / "bomb.png"
    img.write_bytes(bomb_png(100_000, 100_000))
    line = assert_clean_error(invoke(["art", img, "-o", tmp_path / "out", "-q"]))
    flags = {o for p in main.commands["art"].params for o in p.opts}
    override = sorted(f for f in flags if "huge" in f or "max-pixels" in f or "allow" in f)
    assert override, f"`tspbot art` has no option to accept a huge image; options: {sorted(flags)}"
    assert any(f in line for f in override), f"the error line names no CLI flag: {line!r}"


# --- invalid options -------------------------------------------------------------------------------
@pytest.mark.parametrize("args,words", [
    (["--points", "0"], ["--points", "positive"]),
    (["--points", "-5"], ["--points", "positive"]),
    (["--canvas", "0x10mm"], ["canvas", "positive"]),
    (["--canvas", "10x0mm"], ["canvas", "positive"]),
    (["--canvas", "-10x10mm"], ["canvas", "positive"]),
    (["--canvas", "banana"], ["canvas"]),
    (["--palette", "no-such-palette"], ["palette", "no-such-palette"]),
    (["--palette", "kmeans:0"], ["kmeans"]),
    (["--palette", "kmeans:x"], ["kmeans"]),
    (["--palette", "missing-file.toml"], ["missing-file.toml"]),
    (["--stippler", "magic"], ["stippler"]),
    (["--tsp-time", "-1"], ["tsp-time", "positive"]),
    (["--tsp-time", "0"], ["tsp-time", "positive"]),
    (["--tsp-time", "nan"], ["tsp-time"]),
    (["--d-eps", "-1"], ["d_eps"]),
    (["--kappa-eps", "0"], ["kappa"]),
    (["--kappa-eps", "-2"], ["kappa"]),
    (["--points", "many"], ["points"]),
])
def test_bad_art_option(tmp_path, image_file, args, words):
    out = tmp_path / "out"
    r = invoke(["art", image_file, "-o", out, "-q", *args])
    assert_clean_error(r, *words)
    assert leftovers(out) == []
    assert part_files(tmp_path) == []


@pytest.mark.parametrize("args,words", [
    (["stipple", "{img}", "--points", "0", "-o", "{tmp}/s.csv"], ["--points"]),
    (["stipple", "{img}", "--points", "-1", "-o", "{tmp}/s.csv"], ["--points"]),
    (["tsp", "{img}", "--time", "-1", "-o", "{tmp}/t.tour"], ["--time"]),
    (["tsp", "{img}", "--time", "0", "-o", "{tmp}/t.tour"], ["--time"]),
    (["tsp", "{img}", "-o", "{tmp}/t.tour"], ["img.png"]),  # a PNG is not a TSPLIB instance
    (["cell", "show", "no-such-cell"], ["no-such-cell"]),
    (["plan", "{tmp}", "--cell", "dual-ur5e", "--speed", "0", "-o", "{tmp}/plan"], ["--speed"]),
    (["plan", "{tmp}", "--cell", "dual-ur5e", "--speed", "1.5", "-o", "{tmp}/plan"], ["--speed"]),
    (["plan", "{tmp}", "--cell", "dual-ur5e", "-o", "{tmp}/plan"], ["drawing"]),  # not an art dir
    (["export", "svg", "{tmp}", "-o", "{tmp}/a.svg"], ["drawing"]),
    (["export", "gcode", "{tmp}", "-o", "{tmp}/g"], ["drawing"]),
])
def test_bad_other_command(tmp_path, image_file, args, words):
    args = [a.format(img=image_file, tmp=tmp_path) for a in args]
    assert_clean_error(invoke(args), *words)
    assert not (tmp_path / "plan").exists()
    assert not (tmp_path / "s.csv").exists()
    assert not (tmp_path / "t.tour").exists()
    assert not (tmp_path / "a.svg").exists()
    assert part_files(tmp_path) == []


# --- palette files ---------------------------------------------------------------------------------
PALETTES = {
    "bad-colour": ('[[pen]]\nname = "a"\ncolor = "#zzzzzz"\nwidth_mm = 0.3\n', ["#zzzzzz"]),
    "duplicate-pen": ('[[pen]]\nname = "a"\ncolor = "#000000"\n[[pen]]\nname = "a"\ncolor = "#ff0000"\n',
                      ["duplicate", "'a'"]),
    "no-pens": ('paper = "#ffffff"\n', ["no pens"]),
    "invalid-toml": ('[[pen]\nname = \n', ["toml"]),
    "negative-width": ('[[pen]]\nname = "a"\ncolor = "#000000"\nwidth_mm = -0.3\n', ["width"]),
    "pen-without-colour": ('[[pen]]\nname = "a"\n', ["colo"]),
}


@pytest.mark.parametrize("kind", sorted(PALETTES))
def test_bad_palette_file(tmp_path, image_file, kind):
    text, words = PALETTES[kind]
    pal = tmp_path / f"{kind}.toml"
    pal.write_text(text)
    out = tmp_path / "out"
    assert_clean_error(invoke(["art", image_file, "-o", out, "-q", "--palette", pal]), f"{kind}.toml",
                       *words)
    assert leftovers(out) == []
    assert part_files(tmp_path) == []


# --- cell files ------------------------------------------------------------------------------------
def _cell_variant(tmp_path: Path, name: str, old: str | None, new: str) -> Path:
    base = (CELLS / "dual-ur5e.toml").read_text()
    if old is not None:
        assert old in base, f"fixture out of date: {old!r} not in dual-ur5e.toml"
        base = base.replace(old, new)
    else:
        base = new
    p = tmp_path / f"{name}.toml"
    p.write_text(base)
    return p


CELL_CASES = {
    "bad-toml": (None, "name = [\n", ["toml"]),
    "unknown-model": ('model = "ur5e"', 'model = "ur99"', ["ur99"]),
    "negative-size": ("max_size_mm = [1000.0, 700.0]", "max_size_mm = [-1000.0, 700.0]", ["max_size_mm"]),
    "negative-tcp": ("tcp = 0.20", "tcp = -0.20", ["tcp"]),
    "no-robots": (None, 'name = "empty"\n[canvas]\nxyz = [0, 0, 0]\nrpy_deg = [0, 0, 0]\n', ["robot"]),
}


@pytest.mark.parametrize("kind", sorted(CELL_CASES))
def test_bad_cell_file_show(tmp_path, kind):
    old, new, words = CELL_CASES[kind]
    cell = _cell_variant(tmp_path, kind, old, new)
    assert_clean_error(invoke(["cell", "show", cell]), f"{kind}.toml", *words)


@pytest.fixture(scope="module")
def art_dir(tmp_path_factory) -> Path:
    """A small finished art directory (`tspbot art` at 200 points)."""
    d = tmp_path_factory.mktemp("art")
    img = d / "img.png"
    img.write_bytes(png_bytes(sample_image()))
    r = invoke(["art", img, "--points", "200", "-q", "-o", d / "art"])
    assert r.exit_code == 0, r.output
    return d / "art"


@pytest.mark.parametrize("kind", ["bad-toml", "unknown-model", "negative-size"])
def test_bad_cell_file_plan(tmp_path, art_dir, kind):
    old, new, words = CELL_CASES[kind]
    cell = _cell_variant(tmp_path, kind, old, new)
    plan = tmp_path / "plan"
    assert_clean_error(invoke(["plan", art_dir, "--cell", cell, "-o", plan, "--no-animation", "-q"]),
                       *words)
    assert not plan.exists()
    assert part_files(tmp_path) == []


def test_unreachable_canvas(tmp_path, art_dir):
    """A canvas 28 m away from both arms: a reachability error, and no plan directory."""
    cell = _cell_variant(tmp_path, "far", "xyz = [-0.50, 0.10, 0.0]", "xyz = [20.0, 20.0, 0.0]")
    plan = tmp_path / "plan"
    line = assert_clean_error(invoke(["plan", art_dir, "--cell", cell, "-o", plan, "--no-animation",
                                      "-q"]), "reach")
    assert "canvas" in line
    assert not plan.exists()
    assert part_files(tmp_path) == []


def test_ik_failure(tmp_path, art_dir, monkeypatch):
    """An IK failure inside the planner (as `RobotModel.follow` raises it) is one line, no plan dir."""
    from tspbot.errors import IKError
    from tspbot.robot import RobotModel

    def follow(self, poses, *args, **kwargs):
        raise IKError("no continuous IK solution at pose 17 of 40 (the wrist would flip); "
                      "move the canvas closer to the arm")

    monkeypatch.setattr(RobotModel, "follow", follow)
    plan = tmp_path / "plan"
    assert_clean_error(invoke(["plan", art_dir, "--cell", "dual-ur5e", "-o", plan, "--no-animation",
                               "-q"]), "pose 17")
    assert not plan.exists()
    assert part_files(tmp_path) == []


# --- error classes, -v and the real executable -------------------------------------------------------
def test_internal_error_is_one_line_exit_1(tmp_path, image_file, monkeypatch):
    import tspbot.pipeline

    def boom(*a, **k):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(tspbot.pipeline, "art", boom)
    line = assert_clean_error(invoke(["art", image_file, "-o", tmp_path / "out", "-q"]),
                              "internal error", "simulated bug", "-v", code=1)
    assert line.startswith("internal error:")


def test_verbose_shows_the_exception(tmp_path):
    img = _make_bad_image("zero-byte", tmp_path)
    r = invoke(["-v", "art", img, "-o", tmp_path / "out", "-q"])
    from tspbot.errors import InputError

    assert r.exit_code != 0
    assert isinstance(r.exception, InputError)


def _tspbot_cmd() -> list[str]:
    return [sys.executable, "-c", "import sys; from tspbot.cli import main; sys.exit(main())"]


@pytest.mark.parametrize("kind", ["zero-byte", "bomb"])
def test_subprocess_no_traceback(tmp_path, kind):
    if kind == "bomb":
        img = tmp_path / "bomb.png"
        img.write_bytes(bomb_png(100_000, 100_000))
    else:
        img = _make_bad_image(kind, tmp_path)
    out = tmp_path / "out"
    p = subprocess.run([*_tspbot_cmd(), "art", str(img), "-o", str(out)], capture_output=True,
                       text=True, timeout=120, check=False)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    assert "Traceback" not in p.stdout
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("error: "), p.stderr
    assert leftovers(out) == []


# --- damaged art directories and other inputs of the later commands ---------------------------------
def test_plan_unknown_cell(tmp_path, art_dir):
    plan = tmp_path / "plan"
    assert_clean_error(invoke(["plan", art_dir, "--cell", "no-such-cell", "-o", plan, "-q"]), "no-such-cell")
    assert not plan.exists()


def test_export_gcode_unknown_profile(tmp_path, art_dir):
    out = tmp_path / "g"
    assert_clean_error(invoke(["export", "gcode", art_dir, "--profile", "no-such-profile", "-o", out]),
                       "no-such-profile")
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("damage", ["truncated-json", "missing-npz", "garbage-npz", "empty-npz"])
@pytest.mark.parametrize("command", ["svg", "gcode", "plan"])
def test_damaged_art_dir(tmp_path, art_dir, damage, command):
    import shutil

    d = tmp_path / "art"
    shutil.copytree(art_dir, d)
    if damage == "truncated-json":
        text = (d / "drawing.json").read_text()
        (d / "drawing.json").write_text(text[: len(text) // 2])
    elif damage == "missing-npz":
        (d / "drawing.npz").unlink()
    elif damage == "empty-npz":
        (d / "drawing.npz").write_bytes(b"")
    else:
        (d / "drawing.npz").write_bytes(b"PK\x03\x04 this is not a real archive")
    out = tmp_path / "result"
    args = {"svg": ["export", "svg", d, "-o", tmp_path / "result.svg"],
            "gcode": ["export", "gcode", d, "-o", out],
            "plan": ["plan", d, "--cell", "dual-ur5e", "-o", out, "--no-animation", "-q"]}[command]
    assert_clean_error(invoke(args), "drawing")
    assert not (tmp_path / "result.svg").exists()
    assert not out.exists() or not any(out.iterdir())
    assert part_files(tmp_path) == []
