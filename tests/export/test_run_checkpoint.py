"""A run that stops writes a checkpoint; planning from it draws exactly what was left."""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tspbot.drawing import Drawing
from tspbot.errors import InputError, ParameterError
from tspbot.export.checkpoint import CHECKPOINT_NAME, INDEX_NAME, _read_index, remaining_drawing
from tspbot.export.rtde import RunControl, run_plan
from tspbot.pipeline import plan

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "collision"))
from collision_fixtures import small_drawing


def _length(polys):
    return float(sum(np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in polys))


def _drawn(index, until=None):
    """Pen-down polylines of a drawn index (drawing mm), per arm up to time ``until`` (s)."""
    out = []
    for a in index["arms"]:
        t, xy, start = index[f"{a}/t"], index[f"{a}/xy"], index[f"{a}/start"]
        bounds = [*np.flatnonzero(start).tolist(), len(t)]
        for s, e in itertools.pairwise(bounds):
            keep = slice(s, e) if until is None else slice(s, s + int(np.searchsorted(t[s:e], until[a], "right")))
            if keep.stop - keep.start >= 2:
                out.append(xy[keep])
    return out


@pytest.fixture(scope="module")
def stopped(tmp_path_factory):
    root = tmp_path_factory.mktemp("resume")
    art = root / "art"
    small_drawing().save(art)
    plan(art, "dual-ur5e", root / "plan", animate=False)
    control = RunControl()

    def progress(p):
        if p["t"] > 0.45 * p["total"]:
            control.stop()

    res = run_plan(root / "plan", dry_run=True, control=control, on_progress=progress, progress_every_s=0.5)
    return root, art, res


def test_a_stopped_run_leaves_a_checkpoint(stopped):
    root, _art, res = stopped
    doc = json.loads((root / "plan" / CHECKPOINT_NAME).read_text())
    assert res.state == "stopped"
    assert doc["state"] == "stopped"
    assert doc["dry_run"] is True
    index = _read_index(root / "plan" / INDEX_NAME)
    ends = {a: float(index[f"{a}/t"][-1]) for a in index["arms"]}
    # it got part of the way: some arm has pen-down work after the point reached
    assert any(doc["reached_s"][a] < ends[a] for a in ends)


def test_done_plus_remaining_is_the_whole_drawing(stopped):
    root, art, _res = stopped
    cp = root / "plan" / CHECKPOINT_NAME
    index = _read_index(root / "plan" / INDEX_NAME)
    reached = json.loads(cp.read_text())["reached_s"]
    rest, canvas = remaining_drawing(cp, Drawing.load(art))
    left = [s.points for la in rest.layers for s in la.strokes]
    whole, done = _length(_drawn(index)), _length(_drawn(index, reached))
    assert 0.1 * whole < done < 0.9 * whole
    assert done + _length(left) == pytest.approx(whole, rel=2e-3)
    assert canvas[2:] == pytest.approx(list(small_drawing().size_mm))


def test_planning_from_the_checkpoint_draws_what_was_left(stopped):
    root, art, _res = stopped
    cp = root / "plan" / CHECKPOINT_NAME
    plan(art, "dual-ur5e", root / "rest", animate=False, start=str(cp))
    before = _read_index(root / "plan" / INDEX_NAME)
    after = _read_index(root / "rest" / INDEX_NAME)
    reached = json.loads(cp.read_text())["reached_s"]
    done = np.vstack(_drawn(before, reached))
    resumed = np.vstack(_drawn(after))
    # every point of the uninterrupted plan is drawn by the first run or by the resumed plan
    # (within the planner's 1 mm sampling), and the resumed plan draws nothing new
    gap = np.minimum(cKDTree(done).query(np.vstack(_drawn(before)))[0],
                     cKDTree(resumed).query(np.vstack(_drawn(before)))[0])
    assert gap.max() < 0.6
    assert cKDTree(np.vstack(_drawn(before))).query(resumed)[0].max() < 0.6
    rest, _ = remaining_drawing(cp, Drawing.load(art))
    assert _length(_drawn(after)) == pytest.approx(_length([s.points for la in rest.layers for s in la.strokes]),
                                                   rel=0.01)


def test_a_checkpoint_of_another_drawing_or_a_finished_run_is_refused(stopped, tmp_path):
    root, art, _res = stopped
    cp = root / "plan" / CHECKPOINT_NAME
    other = small_drawing(w=150.0, h=100.0)
    with pytest.raises(InputError, match="another drawing"):
        remaining_drawing(cp, other)
    doc = json.loads(cp.read_text())
    doc["reached_s"] = {a: 1e9 for a in doc["reached_s"]}
    done = tmp_path / "plan"
    done.mkdir()
    (done / CHECKPOINT_NAME).write_text(json.dumps(doc))
    (done / INDEX_NAME).write_bytes((root / "plan" / INDEX_NAME).read_bytes())
    with pytest.raises(ParameterError, match="nothing is left"):
        plan(art, "dual-ur5e", tmp_path / "out", animate=False, start=str(done / CHECKPOINT_NAME))
    (done / CHECKPOINT_NAME).write_text("{}")
    with pytest.raises(InputError, match="not a run checkpoint"):
        remaining_drawing(done / CHECKPOINT_NAME, Drawing.load(art))
