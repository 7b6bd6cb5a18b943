"""Joint trajectories as CSV and JSON files, one per arm, on a uniform time grid.

``<arm>.csv`` (or, gzip-compressed, ``<arm>.csv.gz``: the same text in about a third of the bytes,
which ``numpy.loadtxt`` and ``pandas.read_csv`` read as it is) has one header row and then one row
per sample, every ``dt`` seconds (default 8 ms
for a UR, 5 ms for the iiwa: :data:`tspbot.export._traj.DEFAULT_DT`; ``dt="plan"`` keeps the
planner's own irregular samples). Holds (waiting, gripper stages) are written as samples like any
other, so row ``k`` is at ``t0 + k * dt``.

======================  ======================================================================
column                  meaning
======================  ======================================================================
``t``                   time on the plan's clock, s (shared by all arms of a plan)
one per joint           joint position, rad, named as the robot's joints, in the plan's order
``pen_down``            1 while the pen touches the canvas, else 0
``pen_name``            the pen (layer) the arm works with at that sample; empty when none
======================  ======================================================================

The units and columns are also stated in a sidecar ``<arm>.csv-metadata.json`` (the file name the
W3C *CSV on the Web* recommendation looks for), which holds the arm, model, joint names, sample
period, the plan's limits, the gripper events and the dual-arm sync points as well. ``<arm>.json``
(``format_version`` 2) holds the same arrays and fields in one file. ``<arm>.parquet`` (with
``pyarrow``) holds the CSV's columns, typed and zstd-compressed, with the sidecar's metadata inside
the file. :func:`read_csv` reads a CSV with its sidecar back, :func:`read_parquet` a Parquet file.
"""

from __future__ import annotations

import csv
import gzip
import itertools
import json
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil, names
from tspbot.errors import InputError, ParameterError
from tspbot.export._numfmt import fixed_rows
from tspbot.export._plan import pen_index
from tspbot.export._traj import (
    Track,
    check_stream,
    plan_arms,
    prepare,
    shared,
    stream_dt,
    traj_stream_dt,
)

__all__ = [
    "FORMAT_VERSION",
    "TRAJECTORY_FORMATS",
    "TrajectoryFile",
    "arm_stream",
    "read_csv",
    "read_parquet",
    "read_plan_dir",
    "trajectory_csv",
    "trajectory_json",
    "trajectory_table",
    "write_trajectories",
]

#: Version of the CSV/JSON layout (1: the old ``pen`` column and irregular samples).
FORMAT_VERSION = 2

_DECIMALS_T = 6  # µs
_DECIMALS_Q = 9  # nrad
_ROWS = 1 << 14  # CSV rows formatted and written at a time
_GZIP_LEVEL = 1  # 3.0x smaller than the text, in a third of level 6's time (which gives 3.3x)

#: Trajectory file formats :func:`write_trajectories` knows: the CSV, the same CSV gzip-compressed
#: (``<arm>.csv.gz``; numpy and pandas read it as it is), and the JSON.
TRAJECTORY_FORMATS = ("csv", "csv.gz", "parquet", "json")


def arm_stream(traj: Any, dt: Any = None, *, check: bool = True) -> Track:
    """One arm's exported stream: the track on the uniform ``dt`` grid, rounded as the files
    write it, checked against the plan's limits.

    Parameters
    ----------
    traj : ArmTrajectory
    dt : float, mapping of arm to float, None or "plan"
        Sample period, s; None for the model's default; ``"plan"`` for the plan's own samples.
    check : bool
        Check positions, speeds and accelerations of the rounded stream
        (:func:`tspbot.export._traj.check_stream`; raises :class:`~tspbot.errors.ValidationError`).
    """
    step = traj_stream_dt(traj, dt)
    # one stream per arm for all of a plan's writers inside shared_streams() (CSV, bag, goals)
    return shared("stream", traj, (step, bool(check)), lambda: _arm_stream(traj, step, check))


def _arm_stream(traj: Any, step: float | None, check: bool) -> Track:
    tr = prepare(traj, step)
    tr.t = np.round(tr.t, _DECIMALS_T)
    tr.q = np.round(tr.q, _DECIMALS_Q) + 0.0
    if check:
        check_stream(tr, what=f"{step * 1000:g} ms stream" if step else "stream")
    return tr


def _pen_codes(tr: Track) -> tuple[np.ndarray, list[str]]:
    """Per sample of the (resampled) track, an index into the returned pen names ('' at 0, where no
    segment works for a pen); a later segment wins where two overlap."""
    idx, pens = pen_index(len(tr.t), ((int(seg["i0"]), int(seg["i1"]), str(seg["pen"]))
                                      for seg in tr.segments if seg.get("pen") is not None))
    return idx + 1, ["", *pens]


