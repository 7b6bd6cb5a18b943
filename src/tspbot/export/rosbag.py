"""Joint trajectories as a ROS 2 bag of ``trajectory_msgs/msg/JointTrajectory``, written without ROS.

One topic per arm (``/<arm>/joint_trajectory``); each message holds up to ``max_points`` consecutive
points with positions (rad), velocities (rad/s: the plan's ``qd``, else central differences) and ``time_from_start`` measured
from the start of the plan, so that a controller (e.g. ``joint_trajectory_controller``) can execute the
messages one after the other. Written with the ``rosbags`` library (ROS 2 Humble message definitions,
sqlite3 storage) and read back by :func:`read_rosbag`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError
from tspbot.export import _plan
from tspbot.export._traj import track

__all__ = ["MSGTYPE", "read_rosbag", "topic_name", "write_rosbag"]

MSGTYPE = "trajectory_msgs/msg/JointTrajectory"


def topic_name(arm: str) -> str:
    """The bag topic of an arm: ``/<arm>/joint_trajectory``."""
    import re

    return f"/{re.sub(r'[^A-Za-z0-9_]', '_', arm) or 'arm'}/joint_trajectory"


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _stamp(ts: Any, seconds: float, kind: str) -> Any:
    sec = int(np.floor(seconds))
    nsec = int(round((seconds - sec) * 1e9))  # noqa: RUF046 - numpy floats round to floats
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return ts.types[kind](sec=sec, nanosec=nsec)


def write_rosbag(
    plan: Any,
    path: str | Path,
    *,
    max_points: int = 5000,
    frame_id: str = "base_link",
    start_time_s: float = 0.0,
) -> Path:
    """Write the plan's joint trajectories into the ROS 2 bag directory ``path`` (atomically).

    Parameters
    ----------
    plan : MotionPlan or ArmTrajectory or sequence of them
        Per arm ``t (T,)`` s, ``q (T, dof)`` rad and joint names.
    path : path
        Bag directory to create (replaced if it exists).
    max_points : int
        Points per message.
    frame_id : str
        ``header.frame_id`` of the messages.
    start_time_s : float
        Bag time of the first message (ns timestamps are ``start_time_s`` + the chunk's start time).

    Returns
    -------
    Path
        The bag directory.
    """
    from rosbags.rosbag2 import Writer

    if not isinstance(max_points, int) or max_points < 1:
        raise ParameterError(f"max_points must be a positive integer, got {max_points!r}")
    ts = _typestore()
    Header = ts.types["std_msgs/msg/Header"]
    Traj = ts.types[MSGTYPE]
    Point = ts.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    tracks = [track(tr) for tr in _plan.arm_trajectories(plan)]
    if not tracks:
        raise ParameterError("the plan has no arm trajectories to write")
    topics = [topic_name(tr.arm) for tr in tracks]
    if len(set(topics)) != len(topics):
        raise ParameterError(f"arm names give duplicate topics: {topics}")
    t_ref = min(float(tr.t[0]) for tr in tracks if len(tr.t))
    for tr in tracks:
        if len(tr.t) and float(tr.t[-1]) - t_ref > 2**31 - 1:
            raise InputError(
                f"arm {tr.arm}: trajectory time {tr.t[-1]:.3g} s is beyond what a ROS "
                "Duration holds; the motion plan's timing is broken"
            )
    empty = np.empty(0, dtype=np.float64)
    with fsutil.atomic_dir(path) as tmp:
        tmp.rmdir()  # the writer creates the directory itself
        with Writer(tmp, version=8) as writer:
            for tr, topic in zip(tracks, topics):
                conn = writer.add_connection(topic, MSGTYPE, typestore=ts)
                t = tr.t - t_ref
                if tr.qd is not None:
                    vel = tr.qd
                elif len(t) > 1:
                    vel = np.gradient(tr.q, t, axis=0)
                else:
                    vel = np.zeros_like(tr.q)
                for c0 in range(0, len(t), max_points):
                    sl = slice(c0, c0 + max_points)
                    t0 = float(t[c0])
                    pts = [
                        Point(
                            positions=np.ascontiguousarray(q),
                            velocities=np.ascontiguousarray(v),
                            accelerations=empty,
                            effort=empty,
                            time_from_start=_stamp(ts, ti, "builtin_interfaces/msg/Duration"),
                        )
                        for q, v, ti in zip(tr.q[sl], vel[sl], t[sl])
                    ]
                    stamp_s = start_time_s + t0
                    msg = Traj(
                        header=Header(
                            stamp=_stamp(ts, stamp_s, "builtin_interfaces/msg/Time"),
                            frame_id=frame_id,
                        ),
                        joint_names=list(tr.joint_names),
                        points=pts,
                    )
                    writer.write(
                        conn,
                        int(round(stamp_s * 1e9)),  # noqa: RUF046
                        ts.serialize_cdr(msg, MSGTYPE),
                    )
    return Path(path)


def read_rosbag(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read the trajectories of a bag written by :func:`write_rosbag` (or any JointTrajectory bag).

    Returns
    -------
    dict
        Per topic: ``joint_names``, ``t (T,)`` s (``time_from_start``), ``positions (T, dof)`` rad,
        ``velocities (T, dof)`` rad/s (empty columns if absent), ``messages`` (count).
    """
    from rosbags.rosbag2 import Reader

    ts = _typestore()
    p = Path(path)
    if not (p / "metadata.yaml").is_file():
        raise InputError(f"{p} is not a ROS 2 bag directory (no metadata.yaml)")
    out: dict[str, dict[str, Any]] = {}
    with Reader(p) as reader:
        conns = [c for c in reader.connections if c.msgtype == MSGTYPE]
        acc: dict[str, dict[str, list[Any]]] = {}
        for conn, _stamp_ns, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            a = acc.setdefault(
                conn.topic, {"names": list(msg.joint_names), "t": [], "q": [], "v": [], "n": []}
            )
            for pt in msg.points:
                a["t"].append(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
                a["q"].append(np.asarray(pt.positions, dtype=np.float64))
                a["v"].append(np.asarray(pt.velocities, dtype=np.float64))
            a["n"].append(1)
    for topic, a in acc.items():
        out[topic] = {
            "joint_names": a["names"],
            "t": np.asarray(a["t"]),
            "positions": np.vstack(a["q"]) if a["q"] else np.empty((0, len(a["names"]))),
            "velocities": np.vstack(a["v"]) if a["v"] else np.empty((0, len(a["names"]))),
            "messages": len(a["n"]),
        }
    return out
