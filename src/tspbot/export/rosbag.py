"""The plan as ROS 2 messages: a rosbag2 directory and ``FollowJointTrajectory`` goals, written without ROS.

The bag (:func:`write_rosbag`) is a directory (``rosbag2_plan/`` in a plan directory; no ``.bag``
suffix, which readers take for ROS 1) with MCAP storage by default (the default of ROS 2 since
Iron, readable in Humble with ``rosbag2_storage_mcap``), its chunks zstd-compressed as
``ros2 bag record``'s ``zstd_fast`` profile writes them, or sqlite3 (uncompressed). Its ``metadata.yaml`` is
rosbag2 format version 8: Jazzy reads it (QoS profiles as a string below version 9), and so does
Humble, which does not know the topics' ``type_description_hash`` and skips it; version 9 writes the
QoS profiles as a list, which Humble's parser cannot read.

Per arm, one topic of ``trajectory_msgs/msg/JointTrajectory`` messages (:func:`default_topic`):

- UR arms: the UR ROS 2 driver's ``/scaled_joint_trajectory_controller/joint_trajectory``; with
  two UR arms each in its own namespace ``/<arm>/scaled_joint_trajectory_controller/...`` (the
  driver launched with ``namespace:=<arm>``).
- the iiwa: lbr_fri_ros2_stack's ``/lbr/joint_trajectory_controller/joint_trajectory`` (robot name
  ``lbr``), joint names ``A1`` .. ``A7`` as that controller's configuration lists them.

Timing contract: every message has a zero ``header.stamp`` ("start on receipt") and the bag time
of a message is when its chunk starts on the plan's clock (plus ``start_time_s``). Point times
(``time_from_start``) count from the chunk's start, so bag time + ``time_from_start`` is the
point's time on the plan's clock; ``ros2 bag play`` therefore sends each chunk when the previous
one ends. Each chunk's first point is the previous chunk's last (its end state, at
``time_from_start`` 0). Chunks end where the arm is at rest (controllers since Iron refuse a
trajectory that ends moving unless ``allow_nonzero_velocity_at_trajectory_end`` is set), at every
dual-arm sync point, and otherwise after about ``max_points`` points; a hold is written as its first
and last point (the controller interpolates between them). A bag replays the nominal timing; it
does not enforce the dual-arm interlocks (``tspbot run`` and the URScript programs do).

A mobile base's moves are ``geometry_msgs/msg/PoseStamped`` messages on ``base_topic`` (default
Nav2's ``/goal_pose``): the arm base's pose in the cell's world frame for each region, at the time
the plan starts moving there.

:func:`write_goals` writes the same chunks as ``control_msgs/action/FollowJointTrajectory`` goals
(JSON, which is also YAML; gzip-compressed by default, ``<arm>.json.gz``), for users who send goals
instead of replaying a bag. Both writers take one arm's stream at a time and write it chunk by
chunk, so a long plan is never held twice.
"""

from __future__ import annotations

import contextlib
import gzip
import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil, names
from tspbot.errors import InputError, ParameterError
from tspbot.export._numfmt import fixed_rows
from tspbot.export._traj import Track, family, plan_arms, stream_dt
from tspbot.export.trajectories import arm_stream
from tspbot.motion.trajectory import ArmTrajectory

__all__ = [
    "MSGTYPE",
    "POSE_MSGTYPE",
    "STORAGES",
    "Chunk",
    "arm_chunks",
    "default_joint_names",
    "default_topic",
    "read_rosbag",
    "ros2_from_plan_dir",
    "write_goals",
    "write_rosbag",
]

MSGTYPE = "trajectory_msgs/msg/JointTrajectory"
POSE_MSGTYPE = "geometry_msgs/msg/PoseStamped"
STORAGES = ("mcap", "sqlite3")
_REST = 1e-6  # rad/s: a sample slower than this on every joint is at rest
_MASK_BLOCK = 1 << 16  # samples per block of the rest / hold masks


