"""Joint trajectories as CSV and JSON files, one per arm.

CSV columns: ``t`` (s), one column per joint (rad, in the trajectory's joint order), ``pen`` (1 when
the pen touches the canvas). JSON holds the same arrays plus the arm, model, joint names, units, the
plan segments and the gripper events.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.export import _plan
from tspbot.export._traj import Track, resample, track

__all__ = [
    "read_csv",
    "trajectory_csv",
    "trajectory_json",
    "trajectory_table",
    "write_trajectories",
]


def trajectory_table(traj: Any, *, dt: float | None = None) -> tuple[list[str], np.ndarray]:
    """``(columns, array (T, dof + 2))``: ``t``, the joints (rad), ``pen``.

    With ``dt`` (s) the trajectory is first resampled on a uniform grid (q linear, pen held).
    """
    tr = track(traj)
    if dt is not None:
        tr = resample(tr, dt)
    return ["t", *tr.joint_names, "pen"], np.column_stack([tr.t, tr.q, tr.pen.astype(np.float64)])


def _csv_text(tr: Track) -> str:
    buf = io.StringIO()
    buf.write(",".join(["t", *tr.joint_names, "pen"]) + "\n")
    dof = tr.q.shape[1]
    fmt = ",".join(["%.6f"] + ["%.9f"] * dof + ["%d"])
    data = np.column_stack([tr.t, tr.q, tr.pen.astype(np.float64)])
    np.savetxt(buf, data, fmt=fmt, delimiter=",")
    return buf.getvalue()


def trajectory_csv(traj: Any, *, dt: float | None = None) -> str:
    """One arm's trajectory as CSV text (header ``t,<joint names>,pen``)."""
    tr = track(traj)
    return _csv_text(resample(tr, dt) if dt is not None else tr)


def _json_obj(tr: Track) -> dict[str, Any]:
    return {
        "format": "tspbot-trajectory",
        "format_version": 1,
        "arm": tr.arm,
        "model": tr.model_name,
        "joint_names": tr.joint_names,
        "units": {"t": "s", "q": "rad", "pen": "1 = pen on the canvas"},
        "t": np.round(tr.t, 6).tolist(),
        "q": np.round(tr.q, 9).tolist(),
        "pen": tr.pen.astype(int).tolist(),
        "segments": tr.segments,
        "gripper": [
            {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in e.items()}
            for e in tr.events
        ],
    }


def trajectory_json(traj: Any, *, dt: float | None = None) -> dict[str, Any]:
    """One arm's trajectory as a JSON-serialisable dict."""
    tr = track(traj)
    return _json_obj(resample(tr, dt) if dt is not None else tr)


def write_trajectories(
    plan: Any,
    out_dir: str | Path,
    *,
    formats: tuple[str, ...] = ("csv", "json"),
    dt: float | None = None,
) -> list[Path]:
    """Write ``<arm>.csv`` / ``<arm>.json`` per arm into ``out_dir`` (atomically); return the paths."""
    from tspbot.errors import ParameterError

    bad = set(formats) - {"csv", "json"}
    if bad:
        raise ParameterError(
            f"unknown trajectory format(s) {', '.join(sorted(bad))}; use csv and/or json"
        )
    out = []
    for traj in _plan.arm_trajectories(plan):
        tr = track(traj)
        if dt is not None:
            tr = resample(tr, dt)
        if "csv" in formats:
            out.append(fsutil.write_text(Path(out_dir) / f"{tr.arm}.csv", _csv_text(tr)))
        if "json" in formats:
            out.append(
                fsutil.write_json(Path(out_dir) / f"{tr.arm}.json", _json_obj(tr), indent=None)
            )
    return out


def read_csv(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Read a trajectory CSV back: ``(columns, array (T, dof + 2))``."""
    from tspbot.errors import InputError

    p = Path(path)
    try:
        with open(p, encoding="utf-8") as fh:
            cols = fh.readline().strip().split(",")
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read trajectory CSV {p}: {exc}") from None
    if cols[:1] != ["t"] or cols[-1:] != ["pen"] or data.shape[1] != len(cols):
        raise InputError(f"{p} is not a tspbot trajectory CSV (t, joints..., pen)")
    return cols, data