def _pen_names(traj: Any, tr: Track) -> list[str]:
    """Per sample of the (resampled) track, the pen its segments work for; "" where none does."""
    code, pens = _pen_codes(tr)
    return [pens[c] for c in code.tolist()]


def _columns(tr: Track) -> list[dict[str, Any]]:
    cols = [{"name": "t", "datatype": "double", "unit": "s",
             "description": "time on the plan's clock (shared by the arms of a plan)"}]
    cols += [{"name": j, "datatype": "double", "unit": "rad", "description": f"position of joint {j}"}
             for j in tr.joint_names]
    cols += [
        {"name": "pen_down", "datatype": "integer", "unit": "1",
         "description": "1 while the pen touches the canvas, else 0"},
        {"name": "pen_name", "datatype": "string", "unit": "",
         "description": "the pen (layer) the arm works with at this sample; empty when none"},
    ]
    return cols


def _meta(tr: Track, step: float | None) -> dict[str, Any]:
    return {
        "format": "tspbot-trajectory",
        "format_version": FORMAT_VERSION,
        "arm": tr.arm,
        "model": tr.model_name,
        "joint_names": list(tr.joint_names),
        "dt": step,
        "sampling": "uniform" if step else "plan samples",
        "holds": "written as samples",
        "units": {"t": "s", "q": "rad", "pen_down": "1 = pen on the canvas", "pen_name": "name"},
        "limits": {
            k: (None if v is None else np.asarray(v, float).round(9).tolist())
            for k, v in (("lower_rad", tr.lower), ("upper_rad", tr.upper),
                         ("vmax_rad_s", None if tr.vmax is None else tr.vmax * tr.speed_scale),
                         ("amax_rad_s2", None if tr.amax is None else tr.amax * tr.accel_scale))
        },
        "segments": tr.segments,
        "gripper": [
            {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in e.items()}
            for e in tr.events
        ],
        "syncs": [dict(sp) for sp in tr.syncs],
        "base_moves": [dict(b) for b in tr.base],
    }


def _quote(s: str) -> str:
    """A CSV field (RFC 4180 quoting where needed)."""
    return '"' + s.replace('"', '""') + '"' if any(c in s for c in ',"\n\r') or s != s.strip() else s


def _csv_blocks(tr: Track) -> Iterator[str]:
    """The CSV text of a stream in pieces: the header, then blocks of :data:`_ROWS` rows (so that
    writing a long stream never holds its whole text)."""
    yield ",".join(_quote(c) for c in ["t", *tr.joint_names, "pen_down", "pen_name"]) + "\n"
    dof = tr.q.shape[1]
    fmt = ",".join([f"%.{_DECIMALS_T}f"] + [f"%.{_DECIMALS_Q}f"] * dof + ["%d"])
    code, pens = _pen_codes(tr)
    ends = ["," + _quote(p) + "\n" for p in pens]
    for s0 in range(0, len(tr.t), _ROWS):
        s1 = min(s0 + _ROWS, len(tr.t))
        q = tr.q[s0:s1] + 0.0
        # the same text as the % below, formatted by numpy (the stream is rounded to its decimals)
        fields: list[Any] = [(tr.t[s0:s1], _DECIMALS_T)]
        for j in range(dof):
            fields += [",", (q[:, j], _DECIMALS_Q)]
        fast = fixed_rows([*fields, ",", (tr.pen[s0:s1], None), (code[s0:s1], ends)], s1 - s0)
        if fast is not None:
            yield fast.decode("utf-8")
            continue
        num = np.column_stack([tr.t[s0:s1], q, tr.pen[s0:s1].astype(np.float64)])
        rows = ("\n".join([fmt] * len(num)) % tuple(num.ravel())).split("\n")
        yield "".join(map(str.__add__, rows, [ends[c] for c in code[s0:s1].tolist()]))


def _csv_text(tr: Track, pens: list[str] | None = None) -> str:
    """The whole CSV text of a stream (what :func:`write_trajectories` writes in blocks)."""
    return "".join(_csv_blocks(tr))


def _write_csv(path: Path, tr: Track, compress: bool) -> Path:
    """Write the stream's CSV block by block (atomically); gzip-compressed when ``compress``
    (no name or time in the gzip header, so the same stream gives the same bytes)."""
    with fsutil.atomic_open(path, "wb") as fh:
        if compress:
            with gzip.GzipFile(filename="", mode="wb", fileobj=fh, mtime=0,
                               compresslevel=_GZIP_LEVEL) as gz:
                for block in _csv_blocks(tr):
                    gz.write(block.encode("utf-8"))
        else:
            for block in _csv_blocks(tr):
                fh.write(block.encode("utf-8"))
    return path