def _ros_name(arm: str) -> str:
    """``arm`` as a ROS name token: letters, digits and ``_``, not starting with a digit."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", names.slug(arm, "arm"))
    return s if s[:1].isalpha() else "arm_" + s


def default_topic(arm: str, model_name: str, n_same: int = 1) -> str:
    """The controller topic an arm's trajectory goes to by default.

    Parameters
    ----------
    arm : str
    model_name : str
    n_same : int
        How many arms of the plan share the arm's robot family (two UR arms get a namespace each).
    """
    fam = family(model_name)
    if fam == "ur":
        base = "/scaled_joint_trajectory_controller/joint_trajectory"
        return base if n_same == 1 else f"/{_ros_name(arm)}{base}"
    if fam == "iiwa":
        ns = "lbr" if n_same == 1 else _ros_name(arm)
        return f"/{ns}/joint_trajectory_controller/joint_trajectory"
    return f"/{_ros_name(arm)}/joint_trajectory_controller/joint_trajectory"


def default_joint_names(joint_names: list[str], model_name: str) -> list[str]:
    """The joint names the default controller expects: the iiwa's ``lbr_A1`` -> ``A1``."""
    if family(model_name) == "iiwa":
        return [re.sub(r"^.*?(A[1-7])$", r"\1", j) for j in joint_names]
    return list(joint_names)


@dataclass(frozen=True)
class Chunk:
    """One message / goal of an arm: samples ``i0 .. i1`` (inclusive) of its stream.

    ``t0`` (s) is the time of sample ``i0`` on the plan's clock; ``keep`` the indices written
    (a hold's inner samples are left out); ``sync`` the sync point the chunk ends at, if any.
    """

    i0: int
    i1: int
    t0: float
    keep: np.ndarray
    sync: dict[str, Any] | None = None


def _velocities(tr: Track) -> np.ndarray:
    if tr.qd is not None:
        return tr.qd
    if len(tr.t) > 1:
        return np.gradient(tr.q, tr.t, axis=0)
    return np.zeros_like(tr.q)


def arm_chunks(tr: Track, max_points: int = 2000) -> list[Chunk]:
    """Split an arm's stream into chunks that end at rest (see the module docstring).

    A chunk ends at the last rest sample before it would pass ``max_points`` points, at each sync
    point, and at the stream's end; a motion longer than ``max_points`` without rest stays whole.
    """
    if not isinstance(max_points, int) or max_points < 2:
        raise ParameterError(f"max_points must be an integer >= 2, got {max_points!r}")
    n = len(tr.t)
    if n == 0:
        return []
    v = _velocities(tr)
    rest = np.empty(n, bool)
    same = np.zeros(n, bool)
    # in blocks: a mural's whole-stream |v| and q comparisons would be temporaries the size of the
    # stream on top of the writer's peak
    for b in range(0, n, _MASK_BLOCK):
        e = min(n, b + _MASK_BLOCK)
        rest[b:e] = np.all(np.abs(v[b:e]) <= _REST, axis=1)
        lo = max(b, 1)
        same[lo:e] = np.all(tr.q[lo:e] == tr.q[lo - 1:e - 1], axis=1)
    rest[-1] = True
    # a sync point ends the chunk at the arm's rest there: the last sample at or before its
    # time, or the next one where that one is still arriving (the grid rarely hits the time)
    sync_at = {}
    for sp in tr.syncs:
        k = int(np.clip(np.searchsorted(tr.t, sp["t"] + 1e-9, side="right") - 1, 0, n - 1))
        if not rest[k] and k + 1 < n and rest[k + 1]:
            k += 1
        sync_at.setdefault(k, sp)
    hard = sorted(k for k in sync_at if 0 < k < n - 1)
    rest_idx = np.flatnonzero(rest)
    out: list[Chunk] = []
    i0 = 0
    while i0 < n - 1:
        nxt_hard = next((k for k in hard if k > i0), n - 1)
        # keep-count of a candidate end e: samples i0..e minus inner hold samples
        lim = i0 + max_points - 1
        if nxt_hard <= lim:
            end = nxt_hard
        else:
            # the last rest sample in (i0, lim], else the first after lim (rest_idx is sorted)
            j = int(np.searchsorted(rest_idx, lim, side="right"))
            if j > 0 and rest_idx[j - 1] > i0:
                end = int(rest_idx[j - 1])
            else:
                end = min(int(rest_idx[j]) if j < len(rest_idx) else n - 1, nxt_hard)
        idx = np.arange(i0, end + 1)
        inner = same[idx] & np.concatenate([same[idx[1:]], [False]]) & rest[idx]
        inner[0] = False
        out.append(Chunk(i0, end, float(tr.t[i0]), idx[~inner], sync_at.get(end)))
        i0 = end
    if not out:  # a single sample
        out.append(Chunk(0, 0, float(tr.t[0]), np.array([0]), sync_at.get(0)))
    return out


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


