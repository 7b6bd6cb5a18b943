"""Hostile and careless input: names that try to become code or paths, output folders holding other
people's files, unbounded work, damaged state and ordinary operating-system mistakes.

Each case asserts the exit code, the one error line, and which files exist afterwards (byte for byte
for the ones that must be untouched).
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import signal
import stat
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robust_helpers import assert_clean_error, invoke, part_files, png_bytes, sample_image

from tspbot import fsutil
from tspbot.errors import ParameterError
from tspbot.names import MAX_NAME_LENGTH, check_name, comment_text, slug

ART = ("--points", "200", "-q")
INKSCAPE = "{http://www.inkscape.org/namespaces/inkscape}"


def snapshot(root: Path) -> dict[str, str]:
    """Every file under ``root`` (relative path -> sha256), the stage cache excepted."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and not rel.startswith(".cache/"):
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def art_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("hostile")
    img = d / "img.png"
    img.write_bytes(png_bytes(sample_image(24, 32)))
    r = invoke(["art", img, "-o", d / "art", *ART])
    assert r.exit_code == 0, r.output
    return d / "art"


_COLOURS = ("#000000", "#00a0e0", "#e0007a", "#f0d000")  # one per pen name: at most four pens


def _palette(tmp_path: Path, *names: str) -> Path:
    body = "".join(f'[[pen]]\nname = {json.dumps(n)}\ncolor = "{c}"\n\n'
                   for n, c in zip(names, _COLOURS[:len(names)], strict=True))
    p = tmp_path / "pens.toml"
    p.write_text(body, encoding="utf-8")
    return p


# --- names are data ------------------------------------------------------------------------------
@pytest.mark.parametrize("name, words", [
    ("black\nG1 Z-50 F9000\nM3 S1000", ["control", "U+000A"]),
    ("bl\x00ack", ["U+0000"]),
    ("rtl\u202eevil", ["U+202E"]),
    (" black", ["whitespace"]),
    ("x" * (MAX_NAME_LENGTH + 1), ["characters long"]),
])
def test_pen_names_with_control_characters_are_refused(tmp_path, image_file, name, words):
    out = tmp_path / "out"
    r = invoke(["art", image_file, "--palette", _palette(tmp_path, name), "-o", out, *ART])
    assert_clean_error(r, "pen", *words)
    assert not out.exists()


HOSTILE = '(x); M3 S1000 % </script><img src=x onerror=1> &"\\ ../../e'


def test_hostile_printable_pen_name_stays_data_in_every_art_output(tmp_path, image_file):
    """A printable name full of markup and G-code survives as the same text, and runs nowhere."""
    from gcodeparser import parse_gcode_lines

    out = tmp_path / "out"
    r = invoke(["art", image_file, "--palette", _palette(tmp_path, HOSTILE, "blue"), "-o", out, *ART])
    assert r.exit_code == 0, r.output
    # SVG: a well-formed document whose layer label holds the name exactly (read by ElementTree and vpype)
    labels = [g.get(INKSCAPE + "label") for g in ET.parse(out / "art.svg").getroot().iter()
              if g.get(INKSCAPE + "groupmode") == "layer"]
    assert any(lb is not None and lb.endswith(HOSTILE) for lb in labels), labels
    import vpype

    doc = vpype.read_multilayer_svg(str(out / "art.svg"), quantization=0.5)
    assert any(str(lay.property("vp_name")).endswith(HOSTILE) for lay in doc.layers.values())
    # HTML report: no element or attribute comes from the name
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "<img src=x" not in html
    assert "</script><img" not in html
    # G-code: the same commands as for a plain name (the name only ever lands inside comments)
    plain = tmp_path / "plain"
    (tmp_path / "plain-pens").mkdir()
    r = invoke(["art", image_file, "--palette", _palette(tmp_path / "plain-pens", "black", "blue"),
                "-o", plain, *ART])
    assert r.exit_code == 0, r.output
    gdir = tmp_path / "gcode"

    def commands(art: Path, profile: str) -> list:
        d = gdir / f"{art.name}-{profile}"
        r = invoke(["export", "gcode", art, "--profile", profile, "--single-file", "-o", d])
        assert r.exit_code == 0, r.output
        text = next(d.glob("*.gcode")).read_text()
        assert "\x00" not in text
        assert all(ln.isascii() for ln in text.splitlines())
        return [(ln.command, ln.params) for ln in parse_gcode_lines(text, include_comments=True)
                if ln.command[0] in "GMT"]

    for profile in ("generic-z", "grbl-servo", "marlin-servo"):
        assert commands(out, profile) == commands(plain, profile), profile
    # file names are slugs: nothing is written outside the output folder
    r = invoke(["export", "gcode", out, "-o", gdir / "per-pen"])
    assert r.exit_code == 0, r.output
    for p in (gdir / "per-pen").iterdir():
        assert p.parent == gdir / "per-pen", p
        assert all(c.isalnum() or c in "._-" for c in p.name), p


