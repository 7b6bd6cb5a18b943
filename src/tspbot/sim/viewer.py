"""The data of the 3D cell viewer (``animation.html``): the cell as solids and the plan's motion.

:func:`viewer_data` gathers, in metres in the world frame:

- per arm the kinematic chain (``pre`` (dof, 4, 4), joint ``axes`` (dof, 3), flange ``tip`` (4, 4): the
  URDF chain of :func:`tspbot.collision.check.chain_arrays`), the collision capsules of its links, gripper
  and pen (:func:`tspbot.collision.collision_model`), its joint angles on a uniform time grid (keyframes
  the page interpolates linearly), its base pose per keyframe (mobile arms), its stages (plan segments)
  and when it holds which pen;
- the fixed boxes of the cell (table, wall, floor, dock holders and the pens standing in them) and the
  mobile base's body that rides with its arm;
- solids that are only shown (:func:`cell_solids`): a table's legs down to the floor, the mobile base
  as a chassis on four wheels; each lies inside a collision box or below the table, none is checked;
- the canvas plane and the placed canvas rectangle (mm on the plane), the pens (colour, width), and
  the ink: the pen-tip path wherever the pen touches the canvas, decimated to a budget of points, each
  with the time it is drawn.

Large arrays are packed as little-endian typed arrays in base64 (``{"b64", "dtype", "shape"}``), joint
angles as int16 of :data:`Q_STEP` rad where they fit. The page itself (three.js, inlined) is built by
:func:`tspbot.sim.animate.animation_html`.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

from tspbot.drawing import Drawing
from tspbot.errors import ParameterError
from tspbot.export import _plan

__all__ = ["ARM_COLOURS", "KINDS", "Q_STEP", "TABLE_HEIGHT_M", "cell_solids", "decimate",
           "floor_level", "rebreak", "viewer_data"]

#: Colours of the arms (links), in cell order.
ARM_COLOURS = ("#4a78b5", "#c2692a", "#5a9a4a", "#8a5ab0")
#: Stage names of the timeline and the plan segment kinds each covers.
KINDS = {
    "draw": ("draw",),
    "travel": ("travel", "approach", "lift", "park"),
    "tool change": ("toolchange",),
    "wait": ("wait", "pause"),
    "base move": ("base_move",),
}
#: Joint angle quantum of the int16 keyframes (rad): +-6.55 rad fit.
Q_STEP = 2e-4
_KIND_CODE = {k: i for i, (_, kinds) in enumerate(KINDS.items()) for k in kinds}
#: Height of a table top above the floor where the cell has no floor box (m): a common work table.
TABLE_HEIGHT_M = 0.75


def _pack(a: np.ndarray, dtype: str) -> dict[str, Any]:
    """A typed array for the page: ``dtype`` one of u1, i1, u2, i2, f4 (little-endian)."""
    arr = np.ascontiguousarray(np.asarray(a).astype("<" + dtype))
    return {
        "b64": base64.b64encode(arr.tobytes()).decode("ascii"),
        "dtype": dtype,
        "shape": list(arr.shape),
    }


def _rows(m: np.ndarray) -> list[float]:
    """A (4, 4) transform row-major, rounded to 0.01 mm / 1e-7."""
    return [round(float(v), 7) for v in np.asarray(m, float).reshape(16)]


def _interp_rows(t: np.ndarray, y: np.ndarray, tf: np.ndarray) -> np.ndarray:
    """Linear interpolation of the rows of ``y (T, ...)`` at ``tf``; held before/after the ends."""
    if len(t) == 1:
        return np.repeat(y[:1], len(tf), axis=0)
    tf = np.clip(tf, t[0], t[-1])
    idx = np.clip(np.searchsorted(t, tf, side="right") - 1, 0, len(t) - 2)
    dt = t[idx + 1] - t[idx]
    w = np.where(dt > 0, (tf - t[idx]) / np.where(dt > 0, dt, 1.0), 0.0)
    w = np.clip(w, 0.0, 1.0).reshape((-1,) + (1,) * (y.ndim - 1))
    return y[idx] * (1 - w) + y[idx + 1] * w


def decimate(p: np.ndarray, brk: np.ndarray, budget: int) -> np.ndarray:
    """Indices of points to keep (run starts and ends always) so that about ``budget`` remain."""
    n = len(p)
    if n <= budget:
        return np.arange(n)
    step = np.hypot(*np.diff(p, axis=0).T) if n > 1 else np.zeros(0)
    step = np.concatenate([[0.0], np.where(brk[1:], 0.0, step)])
    s = np.cumsum(step)
    total = s[-1]
    gap = total / max(budget - 2 * int(brk.sum()), 1) if total > 0 else np.inf
    bucket = np.floor(s / gap) if np.isfinite(gap) else np.zeros(n)
    ends = np.zeros(n, dtype=bool)
    ends[:-1] = brk[1:]
    ends[-1] = True
    keep = brk | ends
    keep[1:] |= bucket[1:] != bucket[:-1]
    return np.flatnonzero(keep)


def rebreak(brk: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Break flags after keeping ``keep``: a kept point starts a run if any dropped point before it did."""
    run_id = np.cumsum(brk)
    r = run_id[keep]
    out = np.ones(len(keep), dtype=bool)
    out[1:] = r[1:] != r[:-1]
    return out


