"""Reachability of the canvas plane (and of a box above it) with the pen perpendicular to the canvas."""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from tspbot.cell._geom import rot_x
from tspbot.cell.cell import Cell
from tspbot.errors import ParameterError
from tspbot.geometry import inv_pose, rot_z

__all__ = [
    "ReachMap",
    "ReachMap3D",
    "Rect",
    "canvas_poses",
    "get_robot",
    "reach_radius",
    "reachability_map",
    "reachability_map_3d",
    "reachable_by_ik",
    "reachable_poses",
]

# Tool frame at a canvas point: tool x = canvas x, tool z = -normal (into the surface), tool y = -canvas y.
_PEN_DOWN = rot_x(np.pi)


@dataclass(frozen=True)
class Rect:
    """Axis-aligned rectangle on the canvas plane, in mm (canvas coordinates, y down)."""

    x: float
    y: float
    w: float
    h: float

    @property
    def area_mm2(self) -> float:
        return self.w * self.h

    @property
    def x1(self) -> float:
        return self.x + self.w

    @property
    def y1(self) -> float:
        return self.y + self.h

    def contains(self, pts_mm: np.ndarray, *, tol: float = 1e-9) -> np.ndarray:
        """Whether points (N, 2) mm lie in the closed rectangle (within ``tol`` mm)."""
        p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2)
        return ((p[:, 0] >= self.x - tol) & (p[:, 0] <= self.x1 + tol)
                & (p[:, 1] >= self.y - tol) & (p[:, 1] <= self.y1 + tol))

    def as_list(self) -> list[float]:
        return [float(self.x), float(self.y), float(self.w), float(self.h)]


@lru_cache(maxsize=16)
def get_robot(model: str, tcp_m: float) -> Any:
    """The :mod:`tspbot.robot` model ``model`` with pen length ``tcp_m`` (m), cached."""
    from tspbot import robot as _robot

    return _robot.load(model, tcp=float(tcp_m))


def canvas_poses(canvas_in_base: np.ndarray, pts_mm: np.ndarray, *, height_m: float = 0.0) -> np.ndarray:
    """Pen-tip poses over canvas points, pen perpendicular to the plane and pointing into it.

    Parameters
    ----------
    canvas_in_base : ndarray, shape (4, 4)
        Canvas frame in the arm's base frame (m).
    pts_mm : ndarray, shape (N, 2)
        Canvas points (mm).
    height_m : float
        Offset along the canvas normal (m): 0 is contact, > 0 is the pen lifted off the surface.

    Returns
    -------
    ndarray, shape (N, 4, 4)
        Poses in the arm's base frame (m); tool z = -canvas normal, tool x = canvas x.
    """
    p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2)
    a = np.asarray(canvas_in_base, dtype=np.float64)
    local = np.column_stack([p * 1e-3, np.full(len(p), float(height_m))])
    out = np.zeros((len(p), 4, 4))
    out[:, :3, :3] = a[:3, :3] @ _PEN_DOWN
    out[:, :3, 3] = local @ a[:3, :3].T + a[:3, 3]
    out[:, 3, 3] = 1.0
    return out


def reachable_by_ik(robot: Any, poses: np.ndarray, *, free_yaw: bool = True, n_yaw: int = 12) -> np.ndarray:
    """Reachability by calling ``robot.ik`` pose by pose (the slow baseline; also the fallback).

    With ``free_yaw`` the model's own free-yaw IK is used when it has one, else ``n_yaw`` rotations of
    the pen about its axis are tried.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    own = free_yaw and "free_yaw" in inspect.signature(robot.ik).parameters
    yaws = [np.eye(4)] if own or not free_yaw else [rot_z(2 * np.pi * k / n_yaw) for k in range(n_yaw)]
    out = np.zeros(len(poses), bool)
    for i, p in enumerate(poses):
        for r in yaws:
            sols = robot.ik(p @ r, free_yaw=True) if own else robot.ik(p @ r)
            if len(sols):
                out[i] = True
                break
    return out


def reachable_poses(robot: Any, poses: np.ndarray, *, free_yaw: bool = True,
                    options: Mapping[str, Any] | None = None) -> np.ndarray:
    """Whether each pose (N, 4, 4) (arm base frame, m) is reachable; uses ``robot.reachable`` if present.

    ``options`` (limit and singularity margins, ...) are passed through to the robot model.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    if len(poses) == 0:
        return np.zeros(0, bool)
    if hasattr(robot, "reachable"):
        return np.asarray(robot.reachable(poses, free_yaw=free_yaw, **dict(options or {})), bool)
    return reachable_by_ik(robot, poses, free_yaw=free_yaw)