def test_hostile_arm_names_in_a_cell(tmp_path, art_dir):
    """Arm names are checked where the cell is read; a printable '../' name never becomes a path."""
    from importlib import resources

    preset = (resources.files("tspbot") / "data" / "cells" / "dual-ur5e.toml").read_text(encoding="utf-8")
    assert 'name = "left"' in preset
    bad = tmp_path / "bad.toml"
    bad.write_text(preset.replace('name = "left"', 'name = "left\\nmovej([0,0,0,0,0,0])"', 1))
    r = invoke(["cell", "show", bad])
    assert_clean_error(r, "arm", "U+000A")
    r = invoke(["plan", art_dir, "--cell", bad, "-o", tmp_path / "p1", "--no-animation"])
    assert_clean_error(r, "U+000A")
    assert not (tmp_path / "p1").exists()


@given(st.text(max_size=80))
@settings(max_examples=300, deadline=None)
def test_name_forms_are_safe(text):
    try:
        name = check_name(text, "pen")
    except ParameterError as exc:
        # either outcome is allowed, which pytest.raises cannot express; a refusal names the field
        assert "pen name" in str(exc)  # noqa: PT017
        return
    assert name == text
    assert 0 < len(name) <= MAX_NAME_LENGTH
    s = slug(name)
    assert s
    assert not s.startswith(".")
    assert ".." not in s
    assert "/" not in s
    assert len(s) <= 48
    assert all(c.isascii() and (c.isalnum() or c in "._-") for c in s)
    c = comment_text(name)
    assert all(" " <= ch <= "~" for ch in c)
    assert not set(c) & set("();#%\"'\\")


def test_some_names_are_accepted():
    """The property above must not pass by refusing everything."""
    for ok in ("black", "Stabilo 88/46", "ciano-chiaro", "黒", "pen #3 (fine)"):
        assert check_name(ok, "pen") == ok


# --- outputs own their folder --------------------------------------------------------------------
def test_art_refuses_a_folder_with_other_files(tmp_path, image_file):
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "report.html").write_text("<p>my own report</p>")
    before = snapshot(out)
    r = invoke(["art", image_file, "-o", out, *ART])
    assert_clean_error(r, "not empty", "--force")
    assert snapshot(out) == before
    assert sorted(os.listdir(out)) == ["notes.txt", "report.html"]
    # --force writes beside the user's files but never over one of them
    r = invoke(["art", image_file, "-o", out, "--force", *ART])
    assert_clean_error(r, "report.html", "did not write")
    assert snapshot(out) == before
    (out / "report.html").unlink()
    before = snapshot(out)
    r = invoke(["art", image_file, "-o", out, "--force", *ART])
    assert r.exit_code == 0, r.output
    assert (out / "notes.txt").read_text() == "my notes"
    manifest = json.loads((out / fsutil.MANIFEST).read_text())
    assert "notes.txt" not in manifest["files"]
    assert "art.svg" in manifest["files"]
    # a rerun (now a tspbot folder) needs no --force and still keeps the user's file
    r = invoke(["art", image_file, "-o", out, "--seed", "3", *ART])
    assert r.exit_code == 0, r.output
    assert (out / "notes.txt").read_text() == "my notes"


