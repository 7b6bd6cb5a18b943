"""The stage cache never serves a stale result (issue 23): each stage is keyed on the content it reads,
so editing a palette file's per-pen points invalidates its stipples, and every key holds the package
version and ``CACHE_REVISION``, so an upgraded engine recomputes instead of reusing old outputs."""

from __future__ import annotations

import numpy as np
import pytest

from tspbot import pipeline
from tspbot.pipeline import ArtOptions, art

IMG = np.tile(np.linspace(1.0, 0.2, 40), (20, 1))[..., None].repeat(3, axis=2)
OPTS = {"canvas_mm": (40.0, 20.0), "seed": 4, "tsp_kicks_per_point": 1.0}


def _palette(path, points: int, color: str = "#000000"):
    path.write_text(f'[[pen]]\nname = "black"\ncolor = "{color}"\nwidth_mm = 0.3\npoints = {points}\n')
    return str(path)


def _run(cache, said, **opts):
    said.clear()
    return art(IMG, ArtOptions(**(OPTS | opts)), cache_dir=cache, progress=said.append)


def _cached(said, stage):
    return [s for s in said if s.startswith(stage) and "(cached)" in s]


def _reused(said):
    """Whether both the stipples and the tours came from the cache (all of them, one pen here)."""
    return bool(_cached(said, "stipple")) and bool(_cached(said, "tour"))


def _recomputed(said):
    """Whether neither the stipples nor the tours came from the cache."""
    return not _cached(said, "stipple") and not _cached(said, "tour")


def test_editing_a_palettes_per_pen_points_invalidates_its_stipples(tmp_path):
    cache, said = tmp_path / "cache", []
    pal = _palette(tmp_path / "pens.toml", 300)
    a = _run(cache, said, palette=pal, points=1000)
    _run(cache, said, palette=pal, points=1000)
    assert _reused(said), said  # the same file: reused
    _palette(tmp_path / "pens.toml", 500)  # same name, new content
    b = _run(cache, said, palette=pal, points=1000)
    assert _recomputed(said), said
    assert len(a.stipples_px[0]) == pytest.approx(300, rel=0.1)
    assert len(b.stipples_px[0]) == pytest.approx(500, rel=0.1)


def test_editing_a_pens_colour_at_the_same_count_invalidates_its_stipples(tmp_path):
    # the same name and the same point count (a key of name and count would reuse the old stipples)
    cache, said = tmp_path / "cache", []
    pal = _palette(tmp_path / "pens.toml", 300)
    a = _run(cache, said, palette=pal, points=1000)
    _palette(tmp_path / "pens.toml", 300, color="#6060c0")
    b = _run(cache, said, palette=pal, points=1000)
    assert not _cached(said, "stipple"), said
    assert not np.array_equal(a.stipples_px[0], b.stipples_px[0])


@pytest.mark.parametrize("bump", ["__version__", "CACHE_REVISION"])
def test_a_new_engine_does_not_reuse_the_old_engines_results(tmp_path, monkeypatch, bump):
    cache, said = tmp_path / "cache", []
    _run(cache, said, points=400)
    _run(cache, said, points=400)
    assert _reused(said), said
    old = getattr(pipeline, bump)
    monkeypatch.setattr(pipeline, bump, f"{old}.post1" if isinstance(old, str) else old + 1)
    _run(cache, said, points=400)
    assert _recomputed(said), said
    monkeypatch.undo()
    _run(cache, said, points=400)  # the old entries are still there for the old engine
    assert _reused(said), said