@lru_cache(maxsize=16)
def _reach_radius_cached(model: str, tcp_m: float) -> float:
    rob = get_robot(model, tcp_m)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(rob.lower, float), np.asarray(rob.upper, float)
    q = lo + (hi - lo) * rng.random((4096, len(lo)))
    d = np.linalg.norm(np.asarray(rob.fk(q))[:, :3, 3], axis=1)
    return float(d.max() * 1.05 + 0.02)


def reach_radius(model: str, tcp_m: float) -> float:
    """Upper bound (m) on the pen-tip distance from the base origin, estimated from FK samples."""
    return _reach_radius_cached(model, float(tcp_m))


@dataclass
class ReachMap:
    """Reachability over a grid of square cells on the canvas plane.

    Cell ``(i, j)`` covers canvas x in ``[x0 + j r, x0 + (j + 1) r)`` and y in ``[y0 + i r, y0 + (i + 1) r)``
    (mm, ``(x0, y0) = origin_mm``, ``r = resolution_mm``); it is reachable when the pen-tip pose at its
    centre, pen perpendicular to the canvas with free yaw, has an IK solution within the margins.

    Attributes
    ----------
    masks : dict of str to ndarray of bool, shape (rows, cols)
        Per arm.
    origin_mm : tuple of float
        Canvas coordinates of the top-left corner of cell (0, 0).
    resolution_mm : float
    seconds : float
        Time taken to compute it.
    stats : dict
    """

    masks: dict[str, np.ndarray]
    origin_mm: tuple[float, float]
    resolution_mm: float
    seconds: float = 0.0
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def arms(self) -> list[str]:
        return list(self.masks)

    @property
    def shape(self) -> tuple[int, int]:
        return next(iter(self.masks.values())).shape  # type: ignore[return-value]

    @property
    def mask(self) -> np.ndarray:
        """Cells every arm reaches (the intersection; one arm: its mask)."""
        return np.logical_and.reduce(list(self.masks.values()))

    @property
    def union(self) -> np.ndarray:
        """Cells at least one arm reaches."""
        return np.logical_or.reduce(list(self.masks.values()))

    def area_m2(self, mask: np.ndarray | None = None) -> float:
        """Reachable area (m²) of ``mask`` (default: the intersection)."""
        m = self.mask if mask is None else mask
        return float(m.sum()) * (self.resolution_mm * 1e-3) ** 2

    def centres_mm(self) -> np.ndarray:
        """Canvas coordinates (mm) of every cell centre, shape (rows, cols, 2)."""
        return _centres(self.origin_mm, self.resolution_mm, *self.shape)

    def cell_rect(self, top: int, left: int, h: int, w: int) -> Rect:
        """The rectangle (mm) covered by ``h`` × ``w`` cells from cell (``top``, ``left``)."""
        r = self.resolution_mm
        return Rect(float(self.origin_mm[0] + left * r), float(self.origin_mm[1] + top * r),
                    float(w * r), float(h * r))

    def lookup(self, pts_mm: np.ndarray, arm: str | None = None) -> np.ndarray:
        """Mask value (bool, (N,)) of the cell holding each point; False outside the grid."""
        m = self.mask if arm is None else self.masks[arm]
        p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2)
        j = np.floor((p[:, 0] - self.origin_mm[0]) / self.resolution_mm).astype(np.int64)
        i = np.floor((p[:, 1] - self.origin_mm[1]) / self.resolution_mm).astype(np.int64)
        ok = (i >= 0) & (i < m.shape[0]) & (j >= 0) & (j < m.shape[1])
        out = np.zeros(len(p), bool)
        out[ok] = m[i[ok], j[ok]]
        return out

    def to_image(self, *, rect: Rect | Sequence[Rect] | None = None, scale: int = 1) -> np.ndarray:
        """RGB image (rows·scale, cols·scale, 3) uint8, row 0 at the canvas top.

        One arm: reachable green, unreachable light grey. Two or more: first arm only green, second
        only blue, several arms red (the paper's Fig. 4 colours); ``rect`` outlines are black.
        """
        if scale < 1:
            raise ParameterError("scale must be a positive integer")
        ms = list(self.masks.values())
        img = np.full((*self.shape, 3), 235, np.uint8)
        count = np.sum(ms, axis=0)
        palette = [(40, 170, 60), (40, 90, 220), (150, 60, 200), (230, 140, 20)]
        for k, m in enumerate(ms):
            img[m & (count == 1)] = palette[k % len(palette)]
        if len(ms) > 1:
            img[count >= 2] = (220, 40, 40)
        if scale > 1:
            img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
        rects = [] if rect is None else [rect] if isinstance(rect, Rect) else list(rect)
        px = self.resolution_mm / scale
        for r in rects:
            j0 = round((r.x - self.origin_mm[0]) / px)
            i0 = round((r.y - self.origin_mm[1]) / px)
            j1 = round((r.x1 - self.origin_mm[0]) / px) - 1
            i1 = round((r.y1 - self.origin_mm[1]) / px) - 1
            H, W = img.shape[:2]
            j0c, j1c, i0c, i1c = max(j0, 0), min(j1, W - 1), max(i0, 0), min(i1, H - 1)
            if j0c > j1c or i0c > i1c:
                continue
            for i in (i0, i1):
                if 0 <= i < H:
                    img[i, j0c:j1c + 1] = 0
            for j in (j0, j1):
                if 0 <= j < W:
                    img[i0c:i1c + 1, j] = 0
        return img