def test_art_never_overwrites_its_input(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    img = out / "input.png"  # the name of art's own copy of the input
    img.write_bytes(png_bytes(sample_image()))
    before = snapshot(out)
    for extra in ((), ("--force",)):
        r = invoke(["art", img, "-o", out, *extra, *ART])
        assert_clean_error(r, "input.png")
        assert snapshot(out) == before
        assert sorted(os.listdir(out)) == ["input.png"]


def test_stale_outputs_go_and_user_files_stay(tmp_path, image_file):
    """A rerun deletes only what the previous run wrote and this one does not (palette.toml)."""
    out = tmp_path / "out"
    assert invoke(["art", image_file, "-o", out, "--palette", "kmeans:3", *ART]).exit_code == 0
    assert (out / "palette.toml").is_file()
    (out / "mine.txt").write_text("keep me")
    r = invoke(["art", image_file, "-o", out, *ART])
    assert r.exit_code == 0, r.output
    assert not (out / "palette.toml").exists()
    assert (out / "mine.txt").read_text() == "keep me"
    assert not (out / ".staging").exists()
    assert part_files(out) == []


def test_plan_never_replaces_the_art_folder_or_a_users_folder(tmp_path, art_dir):
    before = snapshot(art_dir)
    r = invoke(["plan", art_dir, "-o", art_dir, "--no-animation"])
    assert_clean_error(r, "input folder")
    assert snapshot(art_dir) == before
    user = tmp_path / "thesis"
    user.mkdir()
    (user / "thesis.tex").write_text("\\documentclass{article}")
    r = invoke(["plan", art_dir, "-o", user, "--no-animation"])
    assert_clean_error(r, "not empty", "--force")
    assert sorted(os.listdir(user)) == ["thesis.tex"]
    r = invoke(["plan", art_dir, "-o", user, "--force", "--no-animation", "-q"])
    assert r.exit_code == 0, r.output
    assert (user / "thesis.tex").read_text() == "\\documentclass{article}"
    assert (user / "report.json").is_file()
    assert (user / fsutil.MANIFEST).is_file()
    # a bag folder is written whole: never over a folder holding anything else, nor the plan
    before = snapshot(user)
    for target in (user, tmp_path):
        assert_clean_error(invoke(["export", "rosbag", user, "-o", target]), str(target))
    assert snapshot(user) == before
    assert_clean_error(invoke(["export", "rosbag", user, "-o", tmp_path / "bag", "--goals", user]),
                       "input folder")
    assert snapshot(user) == before
    assert not (tmp_path / "bag").exists()
    r = invoke(["export", "rosbag", user, "-o", tmp_path / "bag", "--goals", tmp_path / "goals"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    assert (tmp_path / "goals" / "right.json.gz").is_file()


def test_plan_dot_in_a_busy_folder(tmp_path, art_dir, monkeypatch):
    monkeypatch.chdir(art_dir.parent)  # holds the image and the art folder
    before = snapshot(art_dir.parent)
    r = invoke(["plan", art_dir, "-o", ".", "--no-animation"])
    assert_clean_error(r, "not empty")
    assert snapshot(art_dir.parent) == before


def test_output_path_through_a_file(tmp_path, image_file):
    (tmp_path / "file").write_text("x")
    r = invoke(["art", image_file, "-o", tmp_path / "file" / "sub", *ART])
    assert_clean_error(r, "is a file, not a folder")
    assert (tmp_path / "file").read_text() == "x"


def test_staging_of_a_killed_run_is_cleaned(tmp_path, image_file):
    out = tmp_path / "out"
    assert invoke(["art", image_file, "-o", out, *ART]).exit_code == 0
    # what SIGKILL leaves: a staging folder and a temporary file of a process that no longer exists
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    (out / f".tspbot-art.{pid}.abc123.part" / "sub").mkdir(parents=True)
    (out / f".report.json.{pid}.xyz789.part").write_text("half")
    (out / f".tspbot-art.{os.getpid()}.live01.part").mkdir()  # a live run's staging stays
    assert invoke(["art", image_file, "-o", out, "--seed", "2", *ART]).exit_code == 0
    assert part_files(out) == [f".tspbot-art.{os.getpid()}.live01.part"]


@pytest.fixture
def small_fs(tmp_path):
    """A 3 MiB file system (tmpfs), where this process may mount one; else skip."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip() or 'not root'}); "
                    "test_file_size_limit_keeps_outputs covers failed writes")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_full_disk_keeps_earlier_outputs(small_fs, image_file):
    out = small_fs / "out"
    assert invoke(["art", image_file, "-o", out, *ART]).exit_code == 0
    before = snapshot(out)
    with open(small_fs / "filler", "wb") as fh:  # fill the disk
        chunk = b"\0" * 65536
        try:
            while True:
                fh.write(chunk)
                fh.flush()
        except OSError:
            pass
    r = invoke(["art", image_file, "-o", out, "--seed", "5", *ART])
    assert_clean_error(r, "no space left", str(out))
    assert snapshot(out) == before
    assert part_files(out) == []


def test_file_size_limit_keeps_outputs(tmp_path, image_file):
    """A kernel-enforced write limit (RLIMIT_FSIZE, no root needed) stands in for a full disk."""
    out = tmp_path / "out"
    assert invoke(["art", image_file, "-o", out, *ART]).exit_code == 0
    before = snapshot(out)

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    r = subprocess.run([sys.executable, "-m", "tspbot.cli", "art", str(image_file), "-o", str(out),
                        "--seed", "5", *ART], capture_output=True, text=True, preexec_fn=limit,
                       timeout=300)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stderr.startswith("error: "), r.stderr
    assert "larger than" in r.stderr, r.stderr
    assert str(out) in r.stderr, r.stderr
    assert snapshot(out) == before
    assert part_files(out) == []


# --- bounded work --------------------------------------------------------------------------------
def test_devices_and_fifos_are_refused_at_once(tmp_path):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    for src in (Path("/dev/zero"), fifo):
        r = invoke(["art", src, "-o", tmp_path / "out", *ART])
        assert_clean_error(r, "not a regular file")
    assert not (tmp_path / "out").exists()


def test_huge_image_file_is_refused_before_reading(tmp_path, monkeypatch):
    import tspbot.imageio as io_mod

    monkeypatch.setattr(io_mod, "DEFAULT_MAX_BYTES", 1000)
    p = tmp_path / "big.png"
    p.write_bytes(png_bytes(sample_image(64, 64)))
    assert p.stat().st_size > 1000
    r = invoke(["art", p, "-o", tmp_path / "out", *ART])
    assert_clean_error(r, "MiB", "--allow-huge")


def test_palette_with_too_many_pens(tmp_path, image_file):
    p = tmp_path / "many.toml"
    p.write_text("".join(f'[[pen]]\nname = "p{i}"\ncolor = "#{i % 200:02x}0000"\n' for i in range(100)))
    r = invoke(["art", image_file, "--palette", p, "-o", tmp_path / "out", *ART])
    assert_clean_error(r, "100 pens", "at most 64")


@pytest.mark.parametrize("args, words", [
    (["--points", "5000000"], ["1,000,000", "--allow-huge"]),
    (["--kappa-eps", "1e-4"], ["--kappa-eps", "0.1"]),
    (["--kappa-eps", "1e9"], ["--kappa-eps"]),
    (["--d-eps", "1e9mm"], ["--d-eps", "twentieth"]),
    (["--seed", "-1"], ["--seed"]),
    (["--canvas", "1e300x1e300mm"], ["canvas", "100 m"]),
    (["--canvas", "0.01x0.01mm"], ["canvas"]),
    (["--tsp-time", "1e300"], ["--tsp-time", "day"]),
    (["--canvas", "10x10mm", "--points", "300000", "--tone", "legacy"], ["times over", "--allow-huge"]),
])
def test_unbounded_options_are_refused_up_front(tmp_path, image_file, args, words):
    out = tmp_path / "out"
    r = invoke(["art", image_file, "-o", out, *args, "-q"])
    assert_clean_error(r, *words)
    assert not out.exists()


@pytest.mark.parametrize("speed", ["0.001", "0"])
def test_plan_speed_floor(tmp_path, art_dir, speed):
    r = invoke(["plan", art_dir, "--speed", speed, "-o", tmp_path / "p"])
    assert_clean_error(r, "--speed", "0.01")
    assert not (tmp_path / "p").exists()


# --- inputs validated at their boundary ----------------------------------------------------------
def _copy_art(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for n in ("drawing.json", "drawing.npz"):
        (dst / n).write_bytes((src / n).read_bytes())
    return dst


@pytest.mark.parametrize("damage, words", [
    ("nan", ["NaN"]),
    ("version", ["format version 999", "upgrade"]),
    ("canvas-string", ["canvas_mm"]),
    ("pen-newline", ["U+000A"]),
    ("count", ["holds"]),
])
def test_damaged_drawing_is_refused_by_every_consumer(tmp_path, art_dir, damage, words):
    d = _copy_art(art_dir, tmp_path / "art")
    meta = json.loads((d / "drawing.json").read_text())
    arrays = dict(np.load(d / "drawing.npz"))
    if damage == "nan":
        k = next(k for k in arrays if k.endswith("_points"))
        arrays[k][3] = np.nan
    elif damage == "version":
        meta["format_version"] = 999
    elif damage == "canvas-string":
        meta["canvas_mm"] = ["315", 250]
    elif damage == "pen-newline":
        meta["layers"][0]["pen"]["name"] = "black\nM3 S1000"
    elif damage == "count":
        meta["layers"][0]["strokes"][0]["n_points"] += 1
    (d / "drawing.json").write_text(json.dumps(meta))
    np.savez(d / "drawing.npz", **arrays)
    for cmd in (["export", "svg", d, "-o", tmp_path / "x.svg"],
                ["export", "gcode", d, "-o", tmp_path / "g"],
                ["plan", d, "-o", tmp_path / "p", "--no-animation"]):
        assert_clean_error(invoke(cmd), *words)
    assert not (tmp_path / "x.svg").exists()
    assert not (tmp_path / "g").exists()
    assert not (tmp_path / "p").exists()


def test_cached_all_zero_tour_is_not_trusted(tmp_path, image_file):
    out = tmp_path / "out"
    assert invoke(["art", image_file, "-o", out, *ART]).exit_code == 0
    good = (out / "drawing.npz").read_bytes()
    for p in (out / ".cache").glob("tour-*.npz"):
        z = dict(np.load(p))
        z["order"] = np.zeros_like(z["order"])
        with open(p, "wb") as fh:
            np.savez(fh, **z)
    r = invoke(["art", image_file, "-o", out, "--points", "200"])
    assert r.exit_code == 0, r.output
    assert "damaged or invalid: discarded" in r.output
    assert (out / "drawing.npz").read_bytes() == good  # the same tours as a clean run


@pytest.mark.parametrize("body, words", [
    ("DIMENSION : 2\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n1 0 0\n2 1 0\n3 1 1\n4 0 1\nEOF\n",
     ["DIMENSION"]),
    ("DIMENSION : 4\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n1 0 0\n2 1 0\n3 1 1\n4 0 1\n5 2 2\nEOF\n",
     ["DIMENSION is 4", "5 coordinates"]),
    ("DIMENSION : 0\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\nEOF\n", ["at least 3"]),
    ("DIMENSION : 3\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n1 0 0\n2 1e300 0\n3 1 1\nEOF\n",
     ["1e+300", "overflow"]),
])
def test_tsplib_header_must_match_its_section(tmp_path, body, words):
    p = tmp_path / "bad.tsp"
    p.write_text("NAME : bad\nTYPE : TSP\n" + body)
    r = invoke(["tsp", p, "--time", "1", "-o", tmp_path / "bad.tour"])
    assert_clean_error(r, *words)
    assert not (tmp_path / "bad.tour").exists()


def test_read_only_output_folder(tmp_path, image_file):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as root: folder permissions do not stop writing")
        r = invoke(["art", image_file, "-o", ro / "out", *ART])
        assert_clean_error(r, "read-only")
    finally:
        ro.chmod(stat.S_IRWXU)


def test_os_errors_are_one_clear_line(tmp_path, image_file, monkeypatch):
    """Whatever raises it, an OSError ends in one line naming the path, never 'internal error'."""
    import errno

    import tspbot.export.svg as svg

    def boom(*_a, **_k):
        raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT), str(tmp_path / "out" / "art.svg"))

    monkeypatch.setattr(svg, "write_svg", boom)
    r = invoke(["art", image_file, "-o", tmp_path / "out", *ART])
    line = assert_clean_error(r, "quota", "art.svg")
    assert "internal error" not in line


def test_one_pen_drawing_on_two_arms(tmp_path, image_file):
    """The arm without a pen waits above its docks (its zero pose would put the gripper in the table)."""
    art = tmp_path / "art"
    r = invoke(["art", image_file, "--palette", _palette(tmp_path, "black"), "-o", art, *ART])
    assert r.exit_code == 0, r.output
    r = invoke(["plan", art, "--cell", "dual-ur5e", "-o", tmp_path / "plan", "--no-animation", "-q"])
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "plan" / "report.json").read_text())["plan"]
    assert rep["validation"]["ok"]
    assert rep["validation"]["collision"]["ok"]
    assert sorted(rep["placement"]["arms"]) == ["left", "right"]


_num = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**30, 10**30))


@given(points=st.one_of(st.integers(-10, 10**8), st.just("auto")), seed=st.integers(-2**70, 2**70),
       d_eps=_num, kappa=_num, w=_num, h=_num, tsp=st.one_of(st.none(), _num))
@settings(max_examples=300, deadline=None)
def test_numeric_options_are_accepted_or_refused_cleanly(points, seed, d_eps, kappa, w, h, tsp):
    """Any number: either a valid option set or a ParameterError, never another exception."""
    from tspbot.pipeline import MAX_POINTS, ArtOptions

    o = ArtOptions(points=points, seed=seed, d_eps=d_eps, kappa_eps=kappa, canvas_mm=(w, h), tsp_time=tsp)
    try:
        o.check()
    except ParameterError:
        return
    assert points == "auto" or 0 < points <= MAX_POINTS
    assert 0 <= seed < 2**63
    assert 0.1 <= kappa <= 1000
    assert min(w, h) >= 1
    assert max(w, h) <= 100_000
    assert 0 <= d_eps <= min(w, h) / 20
    assert (tsp is None or 0 < tsp <= 86_400)


@given(st.text(max_size=30))
@settings(max_examples=300, deadline=None)
def test_size_and_length_strings_parse_or_refuse_cleanly(text):
    from tspbot.units import parse_length, parse_size

    for parse in (parse_size, parse_length):
        try:
            v = parse(text)
        except ParameterError:
            continue
        vals = v if isinstance(v, tuple) else (v,)
        assert all(np.isfinite(x) for x in vals), (text, v)


def test_numeric_properties_accept_ordinary_values():
    """The properties above must not pass by refusing everything."""
    from tspbot.pipeline import ArtOptions
    from tspbot.units import parse_length, parse_size

    ArtOptions(points=20_000, seed=3, d_eps=0.5, kappa_eps=2.0, canvas_mm=(315, 250)).check()
    assert parse_size("315x250mm") == (315.0, 250.0)
    assert parse_length("2cm") == 20.0


EVIL_ARM = '../../l"ef\\t; movej([0,0,0,0,0,0]) # %'


def test_hostile_printable_arm_name_through_every_robot_export(tmp_path, art_dir):
    """A printable arm name full of paths and URScript stays data in every plan output."""
    import csv
    from importlib import resources

    from rosbags.highlevel import AnyReader

    preset = (resources.files("tspbot") / "data" / "cells" / "dual-ur5e.toml").read_text(encoding="utf-8")
    cell = tmp_path / "evil.toml"
    cell.write_text(preset.replace('"left"', json.dumps(EVIL_ARM)))
    out = tmp_path / "work" / "plan"
    r = invoke(["plan", art_dir, "--cell", cell, "-o", out, "--no-animation", "-q"])
    assert r.exit_code == 0, r.output
    # nothing outside the plan folder
    assert sorted(os.listdir(tmp_path / "work")) == ["plan"]
    assert sorted(os.listdir(tmp_path)) == ["evil.toml", "work"]
    files = [p for p in out.rglob("*") if p.is_file()]
    assert all(p.resolve().is_relative_to(out.resolve()) for p in files)
    for p in files:
        assert all(c.isalnum() or c in "._-" for c in p.name), p
    # CSV: read by the csv module, the header is the one documented
    for p in (out / "trajectories").glob("*.csv"):
        rows = list(csv.reader(q for q in p.read_text().splitlines() if not q.startswith("#")))
        assert rows[0][0] == "t"
        assert rows[0][-2:] == ["pen_down", "pen_name"]
        assert {len(r) for r in rows} == {len(rows[0])}
    # URScript: the name appears in comments and string literals only, never as code
    scripts = list((out / "programs").rglob("*.script"))
    assert scripts
    for p in scripts:
        for line in p.read_text().splitlines():
            code = line.split("#", 1)[0]
            assert "movej([0,0,0,0,0,0])" not in code, line
            assert "../" not in code, line
            assert code.count('"') % 2 == 0, line  # every string literal closed on its line
    # ROS 2 bag: readable, topics are valid ROS names
    bags = [p.parent for p in out.rglob("metadata.yaml")]
    assert bags
    with AnyReader(bags) as reader:
        assert reader.topics
        assert all(t.startswith("/") and ".." not in t and '"' not in t
                                     for t in reader.topics)
