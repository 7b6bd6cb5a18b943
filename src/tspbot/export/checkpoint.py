"""Where a robot run stopped, and what is left to draw.

``tspbot plan`` writes ``drawn.npz`` beside its trajectories: every pen-down sample of every arm on the
plan's clock, as drawing-mm points of the pen tip (FK of the planned joints), with the pen. ``tspbot
run`` writes ``run-checkpoint.json`` when it ends (done, stopped or interrupted): how far on the plan's
clock each arm got. :func:`remaining_drawing` turns the two into the drawing that is still to be
drawn, so that ``tspbot plan ART --from PLAN/run-checkpoint.json`` re-plans only the rest, on the same
canvas, with approaches that pass the gates like every other move. Streaming a plan from the middle
instead would send the arms from wherever they stand to a pose no check has seen.
"""

from __future__ import annotations

import itertools
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.drawing import Drawing, Layer, Stroke
from tspbot.errors import InputError

__all__ = ["CHECKPOINT_NAME", "INDEX_NAME", "drawn_index", "read_checkpoint", "remaining_drawing",
           "write_checkpoint", "write_drawn_index"]

INDEX_NAME = "drawn.npz"
#: Drawing-mm spacing of the pen-down samples kept in the index.
STEP_MM = 0.5
CHECKPOINT_NAME = "run-checkpoint.json"
_FORMAT = "tspbot-run-checkpoint"