def _base_track(traj: Any, cell: Any, tf: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per keyframe (region index, base position (3,) m) of a mobile arm; None for a fixed one.

    Like the collision check: the region's pose, its position blended towards the next region's
    during a base move.
    """
    bp = getattr(traj, "base_poses", None)
    segs = getattr(traj, "segments", None) or []
    if bp is None or len(bp) < 2 or not segs:
        return None
    bp = np.asarray(bp, float)
    tt = np.clip(tf, float(traj.t[0]), traj.duration)
    seg_idx = traj._segment_at(tt)
    region = np.array([s.region for s in segs], np.int64)[seg_idx]
    region = np.minimum(region, len(bp) - 1)
    pos = bp[region, :3, 3].copy()
    for k, s in enumerate(segs):
        if s.kind == "base_move" and s.t1 > s.t0:
            later = [x.region for x in segs[k + 1 :] if x.region != s.region]
            if later:
                m = np.flatnonzero(seg_idx == k)
                f = np.clip((tt[m] - s.t0) / (s.t1 - s.t0), 0.0, 1.0)[:, None]
                pos[m] = (1 - f) * bp[region[m], :3, 3] + f * bp[min(later[0], len(bp) - 1), :3, 3]
    return region, pos


def _stages(traj: Any, pen_index: dict[str, int]) -> dict[str, Any]:
    """The arm's timeline: runs of one stage and one pen, as (start s, stage code, pen index)."""
    t0, code, pen = [], [], []
    for s in getattr(traj, "segments", None) or []:
        c = _KIND_CODE.get(s.kind, _KIND_CODE["travel"])
        p = pen_index.get(s.layer, -1) if s.layer is not None else -1
        if code and code[-1] == c and pen[-1] == p:
            continue
        t0.append(float(s.t0))
        code.append(c)
        pen.append(p)
    return {
        "t0": _pack(np.array(t0), "f4"),
        "kind": _pack(np.array(code), "u1"),
        "pen": _pack(np.array(pen), "i1"),
        "end": round(traj.duration, 4),
    }


def _holding(traj: Any, gripper: str, pen_index: dict[str, int]) -> list[list[float]]:
    """The arm's gripper states: ``[t0, t1, pen index, fingers closed, dock index]`` runs.

    The pen index is -2 where no pen is held (-1: one the drawing does not name); the dock is the one
    the pen was taken from (-1: none, a fixed tool).

    Gripper states as the collision check has them: the fingers closed after ``closed``, open after
    ``open`` or ``half``; a pen is held after ``half`` or ``closed``. A fixed tool always holds its pen
    (the one the segments name).
    """
    end = traj.duration
    if gripper == "fixed":
        out = []
        for s in traj.segments:
            p = pen_index.get(s.layer, -1) if s.layer is not None else -1
            if p >= 0 and (not out or out[-1][2] != p):
                if out:
                    out[-1][1] = float(s.t0)
                out.append([float(s.t0), end, p, 1, -1])
        return out or [[0.0, end, -1, 1, -1]]
    docks = getattr(traj, "docks", {}) or {}
    out: list[list[float]] = []
    held: int | None = None
    for ev in sorted(traj.gripper, key=lambda e: e.t):
        closed = 1 if ev.command == "closed" else 0
        has_pen = ev.command in ("half", "closed")
        if out and out[-1][1] == end:
            out[-1][1] = float(ev.t)  # the state until now ends here
        if has_pen:
            p = (
                pen_index.get(ev.pen, -1)
                if ev.pen is not None
                else (held if held is not None else -1)
            )
            held = p
            out.append([float(ev.t), end, p, closed, int(docks.get(ev.pen, -1))])
        else:
            held = None
            out.append([float(ev.t), end, -2, 0, -1])
    return [[round(a, 4), round(b, 4), int(p), int(c), int(d)] for a, b, p, c, d in out]


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = R, t
    return m


def _is_slab(b: Any) -> bool:
    """A horizontal plate (a table top): thin, its z axis up."""
    sx, sy, sz = 2 * np.asarray(b.half, float)
    return bool(b.pose[2, 2] > 0.999 and sz <= 0.12 and sz < 0.25 * min(sx, sy))


def floor_level(boxes: list[Any]) -> float:
    """The floor's height (m): the top of a box named floor, else :data:`TABLE_HEIGHT_M` below the
    highest table top, else the lowest box bottom (0 without boxes)."""
    floors = [b for b in boxes if b.kind == "obstacle" and "floor" in b.name.lower()]
    if floors:
        return max(float(b.pose[2, 3] + b.half[2]) for b in floors)
    tables = [b for b in boxes if b.kind == "obstacle" and _is_slab(b)]
    if tables:
        return max(float(b.pose[2, 3] + b.half[2]) for b in tables) - TABLE_HEIGHT_M
    bottoms = [float(b.pose[2, 3] - abs(b.pose[:3, :3] @ b.half)[2]) for b in boxes
               if b.kind != "mobile_base"]
    return min(bottoms, default=0.0)


def cell_solids(boxes: list[Any]) -> list[dict[str, Any]]:
    """Solids the viewer shows that the collision model does not hold, from its boxes.

    - A table (a horizontal plate standing above the floor, :func:`floor_level`) gets four legs,
      60 mm square, 80 mm in from its corners, from its underside to the floor.
    - A mobile base's body becomes a chassis on four wheels, all inside its collision box: the
      wheels (radius 45 % of the body's half height, at most 90 mm; width at most 70 mm) stand on
      the box's bottom at its corners, rolling along its longer horizontal side; the chassis fills
      the box above the wheels' axles, narrower by the wheels' width, so half of each wheel shows.

    Returns
    -------
    list of dict
        ``{"name", "kind" ("leg", "chassis", "wheel"), "shape" ("box" or "cylinder", axis along
        the local z), "pose" (16 floats, row-major; in the arm's base frame for those with
        ``"arm"``), "size" [sx, sy, sz] m (boxes) or "radius", "length" m (cylinders),
        "color"}``.
    """
    out: list[dict[str, Any]] = []
    floor = floor_level(boxes)
    for b in boxes:
        if b.kind == "obstacle" and _is_slab(b):
            bottom = float(b.pose[2, 3] - b.half[2])
            height = bottom - floor
            if height < 0.05:
                continue
            side = 0.06
            inset = min(0.08, 0.25 * float(min(b.half[:2])))
            k = 0
            for sx in (-1, 1):
                for sy in (-1, 1):
                    k += 1
                    local = np.array([sx * (b.half[0] - inset - side / 2),
                                      sy * (b.half[1] - inset - side / 2), 0.0])
                    c = b.pose[:3, 3] + b.pose[:3, :3] @ local
                    c[2] = floor + height / 2
                    out.append({"name": f"{b.name} leg {k}", "kind": "leg", "shape": "box",
                                "pose": _rows(_pose(b.pose[:3, :3], c)),
                                "size": [side, side, round(height, 5)], "color": "#8d7b62"})
        elif b.kind == "mobile_base":
            hx, hy, hz = (float(v) for v in b.half)
            r = min(0.09, 0.45 * hz, 0.2 * min(hx, hy))
            w = min(0.07, 0.3 * min(hx, hy))
            along_x = hx >= hy  # wheels roll along the longer side; the axle across it
            R_box, c_box = b.pose[:3, :3], b.pose[:3, 3]
            # a cylinder's axis is its local z: turn z onto the axle (the box's y or x axis)
            if along_x:  # local z onto -y: a turn about x
                axle = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)
            else:  # local z onto x: a turn about y
                axle = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)
            names = ("front left", "front right", "rear left", "rear right")
            k = 0
            for s_long in (1, -1):
                for s_side in (1, -1):
                    if along_x:
                        local = [s_long * (hx - r - 0.02), s_side * (hy - w / 2), -hz + r]
                    else:
                        local = [s_side * (hx - w / 2), s_long * (hy - r - 0.02), -hz + r]
                    pose = _pose(R_box @ axle, c_box + R_box @ np.asarray(local))
                    out.append({"name": f"{b.name} wheel {names[k]}", "kind": "wheel",
                                "shape": "cylinder", "pose": _rows(pose),
                                "radius": round(r, 5), "length": round(w, 5), "color": "#202226",
                                "arm": b.arm})
                    k += 1
            # the chassis: inside the box, above the axles, clear of the wheels at its sides
            cx, cy = (hx, hy - w) if along_x else (hx - w, hy)
            out.append({"name": f"{b.name} chassis", "kind": "chassis", "shape": "box",
                        "pose": _rows(_pose(R_box, c_box + R_box @ np.array([0.0, 0.0, r / 2]))),
                        "size": [round(2 * cx, 5), round(2 * cy, 5), round(2 * hz - r, 5)],
                        "color": "#3b3f45", "arm": b.arm})
    return out