@dataclass
class _ArmOut:
    tr: Track
    topic: str
    joint_names: list[str]
    chunks: list[Chunk]
    vel: np.ndarray  # joint velocities (rad/s) of every stream sample, as computed

    def velocities(self, idx: Any) -> np.ndarray:
        """The velocities of samples ``idx`` as written: rounded to nrad/s like the positions' nrad.

        Rounded per chunk, not once for the whole stream: a mural's rounded copy (and numpy's
        temporary) would add twice the stream's velocity array to the writer's peak memory.
        """
        return np.round(self.vel[idx], 9) + 0.0


@dataclass
class _ArmSpec:
    traj: Any
    arm: str
    topic: str
    joint_names: list[str] | None


def _specs(plan: Any, topics: dict[str, str] | None,
           joint_names: dict[str, list[str]] | None) -> list[_ArmSpec]:
    """Per arm, its topic and controller joint names (checked before any stream is computed)."""
    trajs = plan_arms(plan)
    if not trajs:
        raise ParameterError("the plan has no arm trajectories to write")
    arms = [(str(t.arm), t.model if isinstance(t, ArmTrajectory) else t.model_name) for t in trajs]
    models = [m if isinstance(m, str) else str(getattr(m, "name", "") or "") for _, m in arms]
    fams = [family(m) for m in models]
    out = []
    for traj, (arm, _), model, fam in zip(trajs, arms, models, fams, strict=True):
        topic = (topics or {}).get(arm) or default_topic(arm, model, fams.count(fam))
        if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", topic):
            raise ParameterError(f"arm {arm}: {topic!r} is not a ROS topic name such as /a/b")
        out.append(_ArmSpec(traj, arm, topic, (joint_names or {}).get(arm)))
    topics_used = [a.topic for a in out]
    if len(set(topics_used)) != len(topics_used):
        raise ParameterError(f"two arms would publish on one topic: {topics_used}; give topics")
    return out


def _arm_out(spec: _ArmSpec, dt: Any, max_points: int, check: bool) -> _ArmOut:
    """One arm's stream, chunks and velocities (computed when that arm is written)."""
    tr = arm_stream(spec.traj, dt, check=check)
    jn = list(spec.joint_names or default_joint_names(tr.joint_names, tr.model_name))
    if len(jn) != tr.q.shape[1]:
        raise ParameterError(f"arm {tr.arm}: {len(jn)} joint names for {tr.q.shape[1]} joints")
    if len(tr.t) and float(tr.t[-1]) > 2**31 - 1:
        raise InputError(f"arm {tr.arm}: trajectory time {tr.t[-1]:.3g} s is beyond what a "
                         "ROS Duration holds; the motion plan's timing is broken")
    return _ArmOut(tr, spec.topic, jn, arm_chunks(tr, max_points), _velocities(tr))


def _prepare(plan: Any, dt: Any, topics: dict[str, str] | None,
             joint_names: dict[str, list[str]] | None, max_points: int,
             check: bool) -> tuple[list[Any], list[_ArmOut]]:
    """Every arm's :class:`_ArmOut` at once (the writers take them one at a time instead)."""
    specs = _specs(plan, topics, joint_names)
    return [s.traj for s in specs], [_arm_out(s, dt, max_points, check) for s in specs]


def _cdr_u32(buf: bytearray, n: int) -> None:
    buf += b"\0" * (-len(buf) % 4)  # CDR aligns a 4-byte value to 4 (offsets after the header)
    buf += struct.pack("<I", n)


def _cdr_string(buf: bytearray, s: str) -> None:
    raw = s.encode("utf-8")
    _cdr_u32(buf, len(raw) + 1)
    buf += raw + b"\0"