def _pyarrow() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ParameterError("Parquet trajectories need pyarrow: pip install 'tspbot[parquet]' "
                             "(or write csv / csv.gz)") from None
    return pa, pq


def _write_parquet(path: Path, tr: Track, step: float | None) -> Path:
    """Write the stream as Parquet (zstd), row group by row group, atomically: the CSV's columns
    with their types (``pen_down`` int8, ``pen_name`` dictionary-encoded) and the sidecar's
    ``tspbot`` metadata in the file's key-value metadata (``tspbot``, JSON)."""
    pa, pq = _pyarrow()
    code, pens = _pen_codes(tr)
    names = ["t", *tr.joint_names]
    fields = [pa.field(n, pa.float64()) for n in names]
    fields += [pa.field("pen_down", pa.int8()), pa.field("pen_name", pa.dictionary(pa.int32(), pa.string()))]
    meta = _meta(tr, step) | {"columns": _columns(tr)}
    schema = pa.schema(fields, metadata={"tspbot": json.dumps(meta)})
    pen_values = pa.array(pens, pa.string())
    with fsutil.atomic_open(path, "wb") as fh, pq.ParquetWriter(fh, schema, compression="zstd") as w:
        for s0 in range(0, len(tr.t), 8 * _ROWS):
            s1 = min(s0 + 8 * _ROWS, len(tr.t))
            cols = [pa.array(tr.t[s0:s1])] + [pa.array(tr.q[s0:s1, j] + 0.0) for j in range(tr.q.shape[1])]
            cols += [pa.array(tr.pen[s0:s1].astype(np.int8)),
                     pa.DictionaryArray.from_arrays(pa.array(code[s0:s1], pa.int32()), pen_values)]
            w.write_table(pa.Table.from_arrays(cols, schema=schema))
    return path


def _sidecar(tr: Track, step: float | None, csv_name: str) -> dict[str, Any]:
    cols = _columns(tr)
    return {
        "@context": ["http://www.w3.org/ns/csvw", {"@language": "en"}],
        "url": csv_name,
        "dc:title": f"tspbot joint trajectory of arm {tr.arm}",
        "dialect": {"header": True, "delimiter": ","},
        "tableSchema": {
            "columns": [
                {"name": c["name"], "titles": c["name"], "datatype": c["datatype"],
                 "dc:description": c["description"] + (f" ({c['unit']})" if c["unit"] else "")}
                for c in cols
            ]
        },
        "tspbot": _meta(tr, step) | {"columns": cols},
    }


def trajectory_table(traj: Any, *, dt: Any = None) -> tuple[list[str], np.ndarray]:
    """``(columns, array (T, dof + 2))``: ``t`` (s), the joints (rad), ``pen_down``.

    The samples are those of the CSV (see :func:`arm_stream` for ``dt``); ``pen_name`` is left out
    of the numeric array.
    """
    tr = arm_stream(traj, dt, check=False)
    return (["t", *tr.joint_names, "pen_down"],
            np.column_stack([tr.t, tr.q, tr.pen.astype(np.float64)]))


def trajectory_csv(traj: Any, *, dt: Any = None, check: bool = True) -> str:
    """One arm's trajectory as CSV text (header ``t,<joint names>,pen_down,pen_name``)."""
    tr = arm_stream(traj, dt, check=check)
    return _csv_text(tr)


def _json_obj(traj: Any, tr: Track, step: float | None) -> dict[str, Any]:
    out = _meta(tr, step)
    out.update({
        "t": tr.t.tolist(),
        "q": tr.q.tolist(),
        "pen_down": tr.pen.astype(int).tolist(),
        "pen_name": [p or None for p in _pen_names(traj, tr)],
    })
    return out


def trajectory_json(traj: Any, *, dt: Any = None, check: bool = True) -> dict[str, Any]:
    """One arm's trajectory as a JSON-serialisable dict (``format_version`` 2)."""
    tr = arm_stream(traj, dt, check=check)
    return _json_obj(traj, tr, stream_dt(tr, dt))