def _scene_points(
    arms: list[dict[str, Any]], canvas: np.ndarray, rect: tuple[float, ...], boxes: list[Any]
) -> np.ndarray:
    pts = [a["_reach"] for a in arms]
    x0, y0, w, h = rect
    for x, y in ((x0, y0), (x0 + w, y0), (x0, y0 + h), (x0 + w, y0 + h)):
        pts.append((canvas[:3, 3] + canvas[:3, :2] @ [x * 1e-3, y * 1e-3])[None])
    for b in boxes:
        if b.kind in ("holder", "dock_pen"):
            pts.append(b.pose[:3, 3][None])
        elif b.kind == "obstacle" and 2 * b.half.max() < 3.0:  # a table, not the floor or a wall
            c = b.pose[:3, 3]
            pts.append(np.array([c - b.pose[:3, :3] @ b.half, c + b.pose[:3, :3] @ b.half]))
    return np.vstack(pts)


def viewer_data(
    plan: Any,
    cell: Any,
    drawing: Drawing | None = None,
    *,
    placement: Any = None,
    max_frames: int = 40_000,
    fps: float = 30.0,
    max_trace_points: int = 150_000,
    contact_tol_mm: float = 0.5,
    title: str = "TSP-Bot viewer",
    tips: dict[str, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Everything the viewer page shows, as JSON-ready data (see the module docstring).

    Parameters
    ----------
    plan : MotionPlan
        The motion (``plan.arms``: :class:`~tspbot.motion.ArmTrajectory` per arm).
    cell : Cell
        The cell the plan was made for (robots, tool, docks, obstacles, canvas plane, mobile base).
    drawing : Drawing, optional
        Pens (colour, width) and the canvas size (default: the cell's largest canvas, black ink).
    placement : Placement, optional
        Where the drawing lies on the canvas plane.
    max_frames : int
        Most keyframes per arm; the grid step is ``max(1 / fps, duration / max_frames)`` s.
    fps : float
        Keyframe rate of short plans (Hz).
    max_trace_points : int
        Ink points kept over all arms (the pen path decimated by distance to fit).
    contact_tol_mm : float
        Tip-to-plane distance under which a pen-down sample inks (mm).
    tips : dict of str to ndarray (T, 3), optional
        A replay's pen tips of this plan per arm (:attr:`tspbot.sim.ReplayResult.tips`), used
        instead of running FK again (see :func:`tspbot.sim.tip_in_canvas`).
    """
    from tspbot import robot as robot_mod
    from tspbot.collision import collision_model
    from tspbot.collision.check import capsule_points, chain_arrays
    from tspbot.sim.replay import drawing_extent, drawing_frame, tip_in_canvas

    if max_frames < 2 or max_trace_points < 2 or not fps > 0:
        raise ParameterError("max_frames and max_trace_points must be at least 2, fps positive")
    trajs = list(getattr(plan, "arms", {}).values()) if hasattr(plan, "arms") else []
    if not trajs:
        raise ParameterError("the plan has no arm trajectories to show")
    T = max(tr.duration for tr in trajs)
    dt = max(1.0 / fps, T / (max_frames - 1)) if T > 0 else 1.0
    n = max(int(np.ceil(T / dt)) + 1, 2)
    tf = np.linspace(0.0, max(T, 1e-9), n)

    pens: list[dict[str, Any]] = []
    pen_index: dict[str, int] = {}
    if drawing is not None:
        for layer in drawing.layers:
            pen_index[layer.pen.name] = len(pens)
            pens.append(
                {
                    "name": layer.pen.name,
                    "color": layer.pen.color,
                    "width_mm": float(layer.pen.width_mm),
                }
            )
    for tr in trajs:  # pens the plan names that the drawing does not
        for s in tr.segments:
            if s.layer is not None and s.layer not in pen_index:
                pen_index[s.layer] = len(pens)
                pens.append({"name": str(s.layer), "color": "#333333", "width_mm": 0.5})

    canvas = _plan.canvas_pose(cell)
    # the drawing's rectangle on the canvas (mm); the ink itself is the replayed tip in canvas mm,
    # so it shows the drawing as the pen laid it down (the right way round from the pen's side)
    if drawing is not None:
        left, right, bottom, top = drawing_extent(drawing_frame(placement), drawing.width_mm,
                                                  drawing.height_mm)
        x0, y0 = min(left, right), min(top, bottom)
        w_mm, h_mm = abs(right - left), abs(bottom - top)
    else:
        x0, y0 = 0.0, 0.0
        w_mm, h_mm = float(cell.canvas.max_w_mm), float(cell.canvas.max_h_mm)

    robots = {r.name: robot_mod.load(r.model, tcp=r.tcp_m) for r in cell.robots}
    cmodel = collision_model(cell, robots)
    gripper = cell.tool.gripper

    # ink first: its budget is shared by the arms in proportion to their inked samples
    inks = []
    for tr in trajs:
        p = tip_in_canvas(tr, cell, model=robots[tr.arm], tips=tips)
        ink = (np.asarray(tr.pen) == 1) & (np.abs(p[:, 2]) <= contact_tol_mm)
        inks.append((p, ink))
    total_ink = max(sum(int(k.sum()) for _, k in inks), 1)

    arms_out: list[dict[str, Any]] = []
    for k, (tr, (p, ink)) in enumerate(zip(trajs, inks, strict=True)):
        rob, bodies = robots[tr.arm], cmodel.arms[tr.arm]
        pre, axes, tip = chain_arrays(rob)
        qf = _interp_rows(np.asarray(tr.t, float), np.asarray(tr.q, float), tf)
        if np.abs(qf).max(initial=0.0) < 32000 * Q_STEP:
            q_packed = _pack(np.rint(qf / Q_STEP), "i2")
            q_packed["scale"] = Q_STEP
        else:
            q_packed = _pack(qf, "f4")
            q_packed["scale"] = 1.0
        base0 = np.asarray(tr.base_poses[0] if tr.base_poses is not None else cmodel.bases[tr.arm])
        track = _base_track(tr, cell, tf)
        arm: dict[str, Any] = {
            "name": tr.arm,
            "model": rob.name,
            "color": ARM_COLOURS[k % len(ARM_COLOURS)],
            "joints": list(rob.joint_names),
            "chain": {
                "pre": [_rows(m) for m in pre],
                "axes": np.round(axes, 9).tolist(),
                "tip": _rows(tip),
            },
            "capsules": [
                {
                    "name": c.name,
                    "frame": int(c.frame),
                    "p0": np.round(c.p0, 5).tolist(),
                    "p1": np.round(c.p1, 5).tolist(),
                    "r": round(float(c.radius), 5),
                    "state": c.state,
                    "tool": bool(c.tool),
                }
                for c in bodies.capsules
            ],
            "q": q_packed,
            "base": _rows(base0),
            "stages": _stages(tr, pen_index),
            "holding": _holding(tr, gripper, pen_index),
        }
        if track is not None:
            region, pos = track
            arm["regions"] = [_rows(m) for m in np.asarray(tr.base_poses, float)]
            arm["base_track"] = {"region": _pack(region, "u1"), "xyz": _pack(pos, "f4")}
        # the arm's reach over the plan, for the camera: capsule end points at a few hundred keyframes
        sub = np.unique(np.linspace(0, n - 1, min(n, 300)).astype(int))
        if track is not None:
            bases = np.repeat(base0[None], len(sub), axis=0)
            bases[:, :3, :3] = np.asarray(tr.base_poses, float)[track[0][sub], :3, :3]
            bases[:, :3, 3] = track[1][sub]
        else:
            bases = base0[None]
        cp = capsule_points(
            rob, bodies, qf[sub], bases, np.arange(len(sub)) if track is not None else None
        )
        reach_pts = [cp.reshape(-1, 3)]
        for b in cmodel.boxes:  # the mobile base's body rides with the arm
            if b.kind == "mobile_base" and b.arm == tr.arm:
                corners = np.array(
                    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
                )
                local = b.pose[:3, 3] + (corners * b.half) @ b.pose[:3, :3].T
                reach_pts.append(
                    (np.append(local, np.ones((8, 1)), axis=1) @ np.swapaxes(bases, 1, 2))[
                        ..., :3
                    ].reshape(-1, 3)
                )
        arm["_reach"] = np.vstack(reach_pts)
        # ink of this arm: pen-down samples on the canvas, decimated, with the time each is drawn
        budget = max(2, int(max_trace_points * ink.sum() / total_ink))
        idx = np.flatnonzero(ink)
        # the pen of each sample: that of its segment (neighbouring segments share their end sample)
        pen_of = np.full(len(tr.t), -1, np.int64)
        for seg in tr.segments:
            if seg.layer is not None:
                pen_of[seg.i0 : seg.i1 + 1] = pen_index[seg.layer]
        colour = pen_of[idx]
        if (colour < 0).any():  # ink outside any pen's segments: an unnamed pen
            pen_index.setdefault("?", len(pens))
            if len(pens) < len(pen_index):
                pens.append({"name": "?", "color": "#000000", "width_mm": 0.3})
            colour[colour < 0] = pen_index["?"]
        brk = np.ones(len(idx), dtype=bool)
        brk[1:] = (np.diff(idx) != 1) | (colour[1:] != colour[:-1])
        keep = decimate(p[idx, :2], brk, budget)
        idx, colour, brk = idx[keep], colour[keep], rebreak(brk, keep)
        xy = p[idx, :2]
        lo = np.floor(xy.min(axis=0)) if len(xy) else np.zeros(2)
        if len(xy) and (xy.max(axis=0) - lo).max() * 10 < 65000:
            xy_packed = _pack(np.rint((xy - lo) * 10), "u2")
            xy_packed.update(scale=0.1, offset=lo.tolist())
        else:
            xy_packed = _pack(xy, "f4")
            xy_packed.update(scale=1.0, offset=[0.0, 0.0])
        arm["ink"] = {
            "xy": xy_packed,
            "t": _pack(np.asarray(tr.t, float)[idx], "f4"),
            "flags": _pack(colour.clip(0, 127) | (brk.astype(np.int64) << 7), "u1"),
        }
        arms_out.append(arm)

    # dock k shows the pen its arm picks there (the plan's dock map), else the pen of its slot
    dock_pen: dict[int, int] = {}
    for tr in trajs:
        for pen, d in (getattr(tr, "docks", {}) or {}).items():
            if pen in pen_index:
                dock_pen[int(d)] = pen_index[pen]
    for i, d in enumerate(cell.docks):
        if i not in dock_pen:
            if isinstance(d.pen, str) and d.pen in pen_index:
                dock_pen[i] = pen_index[d.pen]
            elif (
                not isinstance(d.pen, str)
                and drawing is not None
                and 0 <= int(d.pen) < len(drawing.layers)
            ):
                dock_pen[i] = int(d.pen)
    boxes = []
    for b in cmodel.boxes:
        e = {
            "name": b.name,
            "kind": b.kind,
            "pose": _rows(b.pose),
            "size": np.round(2 * b.half, 5).tolist(),
        }
        if b.dock >= 0:
            e["dock"] = int(b.dock)
            e["pen"] = dock_pen.get(int(b.dock), -1)
        if b.arm is not None:
            e["arm"] = b.arm
        boxes.append(e)

    pts = _scene_points(arms_out, canvas, (x0, y0, w_mm, h_mm), cmodel.boxes)
    for a in arms_out:
        del a["_reach"]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    floor_z = min(
        [float(lo[2]), floor_level(cmodel.boxes)]
        + [float(b.pose[2, 3] - b.half[2]) for b in cmodel.boxes if b.kind == "obstacle"]
    )
    return {
        "title": title,
        "duration": round(float(T), 4),
        "dt": float(dt),
        "frames": int(n),
        "kinds": list(KINDS),
        "pens": pens,
        "arms": arms_out,
        "boxes": boxes,
        "solids": cell_solids(cmodel.boxes),
        "canvas": {
            "pose": _rows(canvas),
            "x0": float(x0),
            "y0": float(y0),
            "w": float(w_mm),
            "h": float(h_mm),
            "max_w": float(cell.canvas.max_w_mm),
            "max_h": float(cell.canvas.max_h_mm),
        },
        "scene": {
            "lo": np.round(lo, 4).tolist(),
            "hi": np.round(hi, 4).tolist(),
            "floor_z": round(floor_z, 4),
        },
        "cell": cell.name,
    }
