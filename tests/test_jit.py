"""Compile-ahead child (tspbot._jit): cold-cache detection, the child's stage flags, switches."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from tspbot import _jit


def _run(code: str, cache_dir) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300, check=True)
    return out.stdout.strip()


def test_fresh_cache_is_cold_and_warm_after_compiling(tmp_path):
    code = ("from tspbot import _jit\n"
            "a = _jit.cache_is_cold('path')\n"
            "from tspbot.path.optimize import warm_up\n"
            "warm_up()\n"
            "print(a, _jit.cache_is_cold('path'))")
    assert _run(code, tmp_path / "nc") == "True False"
    # a second process sees the kernels the first one wrote
    assert _run("from tspbot import _jit; print(_jit.cache_is_cold('path'))", tmp_path / "nc") == "False"


def test_child_flags_its_stage_and_exits():
    pw = _jit.Prewarm(("path",), None)
    try:
        t = time.monotonic()
        pw.wait("path", timeout=240)
        assert pw.events["path"].is_set(), "the child never flagged its stage"
        assert not pw.pending("path")
        assert not pw.failed("path")
        pw.process.join(timeout=30)
        assert pw.process.exitcode == 0
        assert time.monotonic() - t < 240
    finally:
        pw.close()


def test_a_failing_stage_is_reported_as_failed():
    pw = _jit.Prewarm(("plan",), "no-such-cell")  # loading the cell raises in the child
    try:
        pw.wait("plan", timeout=240)
        assert pw.events["plan"].is_set()
        assert pw.failed("plan")
        assert not pw.pending("plan")
    finally:
        pw.close()


def test_wait_returns_when_the_child_dies():
    pw = _jit.Prewarm(("tour",), None)
    pw.process.terminate()
    pw.process.join(timeout=10)
    t = time.monotonic()
    pw.wait("tour", timeout=60)
    assert time.monotonic() - t < 5
    assert not pw.pending("tour")
    pw.close()


def test_switched_off_by_environment(monkeypatch):
    monkeypatch.setenv("TSPBOT_NO_PREWARM", "1")
    assert _jit.start(("tour", "plan")) is None
    assert _jit.active() is None
    _jit.wait("tour")  # no child: returns at once


def test_unknown_stage_is_an_error():
    with pytest.raises(KeyError):
        _jit.cache_is_cold("nonsense")