def _centres(origin: tuple[float, float], r: float, rows: int, cols: int) -> np.ndarray:
    xs = origin[0] + (np.arange(cols) + 0.5) * r
    ys = origin[1] + (np.arange(rows) + 0.5) * r
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], axis=-1)


def _grid(lo_x: float, hi_x: float, lo_y: float, hi_y: float, r: float) -> tuple[tuple[float, float], int, int]:
    cols = max(int(np.floor((hi_x - lo_x) / r + 1e-9)), 0)
    rows = max(int(np.floor((hi_y - lo_y) / r + 1e-9)), 0)
    return (lo_x, lo_y), rows, cols


def _arm_list(cell: Cell, robot: str | Sequence[str] | None) -> list[str]:
    if robot is None:
        return [r.name for r in cell.robots]
    names = [robot] if isinstance(robot, str) else list(robot)
    if not names:
        raise ParameterError("name at least one arm (or None for all)")
    for n in names:
        cell.robot(n)  # raises on unknown names
    return names


def _plane_masks(cell: Cell, arms: list[str], centres: np.ndarray, height_m: float,
                 bases: Mapping[str, np.ndarray] | None, options: Mapping[str, Any] | None
                 ) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    masks: dict[str, np.ndarray] = {}
    checked: dict[str, int] = {}
    for name in arms:
        spec = cell.robot(name)
        rob = get_robot(spec.model, spec.tcp_m)
        base = spec.base if bases is None or name not in bases else np.asarray(bases[name])
        a = inv_pose(base) @ cell.canvas.pose
        poses = canvas_poses(a, centres, height_m=height_m)
        # Points beyond the arm's reach never need IK.
        near = np.linalg.norm(poses[:, :3, 3], axis=1) <= reach_radius(spec.model, spec.tcp_m)
        m = np.zeros(len(centres), bool)
        m[near] = reachable_poses(rob, poses[near], free_yaw=True,
                                  options={**cell.reach_options, **dict(options or {})})
        masks[name] = m
        checked[name] = int(near.sum())
    return masks, checked


