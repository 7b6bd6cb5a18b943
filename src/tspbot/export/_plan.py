"""Small adapters from motion plans and cells to what replay and the exporters need.

They read the planner's own types: :class:`~tspbot.motion.MotionPlan` (``arms``),
:class:`~tspbot.motion.ArmTrajectory` (``arm``, ``model``, ``joint_names``, ``t``, ``q``, ``pen``,
``segments`` of :class:`~tspbot.motion.Segment`, ``gripper``, ``events``, ``base_poses``,
``base_pose_index``) and the cell's ``robot(arm).base`` and ``canvas.pose``. Nothing else is
accepted: a field of another name is an error, not a synonym.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tspbot.errors import InputError
from tspbot.motion.trajectory import ArmTrajectory, Event, GripperEvent, MotionPlan, Segment


def arm_trajectories(plan: Any) -> list[ArmTrajectory]:
    """The per-arm trajectories of a :class:`MotionPlan`, of one :class:`ArmTrajectory`, or of a
    sequence of them."""
    if isinstance(plan, MotionPlan):
        return list(plan.arms.values())
    if isinstance(plan, ArmTrajectory):
        return [plan]
    if isinstance(plan, Sequence) and all(isinstance(p, ArmTrajectory) for p in plan):
        return list(plan)
    raise InputError(
        f"{type(plan).__name__} is not a motion plan: expected a tspbot.motion.MotionPlan, an "
        "ArmTrajectory or a list of them"
    )


def trajectory_arrays(traj: ArmTrajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t (T,) s, q (T, dof) rad, pen (T,) int8)`` of one arm trajectory, checked."""
    t = np.asarray(traj.t, dtype=np.float64).reshape(-1)
    q = np.asarray(traj.q, dtype=np.float64)
    if q.ndim != 2 or len(q) != len(t):
        raise InputError(
            f"trajectory of arm {traj.arm!r}: q has shape {q.shape}, expected ({len(t)}, dof)"
        )
    pen = np.asarray(traj.pen).astype(np.int8).reshape(-1)
    if len(pen) != len(t):
        raise InputError(
            f"trajectory of arm {traj.arm!r}: pen has {len(pen)} samples, t has {len(t)}"
        )
    if len(t) > 1 and np.any(np.diff(t) < 0):
        raise InputError(f"trajectory of arm {traj.arm!r}: time goes backwards")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise InputError(f"trajectory of arm {traj.arm!r} holds NaN or inf")
    return t, q, pen


def joint_names(traj: ArmTrajectory, dof: int) -> list[str]:
    """The joint names of a trajectory, checked against its ``dof`` joints."""
    names = [str(n) for n in traj.joint_names]
    if len(names) != dof:
        raise InputError(f"trajectory of arm {traj.arm!r}: {len(names)} joint names for {dof} joints")
    return names


def arm_model(traj: ArmTrajectory, cell: Any = None) -> Any:
    """The robot model of a trajectory: loaded by its name (with the cell's pen length for the arm),
    or ``traj.model`` itself when that is a model object with ``fk`` (a robot tspbot does not ship)."""
    model = traj.model
    if not isinstance(model, str):
        if not hasattr(model, "fk"):
            raise InputError(f"trajectory of arm {traj.arm!r}: its model {model!r} is neither a "
                             "robot name nor a robot model with fk")
        return model
    from tspbot import robot

    if cell is None:
        return robot.load(model)
    return robot.load(model, tcp=cell.robot(traj.arm).tcp_m)