def write_trajectories(
    plan: Any,
    out_dir: str | Path,
    *,
    formats: tuple[str, ...] = ("csv", "json"),
    dt: Any = None,
    check: bool = True,
) -> list[Path]:
    """Write ``<arm>.csv`` (or ``<arm>.csv.gz``, with its ``-metadata.json`` sidecar) and/or
    ``<arm>.json`` per arm.

    Parameters
    ----------
    plan : MotionPlan or ArmTrajectory or sequence of them
    out_dir : path
        Directory to write into (each file atomically).
    formats : tuple of {"csv", "csv.gz", "parquet", "json"}
        ``csv.gz`` is the same CSV, gzip-compressed (about a third of the size; ``numpy.loadtxt``
        and ``pandas.read_csv`` read it as it is, and so does :func:`read_csv`). ``parquet`` writes
        ``<arm>.parquet`` (zstd; the sidecar's metadata inside the file; needs ``pyarrow``, the
        ``tspbot[parquet]`` extra; :func:`read_parquet` reads it back).
    dt : float, mapping of arm to float, None or "plan"
        Sample period, s (see :func:`arm_stream`).
    check : bool
        Refuse (:class:`~tspbot.errors.ValidationError`) a stream beyond the plan's limits.

    Returns
    -------
    list of Path
        The files written. File names are :func:`tspbot.names.unique_slugs` of the arm names.
        Arms are written one at a time, each stream in blocks of rows, so only one arm's stream is
        held at a time.
    """
    bad = set(formats) - set(TRAJECTORY_FORMATS)
    if bad:
        raise ParameterError(
            f"unknown trajectory format(s) {', '.join(sorted(bad))}; use "
            f"{', '.join(TRAJECTORY_FORMATS)}"
        )
    if {"csv", "csv.gz"} <= set(formats):
        raise ParameterError("write the trajectories as csv or as csv.gz, not both")
    if "parquet" in formats:
        _pyarrow()  # say so before any file is written
    trajs = plan_arms(plan)
    stems = names.unique_slugs([str(tr.arm) for tr in trajs], "arm")
    out = []
    for traj, stem in zip(trajs, stems, strict=True):
        tr = arm_stream(traj, dt, check=check)
        step = stream_dt(tr, dt)
        for fmt in ("csv", "csv.gz"):
            if fmt in formats:
                name = f"{stem}.{fmt}"
                out.append(_write_csv(Path(out_dir) / name, tr, compress=fmt == "csv.gz"))
                out.append(fsutil.write_json(Path(out_dir) / f"{name}-metadata.json",
                                             _sidecar(tr, step, name)))
        if "parquet" in formats:
            out.append(_write_parquet(Path(out_dir) / f"{stem}.parquet", tr, step))
        if "json" in formats:
            out.append(fsutil.write_json(Path(out_dir) / f"{stem}.json",
                                         _json_obj(traj, tr, step), indent=None))
        del tr
    return out


@dataclass
class TrajectoryFile:
    """A trajectory CSV read back by :func:`read_csv`.

    Attributes
    ----------
    columns : list of str
        The header: ``t``, the joint names, ``pen_down``, ``pen_name``.
    t : ndarray, shape (T,)
        s.
    q : ndarray, shape (T, dof)
        rad.
    pen_down : ndarray, shape (T,), int8
    pen_name : list of str
        Per sample ('' when none).
    meta : dict
        The sidecar's ``tspbot`` section (arm, model, dt, limits, gripper, syncs, ...); empty when
        there is no sidecar.
    """

    columns: list[str]
    t: np.ndarray
    q: np.ndarray
    pen_down: np.ndarray
    pen_name: list[str]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def joint_names(self) -> list[str]:
        return self.columns[1:-2]


def read_csv(path: str | Path) -> TrajectoryFile:
    """Read a trajectory CSV written by :func:`write_trajectories` (and its sidecar, if present);
    a name ending in ``.gz`` is read as gzip-compressed. Rows are parsed in blocks, so a mural's
    stream needs little more memory than its arrays.

    Raises
    ------
    InputError
        If the file is not a format-2 trajectory CSV (header ``t, joints..., pen_down, pen_name``).
    """
    p = Path(path)
    blocks: list[np.ndarray] = []
    pen_name: list[str] = []
    names: dict[str, str] = {}  # one string object per pen name, not one per sample
    try:
        opener = gzip.open if p.name.endswith(".gz") else open
        with opener(p, "rt", encoding="utf-8", newline="") as fh:
            reader = csv.reader(fh)
            cols = next(reader, [])
            if cols[:1] != ["t"] or cols[-2:] != ["pen_down", "pen_name"]:
                raise InputError(
                    f"{p} is not a tspbot trajectory CSV (header t, joints..., pen_down, pen_name); "
                    "files from tspbot before format 2 have a 'pen' column: plan again to rewrite them"
                )
            while True:
                body = list(itertools.islice(reader, _ROWS))
                if not body:
                    break
                if any(len(r) != len(cols) for r in body):
                    raise InputError(f"{p}: a row does not have the {len(cols)} columns of the header")
                try:
                    blocks.append(np.array([r[:-1] for r in body], dtype=np.float64))
                except ValueError as exc:
                    raise InputError(f"{p}: a value is not a number: {exc}") from None
                pen_name += [names.setdefault(r[-1], r[-1]) for r in body]
    except (OSError, EOFError, zlib.error, UnicodeDecodeError, csv.Error) as exc:  # gzip: EOF, zlib
        raise InputError(f"cannot read trajectory CSV {p}: {exc}") from None
    num = np.concatenate(blocks) if blocks else np.empty((0, len(cols) - 1))
    meta: dict[str, Any] = {}
    side = p.with_name(p.name + "-metadata.json")
    if side.is_file():
        try:
            meta = json.loads(side.read_text(encoding="utf-8")).get("tspbot", {})
        except ValueError as exc:
            raise InputError(f"cannot read the trajectory sidecar {side}: {exc}") from None
    return TrajectoryFile(cols, num[:, 0], num[:, 1:-1], num[:, -1].astype(np.int8), pen_name, meta)