def reachability_map(cell: Cell, robot: str | Sequence[str] | None = None, *, resolution_m: float = 0.01,
                     plane: bool = True, bounds_mm: Rect | None = None,
                     bases: Mapping[str, np.ndarray] | None = None,
                     robot_options: Mapping[str, Any] | None = None,
                     clearance_m: float | None = None) -> ReachMap | ReachMap3D:
    """Reachability map of the canvas plane for one arm, several, or all (``robot=None``).

    A cell counts as reachable when the pen, perpendicular to the canvas, reaches it both at contact
    and lifted to ``clearance_m`` above it, so that every pen-down point can also be approached and
    left at travel height.

    Parameters
    ----------
    cell : Cell
    robot : str or sequence of str, optional
        Arm name(s); all arms by default.
    resolution_m : float
        Grid step (m).
    plane : bool
        True: the canvas plane (:class:`ReachMap`); False: a box of heights above it for display
        (:func:`reachability_map_3d` with its defaults).
    bounds_mm : Rect, optional
        Part of the plane to map (canvas mm); default the canvas surface ``max_size_mm``.
    bases : dict of str to ndarray (4, 4), optional
        Base poses (world) that replace the cell's, per arm (used for mobile bases).
    robot_options : dict, optional
        Passed to the robot model's ``reachable`` (joint-limit and singularity margins), over the
        cell's own ``reach_options``.
    clearance_m : float, optional
        Height above the plane that must be reachable too (default the cell's travel height;
        0 checks contact only).

    Returns
    -------
    ReachMap
    """
    if not plane:
        return reachability_map_3d(cell, robot, resolution_m=max(resolution_m, 0.02),
                                   robot_options=robot_options)
    if not np.isfinite(resolution_m) or resolution_m <= 0:
        raise ParameterError(f"resolution_m must be a positive number of metres, got {resolution_m!r}")
    arms = _arm_list(cell, robot)
    r_mm = resolution_m * 1e3
    b = bounds_mm or Rect(0.0, 0.0, cell.canvas.max_w_mm, cell.canvas.max_h_mm)
    origin, rows, cols = _grid(b.x, b.x1, b.y, b.y1, r_mm)
    if rows * cols > 4_000_000:
        raise ParameterError(f"a {rows} x {cols} reachability grid is too fine; raise resolution_m")
    t0 = time.perf_counter()
    rm = ReachMap({}, origin, r_mm)
    centres = _centres(origin, r_mm, rows, cols).reshape(-1, 2)
    flat, checked = _plane_masks(cell, arms, centres, 0.0, bases, robot_options)
    lift = float(cell.travel_mm) * 1e-3 if clearance_m is None else float(clearance_m)
    if lift > 0:
        up, checked_up = _plane_masks(cell, arms, centres, lift, bases, robot_options)
        flat = {k: v & up[k] for k, v in flat.items()}
        checked = {k: checked[k] + checked_up[k] for k in checked}
    rm.masks = {k: v.reshape(rows, cols) for k, v in flat.items()}
    rm.seconds = time.perf_counter() - t0
    rm.stats = {"cells": rows * cols, "ik_checked": checked,
                "reachable_cells": {k: int(v.sum()) for k, v in flat.items()}}
    return rm


@dataclass
class ReachMap3D:
    """Reachability at grid points in a box above the canvas plane (for display).

    Attributes
    ----------
    points : ndarray, shape (levels, rows, cols, 3)
        World positions (m).
    heights_m : ndarray, shape (levels,)
        Offsets of the levels along the canvas normal (m).
    reachable : dict of str to ndarray of bool, shape (levels, rows, cols)
        Per arm; pen perpendicular to the canvas plane, free yaw.
    """

    points: np.ndarray
    heights_m: np.ndarray
    reachable: dict[str, np.ndarray]
    seconds: float = 0.0

    def both(self) -> np.ndarray:
        """Points every arm reaches, shape (levels, rows, cols)."""
        return np.logical_and.reduce(list(self.reachable.values()))


def reachability_map_3d(cell: Cell, robot: str | Sequence[str] | None = None, *,
                        resolution_m: float = 0.05, heights_m: Sequence[float] = (0.0, 0.1, 0.2, 0.3),
                        robot_options: Mapping[str, Any] | None = None) -> ReachMap3D:
    """Reachability in a box: the plane grid over each arm's reach, repeated at ``heights_m``.

    The box spans, on the canvas plane, the projection of every arm's reach sphere; the levels are
    offsets along the canvas normal (m). Orientation as on the canvas (pen along -normal, free yaw).
    """
    if not np.isfinite(resolution_m) or resolution_m <= 0:
        raise ParameterError(f"resolution_m must be a positive number of metres, got {resolution_m!r}")
    arms = _arm_list(cell, robot)
    inv_c = inv_pose(cell.canvas.pose)
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for name in arms:
        spec = cell.robot(name)
        c = (inv_c @ spec.base)[:2, 3] * 1e3
        rad = reach_radius(spec.model, spec.tcp_m) * 1e3
        lo, hi = np.minimum(lo, c - rad), np.maximum(hi, c + rad)
    r_mm = resolution_m * 1e3
    origin, rows, cols = _grid(lo[0], hi[0], lo[1], hi[1], r_mm)
    t0 = time.perf_counter()
    centres = _centres(origin, r_mm, rows, cols).reshape(-1, 2)
    hs = np.asarray(heights_m, dtype=np.float64)
    reach = {n: np.zeros((len(hs), rows, cols), bool) for n in arms}
    pts = np.zeros((len(hs), rows, cols, 3))
    for k, h in enumerate(hs):
        masks, _ = _plane_masks(cell, arms, centres, float(h), None, robot_options)
        for n in arms:
            reach[n][k] = masks[n].reshape(rows, cols)
        w = cell.canvas.to_world(centres) + h * cell.canvas.normal
        pts[k] = w.reshape(rows, cols, 3)
    return ReachMap3D(pts, hs, reach, time.perf_counter() - t0)
