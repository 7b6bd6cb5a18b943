from __future__ import annotations

import os
import stat

import pytest

from tspbot import fsutil


class _Boom(Exception):
    """Raised inside a write, so that only this failure can satisfy ``pytest.raises``."""


def _write_then_fail(target, exc: BaseException) -> None:
    with fsutil.atomic_open(target, "w") as fh:
        fh.write("half")
        raise exc


def test_atomic_open_failure_leaves_nothing(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(_Boom):
        _write_then_fail(target, _Boom())
    assert not target.exists()
    assert os.listdir(tmp_path) == []


def test_atomic_open_keeps_old_file_until_success(tmp_path):
    target = tmp_path / "out.txt"
    fsutil.write_text(target, "old")
    with pytest.raises(KeyboardInterrupt):
        _write_then_fail(target, KeyboardInterrupt())
    assert target.read_text() == "old"
    fsutil.write_text(target, "new")
    assert target.read_text() == "new"


def test_outputs_get_usual_permissions(tmp_path):
    p = fsutil.write_text(tmp_path / "a.txt", "x")
    mode = stat.S_IMODE(p.stat().st_mode)
    # not mkstemp's 0600
    assert mode & stat.S_IRGRP
    assert mode & stat.S_IROTH


def test_atomic_dir(tmp_path):
    target = tmp_path / "plan"

    def fill_then_fail() -> None:
        with fsutil.atomic_dir(target) as d:
            assert d.name == "plan"  # same name as the final directory
            (d / "x.csv").write_text("1")
            raise _Boom

    with pytest.raises(_Boom):
        fill_then_fail()
    assert not target.exists()
    assert os.listdir(tmp_path) == []
    with fsutil.atomic_dir(target) as d:
        (d / "x.csv").write_text("1")
    assert (target / "x.csv").read_text() == "1"
    with fsutil.atomic_dir(target) as d:  # replaces the old directory whole
        (d / "y.csv").write_text("2")
    assert sorted(os.listdir(target)) == ["y.csv"]
    assert os.listdir(tmp_path) == ["plan"]