def base_pose_table(traj: ArmTrajectory, cell: Any, n: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The arm's base poses in the world ``(R, 4, 4)`` (m) and the index of each of the ``n`` samples'
    pose ``(n,)`` (None: one fixed pose for all).

    A trajectory with ``base_poses`` (the regions of a mobile arm) is placed by them through
    ``base_pose_index``; otherwise the cell's fixed base pose is used (the identity without a cell).
    The per-sample (n, 4, 4) array is never built: a mural's would be gigabytes.
    """
    if traj.base_poses is not None:
        a = np.asarray(traj.base_poses, dtype=np.float64)
        idx = np.asarray(traj.base_pose_index, dtype=np.int64).reshape(-1)
        if a.ndim != 3 or a.shape[1:] != (4, 4):
            raise InputError(f"trajectory of arm {traj.arm!r}: base_poses has shape {a.shape}, "
                             "expected (R, 4, 4)")
        if len(idx) != n or (n and (idx.min() < 0 or idx.max() >= len(a))):
            raise InputError(f"trajectory of arm {traj.arm!r}: base_pose_index does not fit its "
                             f"{len(a)} base poses")
        return a, idx
    if cell is None:
        return np.eye(4)[None], None
    return np.asarray(cell.robot(traj.arm).base, dtype=np.float64)[None], None


def canvas_pose(cell: Any) -> np.ndarray:
    """Canvas frame in the world (``cell.canvas.pose``), shape (4, 4) (m)."""
    return np.asarray(cell.canvas.pose, dtype=np.float64)


def segment_span(seg: Segment) -> tuple[int, int]:
    """Sample index range ``[i0, i1)`` of a plan segment (:class:`Segment` holds ``i1`` inclusive:
    neighbouring segments share their boundary sample)."""
    return int(seg.i0), int(seg.i1) + 1


def pen_index(n: int, spans: Any) -> tuple[np.ndarray, list[str]]:
    """Per sample (``n`` of them), an index into the returned pen names (int32, -1 where no span
    covers it), from ``spans``: ``(i0, i1, pen)`` sample ranges ``[i0, i1)`` in order, a later one
    winning where two overlap. Names are numbered as they first appear."""
    idx = np.full(n, -1, np.int32)
    names: list[str] = []
    lut: dict[str, int] = {}
    for i0, i1, pen in spans:
        k = lut.setdefault(pen, len(names))
        if k == len(names):
            names.append(pen)
        idx[max(i0, 0) : min(i1, n)] = k
    return idx, names


def sample_pen_index(traj: ArmTrajectory, n: int) -> tuple[np.ndarray, list[str]]:
    """Per sample of ``traj`` (``n`` of them), the pen its segments work for, as an index into the
    returned names (:func:`pen_index`): a mural's millions of samples as one small array."""
    return pen_index(n, ((*segment_span(seg), seg.layer) for seg in traj.segments
                         if seg.layer is not None))


def gripper_events(traj: ArmTrajectory) -> list[dict[str, Any]]:
    """Timed commands of a trajectory: its gripper events and its other events (pauses, base moves).

    Each is a dict with ``t`` (s, the start for events with a span), ``action`` (the gripper command or
    the event kind), ``source`` (``"gripper"`` or ``"events"``) and the rest of the event's fields, in
    time order.
    """
    out = []
    for e in traj.gripper:
        if not isinstance(e, GripperEvent):
            raise InputError(f"arm {traj.arm}: gripper event {e!r} is not a tspbot.motion.GripperEvent")
        out.append({"t": float(e.t), "action": str(e.command), "command": e.command, "pen": e.pen,
                    "stage": e.stage, "source": "gripper"})
    for e in traj.events:
        if not isinstance(e, Event):
            raise InputError(f"arm {traj.arm}: event {e!r} is not a tspbot.motion.Event")
        out.append({"t": float(e.t0), "action": str(e.kind), "t0": e.t0, "t1": e.t1, "kind": e.kind,
                    "message": e.message, "region": e.region, "source": "events"})
    return sorted(out, key=lambda d: d["t"])


def base_moves(traj: ArmTrajectory) -> list[dict[str, Any]]:
    """Where a mobile arm's base goes: ``{"t": s, "region": int, "pose": (4, 4) list}`` per move,
    the start region at the trajectory's first time, in time order.

    Empty for a fixed arm (no ``base_poses``, or one region and no ``base_move`` events).
    """
    if traj.base_poses is None:
        return []
    poses = np.asarray(traj.base_poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise InputError(f"trajectory base_poses has shape {poses.shape}, expected (R, 4, 4)")
    events = [e for e in gripper_events(traj) if e["action"] == "base_move"]
    if len(poses) < 2 and not events:
        return []
    t = np.asarray(traj.t, dtype=np.float64).reshape(-1)
    r0 = int(np.asarray(traj.base_pose_index).reshape(-1)[0]) if len(t) else 0
    out = [{"t": float(t[0]) if len(t) else 0.0, "region": r0, "pose": poses[r0].tolist()}]
    for e in events:
        r = int(e["region"])
        if not 0 <= r < len(poses):
            raise InputError(f"base move at t = {e['t']:.3f} s goes to region {r}, "
                             f"but the trajectory has {len(poses)} base poses")
        out.append({"t": float(e["t"]), "region": r, "pose": poses[r].tolist()})
    return out
