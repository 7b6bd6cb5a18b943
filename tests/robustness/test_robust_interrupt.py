"""Nothing half-written: interrupted or failed runs leave no partial output, and reruns resume.

The interruption is a ``KeyboardInterrupt`` (what Ctrl-C raises) injected into a late stage; the CLI
must exit with 130, leave no art output and no temporary file, and the rerun must take the finished
stages from ``OUT/.cache`` instead of computing them again.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest
from robust_helpers import ART_OUTPUTS, invoke, leftovers, part_files, png_bytes, sample_image

ART = ["--points", "200", "--seed", "3"]


class _Counter:
    """Wraps a function, counts its calls and raises ``exc`` on call number ``at`` (1-based)."""

    def __init__(self, fn, *, at: int | None = None, exc: BaseException | None = None):
        self.fn, self.at, self.exc, self.calls = fn, at, exc, 0

    def __call__(self, *a, **k):
        self.calls += 1
        if self.at is not None and self.calls == self.at:
            raise self.exc
        return self.fn(*a, **k)


def _render_module():
    """``tspbot.sim.render`` the module (the package re-exports a function of the same name)."""
    import importlib

    return importlib.import_module("tspbot.sim.render")


def _stage_lines(output: str, stage: str) -> list[str]:
    return [ln for ln in output.splitlines() if re.search(rf"\]\s+{stage}\s", ln)]


def test_interrupt_in_tour_solver_then_resume(tmp_path, image_file, monkeypatch):
    import tspbot.stipple
    import tspbot.tour

    out = tmp_path / "out"
    # legacy tone: at 200 points the drawn tone model leaves this image to the black pen alone, and
    # the test needs a second pen's tour to interrupt
    art_args = [*ART, "--tone", "legacy"]
    solver = _Counter(tspbot.tour.solve_tour, at=2, exc=KeyboardInterrupt())
    monkeypatch.setattr(tspbot.tour, "solve_tour", solver)
    r = invoke(["art", image_file, "-o", out, *art_args])
    assert r.exit_code == 130, r.output
    assert "Traceback" not in r.output
    assert "interrupted" in r.output
    assert leftovers(out) == []
    assert part_files(tmp_path) == []
    assert solver.calls == 2  # the first pen's tour finished, the second was interrupted

    # Rerun: every stipple (all are finished before the first tour) and the first tour come from the
    # cache; the stippler is not called again.
    monkeypatch.setattr(tspbot.tour, "solve_tour", solver.fn)
    stippler = _Counter(tspbot.stipple.stipple)
    monkeypatch.setattr(tspbot.stipple, "stipple", stippler)
    r2 = invoke(["art", image_file, "-o", out, *art_args])
    assert r2.exit_code == 0, r2.output
    st = _stage_lines(r2.output, "stipple")
    tours = _stage_lines(r2.output, "tour")
    assert len(st) >= 2, r2.output
    assert all("(cached)" in ln for ln in st), r2.output
    assert "(cached)" in tours[0], r2.output
    assert not any("(cached)" in ln for ln in tours[1:]), r2.output
    assert stippler.calls == 0
    for name in ("art.svg", "preview.png", "drawing.json", "report.json"):
        assert (out / name).is_file()
    assert part_files(tmp_path) == []


@pytest.mark.parametrize("stage", ["svg", "preview", "report"])
def test_interrupt_while_writing_leaves_nothing(tmp_path, image_file, monkeypatch, stage):
    """Ctrl-C during the write step: no subset of the outputs may be left behind."""
    import tspbot.export.svg
    import tspbot.fsutil

    target = {"svg": (tspbot.export.svg, "write_svg"), "preview": (_render_module(), "render_drawing"),
              "report": (tspbot.fsutil, "write_json")}[stage]
    monkeypatch.setattr(*target, _Counter(getattr(*target), at=1, exc=KeyboardInterrupt()))
    out = tmp_path / "out"
    r = invoke(["art", image_file, "-o", out, *ART])
    assert r.exit_code == 130, r.output
    assert "Traceback" not in r.output
    assert leftovers(out) == [], f"partial outputs left after an interrupted write: {leftovers(out)}"
    assert part_files(tmp_path) == []


def test_failed_write_leaves_nothing(tmp_path, image_file, monkeypatch):
    """A user error raised in the write step (e.g. a preview too large to render) leaves nothing."""
    from tspbot.errors import ParameterError

    monkeypatch.setattr(_render_module(), "render_drawing",
                        _Counter(None, at=1, exc=ParameterError("rendering is too large")))
    out = tmp_path / "out"
    r = invoke(["art", image_file, "-o", out, "-q", *ART])
    assert r.exit_code == 2, r.output
    assert "error: rendering is too large" in r.output, r.output
    assert leftovers(out) == [], f"partial outputs left after a failed write: {leftovers(out)}"


def test_interrupted_rerun_keeps_previous_outputs_whole(tmp_path, image_file, monkeypatch):
    """Outputs of a finished run survive, unmixed, a later run into the same directory that is interrupted."""
    import tspbot.export.svg

    out = tmp_path / "out"
    assert invoke(["art", image_file, "-o", out, "-q", *ART]).exit_code == 0
    before = {n: (out / n).read_bytes() for n in ART_OUTPUTS if (out / n).exists()}
    monkeypatch.setattr(tspbot.export.svg, "write_svg",
                        _Counter(tspbot.export.svg.write_svg, at=1, exc=KeyboardInterrupt()))
    r = invoke(["art", image_file, "-o", out, "-q", "--points", "150", "--seed", "4"])
    assert r.exit_code == 130, r.output
    after = {n: (out / n).read_bytes() for n in ART_OUTPUTS if (out / n).exists()}
    changed = sorted(n for n in before if after.get(n) != before[n])
    assert changed == [], f"an interrupted run replaced part of the previous outputs: {changed}"


def test_damaged_cache_entry_is_recomputed(tmp_path, image_file):
    out = tmp_path / "out"
    assert invoke(["art", image_file, "-o", out, "-q", *ART]).exit_code == 0
    entries = sorted((out / ".cache").glob("*.npz"))
    assert entries, "no stage cache was written"
    for i, p in enumerate(entries):  # truncated, emptied and garbage entries
        data = p.read_bytes()
        p.write_bytes([data[: len(data) // 2], b"", b"not a zip file"][i % 3])
    r = invoke(["art", image_file, "-o", out, *ART])
    assert r.exit_code == 0, r.output
    assert "(cached)" not in r.output
    assert "Traceback" not in r.output


def test_real_sigint_subprocess_then_resume(tmp_path):
    """Ctrl-C on a real `tspbot art` process during the tours: exit 130, no outputs; the rerun resumes."""
    img = tmp_path / "img.png"
    img.write_bytes(png_bytes(sample_image(40, 48, seed=1)))
    out = tmp_path / "out"
    # Ctrl-C as a terminal gives it: a child inherits an ignored SIGINT (some test workers ignore it,
    # and then the run finished and the test skipped), so the child restores Python's own handler
    cmd = [sys.executable, "-c", "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
           "from tspbot.cli import main; sys.exit(main())",
           "art", str(img), "-o", str(out), "--points", "3000", "--seed", "1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    deadline = time.monotonic() + 90
    try:
        for line in p.stderr:  # progress lines; interrupt once the first stipple is done
            lines.append(line)
            if re.search(r"\]\s+stipple\s", line) or time.monotonic() > deadline:
                p.send_signal(signal.SIGINT)
                break
        _, rest_err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    err = "".join(lines) + rest_err
    if p.returncode == 0:
        pytest.skip("the run finished before the interrupt arrived")
    assert p.returncode == 130, err
    assert "Traceback" not in err, err
    assert leftovers(out) == []
    assert part_files(tmp_path) == []
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr
    assert "(cached)" in r.stderr, r.stderr