def _point_dtype(dof: int, phase: int) -> np.dtype:
    """One ``JointTrajectoryPoint`` (positions, velocities, empty accelerations and effort,
    ``time_from_start``) as little-endian CDR, starting at an offset ``phase`` mod 8 (0 or 4).

    Only the padding before the two float64 arrays depends on the phase; every point ends 8-aligned.
    """
    o = 0 if phase == 4 else 4  # padding after the positions' length
    fields = [("n_pos", "<u4", 0), ("pos", ("<f8", (dof,)), 4 + o),
              ("n_vel", "<u4", 4 + o + 8 * dof)]
    v0 = 8 + o + 8 * dof
    pad = -(phase + v0) % 8
    fields += [("vel", ("<f8", (dof,)), v0 + pad)]
    rest = v0 + pad + 8 * dof
    fields += [("n_acc", "<u4", rest), ("n_eff", "<u4", rest + 4), ("sec", "<i4", rest + 8),
               ("nsec", "<u4", rest + 12)]
    return np.dtype({"names": [f[0] for f in fields], "formats": [f[1] for f in fields],
                     "offsets": [f[2] for f in fields], "itemsize": rest + 16})


def joint_trajectory_cdr(joint_names: list[str], time_from_start_s: np.ndarray,
                         positions: np.ndarray, velocities: np.ndarray) -> bytes:
    """A ``trajectory_msgs/msg/JointTrajectory`` (zero stamp, empty ``frame_id``, no accelerations
    or effort) as CDR bytes, byte for byte what rosbags' ``serialize_cdr`` gives, in one numpy pass.

    Written here because rosbags serialises from one Python message object per trajectory point,
    which for a mural's millions of points costs most of the bag's time and memory; the tests
    compare these bytes with rosbags' own serialiser.

    ``time_from_start_s`` (s, ``(N,)``) is rounded to whole nanoseconds as ``round(s * 1e9)``;
    ``positions`` and ``velocities`` are ``(N, dof)`` float64.
    """
    q = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    n, dof = q.shape
    ns = np.round(np.asarray(time_from_start_s, dtype=np.float64) * 1e9).astype(np.int64)
    if np.any((ns < 0) | (ns // 1_000_000_000 > 2**31 - 1)):
        raise InputError("a point's time_from_start is negative or beyond what a ROS Duration holds")
    buf = bytearray(b"\x00\x01\x00\x00")  # CDR little endian, then the body
    body = bytearray(struct.pack("<iI", 0, 0))  # header.stamp
    _cdr_string(body, "")
    _cdr_u32(body, len(joint_names))
    for j in joint_names:
        _cdr_string(body, j)
    _cdr_u32(body, n)
    out = []
    first = len(body) % 8
    for phase, sl in ((first, slice(0, min(n, 1))), (0, slice(min(n, 1), n))):
        m = sl.stop - sl.start
        if m <= 0:
            continue
        rec = np.zeros(m, dtype=_point_dtype(dof, phase))
        rec["n_pos"] = dof
        rec["pos"] = q[sl]
        rec["n_vel"] = dof
        rec["vel"] = v[sl]
        rec["sec"] = ns[sl] // 1_000_000_000
        rec["nsec"] = ns[sl] % 1_000_000_000
        out.append(rec.tobytes())
    return bytes(buf + body) + b"".join(out)


def _quaternion(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def write_rosbag(
    plan: Any,
    path: str | Path,
    *,
    storage: str = "mcap",
    dt: Any = None,
    topics: dict[str, str] | None = None,
    joint_names: dict[str, list[str]] | None = None,
    max_points: int = 2000,
    base_topic: str = "/goal_pose",
    base_frame: str = "map",
    start_time_s: float = 0.0,
    check: bool = True,
    compress: bool = True,
) -> Path:
    """Write the plan into the ROS 2 bag directory ``path`` (atomically; replaced if it exists).

    The arms are written one after the other, each from its own stream, so only one arm's stream is
    held at a time; the messages are encoded in one numpy pass per chunk
    (:func:`joint_trajectory_cdr`).

    Parameters
    ----------
    plan : MotionPlan or ArmTrajectory or sequence of them
    path : path
        Bag directory, e.g. ``plan/rosbag2_plan`` (no ``.bag`` suffix).
    storage : {"mcap", "sqlite3"}
    dt : float, mapping of arm to float, None or "plan"
        Sample period of the points, s (the CSV's: :func:`tspbot.export.trajectories.arm_stream`).
    topics : dict of str to str, optional
        Topic per arm name; default :func:`default_topic`.
    joint_names : dict of str to list of str, optional
        Joint names per arm as the controller knows them; default :func:`default_joint_names`.
    max_points : int
        Points per message, roughly (chunks end at rest).
    base_topic, base_frame : str
        Topic and ``frame_id`` of the mobile base's ``PoseStamped`` goals.
    start_time_s : float
        Bag time of the plan's time 0 (s since the epoch; 0 keeps bag time = plan time).
    check : bool
        Refuse a stream beyond the plan's limits (:class:`~tspbot.errors.ValidationError`).
    compress : bool
        MCAP storage: compress its chunks with zstd (what ``ros2 bag record`` does with
        ``--storage-preset-profile zstd_fast``; rosbag2's MCAP plugin and every MCAP reader
        decompress them, and ``metadata.yaml`` says no file or message compression, as it should).
        The sqlite3 storage is written uncompressed either way.

    Returns
    -------
    Path
        The bag directory.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    if storage not in STORAGES:
        raise ParameterError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    if not isinstance(compress, bool):
        raise ParameterError(f"compress must be True or False, got {compress!r}")
    if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", base_topic):
        raise ParameterError(f"base_topic {base_topic!r} is not a ROS topic name such as /goal_pose")
    ts = _typestore()
    Header = ts.types["std_msgs/msg/Header"]
    specs = _specs(plan, topics, joint_names)
    zero = ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    t0_ns = int(round(start_time_s * 1e9))  # noqa: RUF046
    moves: list[tuple[float, np.ndarray]] = []
    with fsutil.atomic_dir(path) as tmp:
        tmp.rmdir()  # the writer creates the directory itself
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(tmp, version=8, storage_plugin=plugin)
        if compress and storage == "mcap":  # zstd inside the MCAP chunks (metadata: no compression)
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            writer.set_custom_data("tspbot.timing", "zero stamps; bag time = chunk start")
            for spec in specs:  # one arm's stream at a time
                a = _arm_out(spec, dt, max_points, check)
                conn = writer.add_connection(a.topic, MSGTYPE, typestore=ts)
                for c in a.chunks:
                    data = joint_trajectory_cdr(a.joint_names, a.tr.t[c.keep] - c.t0,
                                                a.tr.q[c.keep], a.velocities(c.keep))
                    writer.write(conn, t0_ns + int(round(c.t0 * 1e9)), data)  # noqa: RUF046
                moves += [(b["t"], np.asarray(b["pose"], dtype=np.float64)) for b in a.tr.base]
                del a
            moves.sort(key=lambda m: m[0])
            if moves:
                P = ts.types
                conn = writer.add_connection(base_topic, POSE_MSGTYPE, typestore=ts)
                for t, T in moves:
                    x, y, z, w = _quaternion(T[:3, :3])
                    msg = P[POSE_MSGTYPE](
                        header=Header(stamp=zero, frame_id=base_frame),
                        pose=P["geometry_msgs/msg/Pose"](
                            position=P["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                            orientation=P["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)))
                    writer.write(conn, t0_ns + int(round(t * 1e9)),  # noqa: RUF046
                                 ts.serialize_cdr(msg, POSE_MSGTYPE))
    return Path(path)


def _dur_dict(seconds: float) -> dict[str, int]:
    ns = int(round(seconds * 1e9))  # noqa: RUF046
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


_GOAL_BLOCK = 4096  # goal points formatted at a time


def _points_json(q: np.ndarray, v: np.ndarray, ns: np.ndarray) -> bytes:
    """The ``points`` of a goal as JSON text (UTF-8 bytes), without building a dict per point.

    Positions and velocities are written with 9 decimals: the stream is rounded to them (nrad,
    nrad/s), so the text parses back to exactly the stream's numbers, and ``%.9f`` formats three
    times faster than the shortest ``repr`` (a mural's goals hold tens of millions of numbers).
    Bytes, not text: they go to the file as they are (decoding and encoding them again took about
    a third of the time the kernels take to write them).
    """
    d = q.shape[1]
    if not len(q):
        return b""
    # the same text as the % below, formatted by the fixed_rows kernels (the stream is rounded to
    # 9 decimals)
    fields: list[Any] = ['{"positions": [']
    for name, a in (("positions", q), ("velocities", v)):
        if name == "velocities":
            fields.append('], "velocities": [')
        for j in range(d):
            fields += [", "] if j else []
            fields.append((a[:, j], 9))
    fields += ['], "accelerations": [], "effort": [], "time_from_start": {"sec": ',
               (ns // 1_000_000_000, None), ', "nanosec": ', (ns % 1_000_000_000, None), "}}, "]
    fast = fixed_rows(fields, len(q))
    if fast is not None:
        return fast[:-2]  # rows joined by ", ": not after the last
    one = ('{"positions": [' + ", ".join(["%.9f"] * d) + '], "velocities": [' + ", ".join(["%.9f"] * d)
           + '], "accelerations": [], "effort": [], "time_from_start": {"sec": %d, "nanosec": %d}}')
    cols = np.empty((len(q), 2 * d + 2), dtype=object)  # floats, then two ints: one flat tuple for %
    cols[:, :d], cols[:, d : 2 * d] = q.tolist(), v.tolist()
    cols[:, 2 * d], cols[:, 2 * d + 1] = (ns // 1_000_000_000).tolist(), (ns % 1_000_000_000).tolist()
    return (", ".join([one] * len(q)) % tuple(cols.ravel().tolist())).encode("utf-8")


def _goal_head(a: _ArmOut, dt: Any) -> dict[str, Any]:
    return {
        "format": "tspbot-follow-joint-trajectory",
        "format_version": 1,
        "arm": a.tr.arm,
        "action": a.topic.rsplit("/", 1)[0] + "/follow_joint_trajectory",
        "action_type": "control_msgs/action/FollowJointTrajectory",
        "dt": stream_dt(a.tr, dt),
    }


def _goal(a: _ArmOut, c: Chunk, points: Any, goal_time_tolerance_s: float) -> dict[str, Any]:
    return {
        "t0_s": c.t0,
        "sync": c.sync,
        "goal": {
            "trajectory": {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                           "joint_names": list(a.joint_names), "points": points},
            "multi_dof_trajectory": {"header": {"stamp": {"sec": 0, "nanosec": 0},
                                                "frame_id": ""},
                                     "joint_names": [], "points": []},
            "path_tolerance": [], "goal_tolerance": [], "component_path_tolerance": [],
            "component_goal_tolerance": [],
            "goal_time_tolerance": _dur_dict(goal_time_tolerance_s),
        },
    }


def goal_document(a: _ArmOut, dt: Any = None, goal_time_tolerance_s: float = 0.5) -> dict[str, Any]:
    """One arm's goals file as one JSON object, built whole in memory (:func:`write_goals` writes
    the same text chunk by chunk)."""
    goals = []
    for c in a.chunks:
        pts = [{"positions": a.tr.q[i].tolist(), "velocities": a.velocities(i).tolist(),
                "accelerations": [], "effort": [],
                "time_from_start": _dur_dict(float(a.tr.t[i]) - c.t0)} for i in c.keep]
        goals.append(_goal(a, c, pts, goal_time_tolerance_s))
    return _goal_head(a, dt) | {"goals": goals}


def _goal_blocks(a: _ArmOut, dt: Any, goal_time_tolerance_s: float) -> Any:
    """The goals file's JSON text in pieces (UTF-8 bytes): the head, then one goal per chunk."""
    head = json.dumps(_goal_head(a, dt) | {"goals": []})
    yield head[:-2].encode("utf-8")  # ...'"goals": [' without ']}'
    mark = "\x00points\x00"
    for k, c in enumerate(a.chunks):
        pre, post = json.dumps(_goal(a, c, mark, goal_time_tolerance_s)).split(json.dumps(mark))
        yield ((", " if k else "") + pre + "[").encode("utf-8")
        # a motion without rest is one chunk however long: its points go out in blocks too
        for j0 in range(0, len(c.keep), _GOAL_BLOCK):
            keep = c.keep[j0:j0 + _GOAL_BLOCK]
            ns = np.round((a.tr.t[keep] - c.t0) * 1e9).astype(np.int64)
            if j0:
                yield b", "
            yield _points_json(a.tr.q[keep], a.velocities(keep), ns)
        yield ("]" + post).encode("utf-8")
    yield b"]}\n"


def write_goals(
    plan: Any,
    out_dir: str | Path,
    *,
    dt: Any = None,
    topics: dict[str, str] | None = None,
    joint_names: dict[str, list[str]] | None = None,
    max_points: int = 2000,
    goal_time_tolerance_s: float = 0.5,
    check: bool = True,
    compress: bool = True,
) -> list[Path]:
    """Write ``<arm>.json.gz`` (``compress``) or ``<arm>.json`` per arm: the bag's chunks as
    ``FollowJointTrajectory`` goals.

    Each file holds ``action`` (the controller's action server, ``.../follow_joint_trajectory``),
    ``action_type`` and ``goals``: per chunk its plan time ``t0_s`` (s), the sync point to pass
    after it (``sync``, dual-arm plans) and ``goal`` in the ROS 2 field layout of
    ``control_msgs/action/FollowJointTrajectory`` (``ros2 action send_goal`` takes it as YAML).
    Send them in order, each when the previous one has succeeded. Options as :func:`write_rosbag`.
    The goals repeat the bag's points as text, so they are gzip-compressed by default (a quarter of
    the size; ``json.load(gzip.open(path))`` reads them). Arms are written one at a time, each
    chunk by chunk.
    """
    if not isinstance(compress, bool):
        raise ParameterError(f"compress must be True or False, got {compress!r}")
    specs = _specs(plan, topics, joint_names)
    stems = names.unique_slugs([s.arm for s in specs], "arm")
    out = []
    for spec, stem in zip(specs, stems, strict=True):
        a = _arm_out(spec, dt, max_points, check)
        path = Path(out_dir) / (f"{stem}.json.gz" if compress else f"{stem}.json")
        with fsutil.atomic_open(path, "wb") as fh:
            sink: Any = (gzip.GzipFile(filename="", mode="wb", fileobj=fh, mtime=0, compresslevel=1)
                         if compress else contextlib.nullcontext(fh))
            with sink as f:
                for block in _goal_blocks(a, dt, goal_time_tolerance_s):
                    f.write(block)
        out.append(path)
        del a
    return out


def ros2_from_plan_dir(
    plan_dir: str | Path,
    bag: str | Path,
    goals: str | Path | None = None,
    **options: Any,
) -> list[Path]:
    """Write the bag (and the goals) of a written plan directory again, from its trajectory CSVs.

    For another storage or other topics than ``tspbot plan`` wrote, without planning again.
    ``options`` are those of :func:`write_rosbag` (``storage``, ``topics``, ...; ``dt`` is the CSVs'
    grid). Returns the bag directory, and the goal files when ``goals`` is given.
    """
    from tspbot.export.trajectories import read_plan_dir

    arms = list(read_plan_dir(plan_dir).values())
    options = {k: v for k, v in options.items() if v is not None}
    out = [write_rosbag(arms, bag, dt="plan", **options)]
    if goals is not None:
        gopts = {k: v for k, v in options.items()
                 if k in ("topics", "joint_names", "max_points", "check")}
        out += write_goals(arms, goals, dt="plan", **gopts)
    return out


def read_rosbag(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read the trajectories of a JointTrajectory bag (e.g. one from :func:`write_rosbag`).

    Every point is timed as the message's bag time + ``time_from_start`` (the contract of
    :func:`write_rosbag`; with a nonzero ``header.stamp``, the stamp + ``time_from_start``).

    Returns
    -------
    dict
        Per topic: ``joint_names``, ``t (T,)`` s, ``positions (T, dof)`` rad, ``velocities (T, dof)``
        rad/s (empty columns if absent), ``messages`` (count).
    """
    from rosbags.rosbag2 import Reader

    ts = _typestore()
    p = Path(path)
    if not (p / "metadata.yaml").is_file():
        raise InputError(f"{p} is not a ROS 2 bag directory (no metadata.yaml)")
    acc: dict[str, dict[str, Any]] = {}
    with Reader(p) as reader:
        conns = [c for c in reader.connections if c.msgtype == MSGTYPE]
        for conn, stamp_ns, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            st = msg.header.stamp
            t0 = st.sec + st.nanosec * 1e-9 if (st.sec or st.nanosec) else stamp_ns * 1e-9
            a = acc.setdefault(conn.topic, {"names": list(msg.joint_names), "t": [], "q": [],
                                            "v": [], "n": 0})
            for pt in msg.points:
                a["t"].append(t0 + pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
                a["q"].append(np.asarray(pt.positions, dtype=np.float64))
                a["v"].append(np.asarray(pt.velocities, dtype=np.float64))
            a["n"] += 1
    return {
        topic: {
            "joint_names": a["names"],
            "t": np.asarray(a["t"]),
            "positions": np.vstack(a["q"]) if a["q"] else np.empty((0, len(a["names"]))),
            "velocities": np.vstack(a["v"]) if a["v"] else np.empty((0, len(a["names"]))),
            "messages": a["n"],
        }
        for topic, a in acc.items()
    }
