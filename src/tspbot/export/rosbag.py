"""The plan as ROS 2 messages: a rosbag2 directory and ``FollowJointTrajectory`` goals, written without ROS.

The bag (:func:`write_rosbag`) is a directory (``rosbag2_plan/`` in a plan directory; no ``.bag``
suffix, which readers take for ROS 1) with MCAP storage by default (the default of ROS 2 since
Iron, readable in Humble with ``rosbag2_storage_mcap``), or sqlite3. Its ``metadata.yaml`` is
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
(JSON, which is also YAML), for users who send goals instead of replaying a bag.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil, names
from tspbot.errors import InputError, ParameterError
from tspbot.export._traj import Track, family, plan_arms, stream_dt, track
from tspbot.export.trajectories import arm_stream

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
    rest = np.all(np.abs(v) <= _REST, axis=1)
    rest[-1] = True
    same = np.zeros(n, bool)
    same[1:] = np.all(tr.q[1:] == tr.q[:-1], axis=1)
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
            cand = rest_idx[(rest_idx > i0) & (rest_idx <= lim)]
            if len(cand):
                end = int(cand[-1])
            else:
                later = rest_idx[rest_idx > lim]
                end = min(int(later[0]) if len(later) else n - 1, nxt_hard)
        idx = np.arange(i0, end + 1)
        inner = same[idx] & np.concatenate([same[idx[1:]], [False]]) & rest[idx]
        inner[0] = False
        out.append(Chunk(i0, end, float(tr.t[i0]), idx[~inner], sync_at.get(end)))
        i0 = end
    if not out:  # a single sample
        out.append(Chunk(0, 0, float(tr.t[0]), np.array([0]), sync_at.get(0)))
    return out


def _duration(ts: Any, seconds: float, kind: str) -> Any:
    ns = int(round(seconds * 1e9))  # noqa: RUF046 - numpy floats round to floats
    return ts.types[kind](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


@dataclass
class _ArmOut:
    tr: Track
    topic: str
    joint_names: list[str]
    chunks: list[Chunk]
    vel: np.ndarray


def _prepare(plan: Any, dt: Any, topics: dict[str, str] | None,
             joint_names: dict[str, list[str]] | None, max_points: int,
             check: bool) -> tuple[list[Any], list[_ArmOut]]:
    trajs = plan_arms(plan)
    if not trajs:
        raise ParameterError("the plan has no arm trajectories to write")
    raw = [track(t) for t in trajs]
    fams = [family(r.model_name) for r in raw]
    arms = []
    for traj, r, fam in zip(trajs, raw, fams):
        tr = arm_stream(traj, dt, check=check)
        topic = (topics or {}).get(r.arm) or default_topic(r.arm, r.model_name, fams.count(fam))
        if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", topic):
            raise ParameterError(f"arm {r.arm}: {topic!r} is not a ROS topic name such as /a/b")
        jn = list((joint_names or {}).get(r.arm) or default_joint_names(tr.joint_names, tr.model_name))
        if len(jn) != tr.q.shape[1]:
            raise ParameterError(f"arm {r.arm}: {len(jn)} joint names for {tr.q.shape[1]} joints")
        if len(tr.t) and float(tr.t[-1]) > 2**31 - 1:
            raise InputError(f"arm {r.arm}: trajectory time {tr.t[-1]:.3g} s is beyond what a "
                             "ROS Duration holds; the motion plan's timing is broken")
        vel = np.round(_velocities(tr), 9) + 0.0  # nrad/s, as the positions' nrad
        arms.append(_ArmOut(tr, topic, jn, arm_chunks(tr, max_points), vel))
    topics_used = [a.topic for a in arms]
    if len(set(topics_used)) != len(topics_used):
        raise ParameterError(f"two arms would publish on one topic: {topics_used}; give topics")
    return trajs, arms


def _points(ts: Any, a: _ArmOut, c: Chunk) -> list[Any]:
    Point = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    empty = np.empty(0, dtype=np.float64)
    return [
        Point(positions=np.ascontiguousarray(a.tr.q[i]),
              velocities=np.ascontiguousarray(a.vel[i]),
              accelerations=empty, effort=empty,
              time_from_start=_duration(ts, float(a.tr.t[i]) - c.t0,
                                        "builtin_interfaces/msg/Duration"))
        for i in c.keep
    ]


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
) -> Path:
    """Write the plan into the ROS 2 bag directory ``path`` (atomically; replaced if it exists).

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

    Returns
    -------
    Path
        The bag directory.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    if storage not in STORAGES:
        raise ParameterError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", base_topic):
        raise ParameterError(f"base_topic {base_topic!r} is not a ROS topic name such as /goal_pose")
    ts = _typestore()
    Header = ts.types["std_msgs/msg/Header"]
    Traj = ts.types[MSGTYPE]
    _, arms = _prepare(plan, dt, topics, joint_names, max_points, check)
    zero = ts.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    t0_ns = int(round(start_time_s * 1e9))  # noqa: RUF046
    moves = sorted(((b["t"], np.asarray(b["pose"], dtype=np.float64)) for a in arms
                    for b in a.tr.base), key=lambda m: m[0])
    with fsutil.atomic_dir(path) as tmp:
        tmp.rmdir()  # the writer creates the directory itself
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer(tmp, version=8, storage_plugin=plugin) as writer:
            writer.set_custom_data("tspbot.timing", "zero stamps; bag time = chunk start")
            for a in arms:
                conn = writer.add_connection(a.topic, MSGTYPE, typestore=ts)
                for c in a.chunks:
                    msg = Traj(header=Header(stamp=zero, frame_id=""),
                               joint_names=list(a.joint_names), points=_points(ts, a, c))
                    writer.write(conn, t0_ns + int(round(c.t0 * 1e9)),  # noqa: RUF046
                                 ts.serialize_cdr(msg, MSGTYPE))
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
) -> list[Path]:
    """Write ``<arm>.json`` per arm: the bag's chunks as ``FollowJointTrajectory`` goals.

    Each file holds ``action`` (the controller's action server, ``.../follow_joint_trajectory``),
    ``action_type`` and ``goals``: per chunk its plan time ``t0_s`` (s), the sync point to pass
    after it (``sync``, dual-arm plans) and ``goal`` in the ROS 2 field layout of
    ``control_msgs/action/FollowJointTrajectory`` (``ros2 action send_goal`` takes it as YAML).
    Send them in order, each when the previous one has succeeded. Options as :func:`write_rosbag`.
    """
    _, arms = _prepare(plan, dt, topics, joint_names, max_points, check)
    stems = names.unique_slugs([a.tr.arm for a in arms], "arm")
    out = []
    for a, stem in zip(arms, stems):
        goals = []
        for c in a.chunks:
            pts = [{"positions": a.tr.q[i].tolist(), "velocities": a.vel[i].tolist(),
                    "accelerations": [], "effort": [],
                    "time_from_start": _dur_dict(float(a.tr.t[i]) - c.t0)} for i in c.keep]
            goals.append({
                "t0_s": c.t0,
                "sync": c.sync,
                "goal": {
                    "trajectory": {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                                   "joint_names": list(a.joint_names), "points": pts},
                    "multi_dof_trajectory": {"header": {"stamp": {"sec": 0, "nanosec": 0},
                                                        "frame_id": ""},
                                             "joint_names": [], "points": []},
                    "path_tolerance": [], "goal_tolerance": [], "component_path_tolerance": [],
                    "component_goal_tolerance": [],
                    "goal_time_tolerance": _dur_dict(goal_time_tolerance_s),
                },
            })
        doc = {
            "format": "tspbot-follow-joint-trajectory",
            "format_version": 1,
            "arm": a.tr.arm,
            "action": a.topic.rsplit("/", 1)[0] + "/follow_joint_trajectory",
            "action_type": "control_msgs/action/FollowJointTrajectory",
            "dt": stream_dt(a.tr, dt),
            "goals": goals,
        }
        out.append(fsutil.write_json(Path(out_dir) / f"{stem}.json", doc, indent=None))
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