def drawn_index(plan: Any, cell: Any, placement: Any, drawing: Drawing, *,
                tips: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Pen-down tip samples of every arm of ``plan`` in drawing mm, with times and pens.

    ``tips``: a replay's pen tips of this plan per arm (:attr:`tspbot.sim.ReplayResult.tips`), used
    instead of running FK again.

    Returns
    -------
    dict
        ``arms`` (names), per arm ``t`` (K,) s, ``xy`` (K, 2) drawing mm, ``pen`` (K,) index into
        ``pens``, ``start`` (K,) True where a new pen-down polyline begins; ``canvas_mm`` ``[x, y, w,
        h]`` of the placement's canvas.
    """
    from tspbot.export._plan import arm_trajectories, sample_pen_index, trajectory_arrays
    from tspbot.sim.replay import drawing_frame, tip_in_canvas

    frame = drawing_frame(placement)
    pens = [layer.pen.name for layer in drawing.layers]
    lut = {name: k for k, name in enumerate(pens)}
    out: dict[str, Any] = {"arms": [], "pens": pens, "canvas_mm": placement.canvas.as_list(),
                           "size_mm": [float(drawing.width_mm), float(drawing.height_mm)]}
    for traj in arm_trajectories(plan):
        t, _q, pen = trajectory_arrays(traj)
        down = np.flatnonzero(pen == 1)
        idx, names = sample_pen_index(traj, len(t))
        to_drawing = np.array([lut.get(n, -1) for n in names] + [-1], np.int16)  # [-1]: no pen
        pid = to_drawing[idx[down]]
        tip = tip_in_canvas(traj, cell, rows=down, tips=tips)[:, :2]
        start = np.ones(len(down), bool)
        if len(down) > 1:
            start[1:] = (np.diff(down) != 1) | (pid[1:] != pid[:-1])
        xy = frame.to_drawing(tip)
        keep = _thinned(xy, start, STEP_MM)
        out["arms"].append(traj.arm)
        out[f"{traj.arm}/t"] = t[down][keep]
        # float32: under 0.001 mm on a 10 m drawing, a thousandth of the planner's 1 mm sampling
        out[f"{traj.arm}/xy"] = xy[keep].astype(np.float32)
        out[f"{traj.arm}/pen"] = pid[keep]
        out[f"{traj.arm}/start"] = start[keep]
    return out


def _thinned(xy: np.ndarray, start: np.ndarray, step: float) -> np.ndarray:
    """Samples to keep: every polyline's first and last, and the first in each ``step`` of its length.

    Joining them leaves the drawn curve by at most step² / (8 r) (0.06 mm at step 0.5 mm on the
    tightest 0.5 mm radius of the path stage): well inside the planner's 1 mm sampling.
    """
    n = len(xy)
    if n < 3:
        return np.ones(n, bool)
    seg = np.zeros(n)
    seg[1:] = np.hypot(*np.diff(xy, axis=0).T)
    seg[start] = 0.0
    s = np.cumsum(seg)
    first = np.flatnonzero(start)
    s -= np.repeat(s[first], np.diff(np.append(first, n)))  # length along each polyline
    b = np.floor(s / step)
    keep = start.copy()
    keep[1:] |= b[1:] != b[:-1]
    keep[:-1] |= start[1:]  # each polyline's last sample
    keep[-1] = True
    return keep


def write_drawn_index(path: str | Path, index: dict[str, Any]) -> Path:
    """Write :func:`drawn_index` as ``.npz`` (atomically)."""
    meta = {k: index[k] for k in ("arms", "pens", "canvas_mm", "size_mm")}
    arrays = {k.replace("/", "__"): v for k, v in index.items() if "/" in k}
    with fsutil.atomic_open(path, "wb") as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
    return Path(path)


def _read_index(path: Path) -> dict[str, Any]:
    try:
        z = fsutil.read_npz(path)
        meta = json.loads(str(z["meta"]))
        out = dict(meta)
        for a in meta["arms"]:
            for k in ("t", "xy", "pen", "start"):
                out[f"{a}/{k}"] = z[f"{a}__{k}"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{path} cannot be read ({exc}); plan again and resume from a stroke or "
                         "share (--from 120 or --from 40%)") from None
    return out


def write_checkpoint(plan_dir: str | Path, reached_s: dict[str, float], *, state: str,
                     dry_run: bool = False) -> Path:
    """Record how far each arm of the plan in ``plan_dir`` got (plan clock, s)."""
    doc = {"format": _FORMAT, "format_version": 1, "state": state, "dry_run": bool(dry_run),
           "reached_s": {a: float(v) for a, v in reached_s.items()},
           "resume": f"tspbot plan ART_DIR --from {Path(plan_dir) / CHECKPOINT_NAME} -o NEW_PLAN_DIR"}
    path = Path(plan_dir) / CHECKPOINT_NAME
    with fsutil.atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint written by :func:`write_checkpoint`, checked."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"run checkpoint {path} cannot be read ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT or not isinstance(doc.get("reached_s"), dict):
        raise InputError(f"{path} is not a run checkpoint written by tspbot run")
    for a, v in doc["reached_s"].items():
        if not isinstance(v, (int, float)) or not np.isfinite(v):
            raise InputError(f"{path}: arm {a!r} has no valid time reached ({v!r})")
    return doc


def remaining_drawing(checkpoint: str | Path, drawing: Drawing) -> tuple[Drawing, list[float]]:
    """What the plan beside ``checkpoint`` had still to draw when its run ended.

    Parameters
    ----------
    checkpoint : path
        ``run-checkpoint.json`` in a plan folder (with that plan's ``drawn.npz``).
    drawing : Drawing
        The art the plan was made from (its pens and size).

    Returns
    -------
    rest : Drawing
        Polyline strokes (drawing mm) of every pen-down stretch not yet drawn, pens in the drawing's
        order; a stretch the run stopped inside starts where it stopped.
    canvas_mm : list of float
        ``[x, y, w, h]`` of the plan's canvas, to place the rest exactly where the plan drew.

    Raises
    ------
    InputError
        A checkpoint or index that cannot be read, or one made from another drawing.
    """
    cp = Path(checkpoint)
    doc = read_checkpoint(cp)
    idx_path = cp.parent / INDEX_NAME
    if not idx_path.is_file():
        raise InputError(f"{cp.parent} has no {INDEX_NAME} (a plan from an older tspbot?); resume "
                         "from a stroke or share instead (--from 120 or --from 40%)")
    index = _read_index(idx_path)
    names = [layer.pen.name for layer in drawing.layers]
    if index["pens"] != names or np.max(np.abs(np.subtract(index["size_mm"], drawing.size_mm))) > 1e-6:
        raise InputError(f"{cp} belongs to a plan of another drawing (pens {index['pens']}, "
                         f"{index['size_mm'][0]:g} x {index['size_mm'][1]:g} mm); give the art folder "
                         "that plan was made from")
    strokes: list[list[Stroke]] = [[] for _ in names]
    for a in index["arms"]:
        t, xy, pen, start = (index[f"{a}/{k}"] for k in ("t", "xy", "pen", "start"))
        tau = float(doc["reached_s"].get(a, -np.inf))
        bounds = [*np.flatnonzero(start).tolist(), len(t)]
        for s, e in itertools.pairwise(bounds):
            if e - s < 2 or pen[s] < 0 or t[e - 1] <= tau:
                continue
            pts = np.asarray(xy[s:e], float)
            k = int(np.searchsorted(t[s:e], tau, side="right"))
            if k > 0:  # the run stopped inside this stretch: from the point it reached
                w = (tau - t[s + k - 1]) / max(t[s + k] - t[s + k - 1], 1e-12)
                here = (1 - w) * pts[k - 1] + w * pts[k]
                pts = np.vstack([here, pts[k:]])
            if len(pts) >= 2 and np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() > 1e-6:
                strokes[int(pen[s])].append(Stroke(np.asarray(pts, float)))
    layers = [Layer(pen=la.pen, strokes=strokes[i]) for i, la in enumerate(drawing.layers)]
    meta = dict(drawing.metadata, resumed_from=str(cp))
    return Drawing(drawing.width_mm, drawing.height_mm, layers, meta), [float(v) for v in index["canvas_mm"]]