def read_parquet(path: str | Path) -> TrajectoryFile:
    """Read a trajectory Parquet file written by :func:`write_trajectories` (``parquet``); its
    ``tspbot`` metadata is in the file.

    Raises
    ------
    InputError
        If the file is not a tspbot trajectory Parquet file; ParameterError without pyarrow.
    """
    pa, pq = _pyarrow()
    p = Path(path)
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowException) as exc:
        raise InputError(f"cannot read trajectory Parquet file {p}: {exc}") from None
    cols = table.column_names
    raw = (table.schema.metadata or {}).get(b"tspbot")
    if cols[:1] != ["t"] or cols[-2:] != ["pen_down", "pen_name"] or raw is None:
        raise InputError(f"{p} is not a tspbot trajectory Parquet file (columns t, joints..., "
                         "pen_down, pen_name and tspbot metadata)")
    try:
        meta = json.loads(raw)
    except ValueError as exc:
        raise InputError(f"{p}: its tspbot metadata is not JSON: {exc}") from None
    q = np.column_stack([table.column(c).to_numpy() for c in cols[1:-2]]) if len(cols) > 3 else np.empty(
        (table.num_rows, 0))
    pens = table.column("pen_name").combine_chunks()
    if isinstance(pens, pa.DictionaryArray):  # one string per pen, indexed per sample
        labels = pens.dictionary.to_pylist()
        pen_name = [labels[k] for k in pens.indices.to_numpy(zero_copy_only=False)]
    else:
        pen_name = pens.to_pylist()
    return TrajectoryFile(cols, table.column("t").to_numpy().astype(np.float64), q.astype(np.float64),
                          table.column("pen_down").to_numpy().astype(np.int8), pen_name, meta)


def read_plan_dir(plan_dir: str | Path) -> dict[str, Track]:
    """The arms of a plan directory, read from ``trajectories/<arm>.csv`` (or ``.csv.gz``) and
    their sidecars.

    Returns
    -------
    dict of str to Track
        Per arm name (the sidecar's ``arm``): its stream, limits, gripper events and sync points.

    Raises
    ------
    InputError
        When the directory has no trajectory CSV, or a CSV has no sidecar (written before format 2).
    """
    d = Path(plan_dir) / "trajectories"
    files = sorted([*d.glob("*.csv"), *d.glob("*.csv.gz"), *d.glob("*.parquet")])
    if not files:
        raise InputError(f"{plan_dir} has no trajectories/*.csv (or .csv.gz, .parquet); run "
                         "`tspbot plan` to write one")
    out: dict[str, Track] = {}
    for p in files:
        f = read_parquet(p) if p.suffix == ".parquet" else read_csv(p)
        m = f.meta
        if not m:
            raise InputError(f"{p} has no sidecar {p.name}-metadata.json; plan again to write it")
        lim = {k: None if v is None else np.asarray(v, dtype=np.float64)
               for k, v in m.get("limits", {}).items()}
        arr = lim.get

        tr = Track(
            str(m["arm"]), str(m.get("model", "")), f.joint_names, f.t, f.q, f.pen_down,
            arr("lower_rad"), arr("upper_rad"), arr("vmax_rad_s"), None,
            list(m.get("segments", [])), list(m.get("gripper", [])), list(m.get("syncs", [])),
            arr("amax_rad_s2"),
            base=list(m.get("base_moves", [])),
        )
        if tr.arm in out:
            raise InputError(f"{plan_dir}: two trajectory files for arm {tr.arm}")
        out[tr.arm] = tr
    return out
