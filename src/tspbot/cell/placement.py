"""Placement: scale the drawing onto the canvas and turn its strokes into pen-tip poses (SE(3))."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from tspbot.cell.canvas import (
    Region,
    clip_strokes_to_regions,
    count_base_moves,
    drawable_canvas,
    largest_canvas,
    mobile_reach,
    plan_regions,
    with_standoff,
)
from tspbot.cell.cell import Cell, PenDock
from tspbot.cell.reach import ReachMap, Rect, canvas_poses, get_robot, reachable_poses
from tspbot.drawing import Drawing, Pen, Stroke
from tspbot.errors import ParameterError, ReachabilityError
from tspbot.geometry import densify, inv_pose
from tspbot.path.split import pen_run_pieces

__all__ = ["ArmWork", "PenWork", "PlacedStroke", "Placement", "drawing_to_canvas", "place", "sample_stroke"]


@dataclass
class PlacedStroke:
    """One pen-down path for one arm.

    Attributes
    ----------
    poses : ndarray, shape (N, 4, 4)
        Pen-tip poses in the arm's base frame (m) at contact (pen-down); tool z = -canvas normal (into
        the surface), tool x = canvas x (the pen's yaw is free: the planner may rotate about tool z).
    canvas_mm : ndarray, shape (N, 2)
        Canvas-plane points (mm) the poses come from (the drawing mapped onto the canvas by
        :meth:`Placement.to_canvas`).
    region : int
        Index into :attr:`Placement.regions` (which base pose to use; 0 for a static cell).
    layer : int
        Layer index in the drawing.
    stroke : int
        Index of the source stroke in its layer; one stroke may give several pieces (cut at region
        borders or arm hand-overs, consecutive pieces share their end point exactly).
    piece : int
        Piece number within the source stroke.
    run : int
        Pen run of the layer this stroke belongs to (0 without a pen length limit): a pen that runs
        dry after ``max_length_m`` draws one run each (:func:`tspbot.path.split.pen_runs`).
    """

    poses: np.ndarray
    canvas_mm: np.ndarray
    region: int
    layer: int
    stroke: int
    piece: int = 0
    run: int = 0

    def lifted(self, height_mm: float) -> np.ndarray:
        """The poses moved ``height_mm`` off the canvas along its normal (against tool z), (N, 4, 4)."""
        out = self.poses.copy()
        out[:, :3, 3] -= (height_mm * 1e-3) * self.poses[:, :3, 2]
        return out


@dataclass
class PenWork:
    """Everything one arm draws with one pen.

    Attributes
    ----------
    pen : Pen
    layer : int
        Layer index in the drawing.
    dock : PenDock or None
        Where the arm picks this pen (None: no dock, e.g. a fixed tool).
    dock_pose : ndarray (4, 4) or None
        The seated pen-tip pose of that dock in the arm's base frame (m), z up out of the dock; the
        tool pose at the dock has tool z = -dock z. Heights of the pick stages: ``Cell.dock_geometry``.
    strokes : list of PlacedStroke
        In drawing order, grouped by region (all of region 0 first, ...).
    spares : list of (PenDock, ndarray (4, 4))
        The arm's further docks with the same pen (spare pens), with their poses in the arm's base frame.
    max_length_m : float or None
        Metres of line one pen draws before it runs dry (the strokes' ``run`` says where a fresh one
        starts); None: no limit.
    """

    pen: Pen
    layer: int
    dock: PenDock | None
    dock_pose: np.ndarray | None
    strokes: list[PlacedStroke] = field(default_factory=list)
    spares: list[tuple[PenDock, np.ndarray]] = field(default_factory=list)
    max_length_m: float | None = None

    @property
    def n_poses(self) -> int:
        return int(sum(len(s.poses) for s in self.strokes))


@dataclass
class ArmWork:
    """The work of one arm.

    Attributes
    ----------
    name, model : str
    tcp_m : float
        Pen length from the flange (m) the poses assume.
    base : ndarray, shape (4, 4)
        Nominal base pose in the world (m).
    region_bases : list of ndarray (4, 4)
        Base pose in the world for each region (same as ``base`` for a fixed arm).
    canvas_in_base : list of ndarray (4, 4)
        Canvas frame in the arm's base frame for each region (m).
    pens : list of PenWork
    """

    name: str
    model: str
    tcp_m: float
    base: np.ndarray
    region_bases: list[np.ndarray]
    canvas_in_base: list[np.ndarray]
    pens: list[PenWork] = field(default_factory=list)

    @property
    def n_poses(self) -> int:
        return int(sum(p.n_poses for p in self.pens))


@dataclass
class Placement:
    """The drawing placed in the cell: what the motion planner consumes.

    Attributes
    ----------
    cell : str
        Cell name.
    mode : str
        ``"shared"`` (canvas inside every arm's reach) or ``"split"`` (each arm draws what it reaches).
    canvas : Rect
        The rectangle on the canvas plane (mm) the drawing is fitted into (centred, uniform scale).
    scale : float
        Canvas mm per drawing mm; :meth:`to_canvas` maps drawing points to canvas points.
    regions : list of Region
        Sub-canvases with base poses (one region for a static cell), in drawing order.
    arms : list of ArmWork
    lift_mm, travel_mm : float
        Pen-up and travel heights above the canvas (mm); :meth:`PlacedStroke.lifted` gives those poses.
    step_mm : float
        Sampling step of the strokes on the canvas (mm).
    origin_mm : (float, float)
        Smallest-x, smallest-y corner (mm) of the drawing's rectangle on the canvas plane: the canvas
        corner, moved to centre the drawing when its aspect differs from the canvas's. ``None``:
        ``(canvas.x, canvas.y)``.
    drawing_size_mm : (float, float)
        The drawing's own size (mm). ``None``: that of the drawing centred in ``canvas`` at ``scale``.

    mirror : {"x", "y"}
        The canvas axis the drawing is mirrored along (:attr:`tspbot.cell.CanvasPlane.mirror_axis`).

    The canvas frame (:class:`tspbot.cell.CanvasPlane`) is right-handed with its z axis towards the
    pen, so, seen from the pen's side, x to the right means y up. The drawing (x right, y down, as in
    the preview) is therefore mirrored onto the canvas within its rectangle, along one axis:
    canvas point = ``origin_mm`` + scale · (w − x, y) (``mirror="x"``, walls) or
    ``origin_mm`` + scale · (x, h − y) (``mirror="y"``, tables) for a drawing ``w`` × ``h`` mm
    (:meth:`to_canvas`, inverse :meth:`to_drawing`), so that the ink reads like the preview for a
    viewer facing the surface.
    report : dict
        ``cell``, ``mode``, ``canvas_mm`` [x, y, w, h], ``scale``, ``regions`` (list of dicts),
        ``n_regions``, ``base_moves``, ``reachable_area_m2``, ``max_canvas_mm``, ``n_poses``, ``arms``.
    """

    cell: str
    mode: str
    canvas: Rect
    scale: float
    regions: list[Any]
    arms: list[ArmWork]
    lift_mm: float
    travel_mm: float
    step_mm: float
    report: dict[str, Any] = field(default_factory=dict)
    origin_mm: tuple[float, float] | None = None
    drawing_size_mm: tuple[float, float] | None = None
    mirror: str = "x"

    def arm(self, name: str) -> ArmWork:
        for a in self.arms:
            if a.name == name:
                return a
        raise KeyError(name)

    @property
    def drawing_rect(self) -> Rect:
        """The drawing's rectangle on the canvas plane (mm): ``origin_mm``, scale · drawing size."""
        x0, y0 = self._origin()
        w, h = self._drawing_size()
        return Rect(x0, y0, self.scale * w, self.scale * h)

    def to_canvas(self, pts_mm: np.ndarray) -> np.ndarray:
        """Canvas-plane points (mm), shape (N, 2), of drawing points ``pts_mm`` (N, 2) (mirrored
        along :attr:`mirror`, see the class notes)."""
        return drawing_to_canvas(pts_mm, self._origin(), self.scale, self._drawing_size(), self.mirror)

    def to_drawing(self, pts_mm: np.ndarray) -> np.ndarray:
        """Drawing points (mm), shape (N, 2), of canvas-plane points ``pts_mm`` (N, 2): the inverse of
        :meth:`to_canvas`."""
        p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2)
        x0, y0 = self._origin()
        w, h = self._drawing_size()
        u, v = (p[:, 0] - x0) / self.scale, (p[:, 1] - y0) / self.scale
        return np.column_stack([w - u, v] if self.mirror == "x" else [u, h - v])

    def _origin(self) -> tuple[float, float]:
        if self.origin_mm is None:
            return (float(self.canvas.x), float(self.canvas.y))
        return (float(self.origin_mm[0]), float(self.origin_mm[1]))

    def _drawing_size(self) -> tuple[float, float]:
        if self.drawing_size_mm is not None:
            return (float(self.drawing_size_mm[0]), float(self.drawing_size_mm[1]))
        x0, y0 = self._origin()  # centred in the canvas rectangle
        return ((self.canvas.w - 2 * (x0 - self.canvas.x)) / self.scale,
                (self.canvas.h - 2 * (y0 - self.canvas.y)) / self.scale)


def drawing_to_canvas(pts_mm: np.ndarray, origin_mm: Sequence[float], scale: float,
                      size_mm: Sequence[float], mirror: str = "x") -> np.ndarray:
    """Canvas-plane points (mm), shape (N, 2), of drawing points ``pts_mm`` (N, 2) for a drawing of
    ``size_mm`` (w, h) placed at ``origin_mm`` (its rectangle's smallest corner) at ``scale``:
    ``origin + scale · (w − x, y)`` (``mirror="x"``) or ``origin + scale · (x, h − y)``
    (``mirror="y"``). The drawing is mirrored because the canvas frame, seen from the pen's side, has
    y up when x runs right (see :class:`Placement`)."""
    p = np.asarray(pts_mm, dtype=np.float64).reshape(-1, 2)
    if mirror == "x":
        return np.column_stack([origin_mm[0] + scale * (size_mm[0] - p[:, 0]),
                                origin_mm[1] + scale * p[:, 1]])
    if mirror == "y":
        return np.column_stack([origin_mm[0] + scale * p[:, 0],
                                origin_mm[1] + scale * (size_mm[1] - p[:, 1])])
    raise ParameterError(f"mirror must be 'x' or 'y', got {mirror!r}")


#: Largest turn of the pen direction between two poses on a curve (rad).
MAX_TURN_RAD = 0.5


@numba.njit(cache=True, nogil=True)
def _thin(inc: np.ndarray) -> np.ndarray:
    """Indices to keep so that the summed increments ``inc`` (one per fine step) between kept samples
    never exceed 1: greedy, keeping a sample just before the budget would run over."""
    n = len(inc) + 1
    keep = np.zeros(n, np.bool_)
    keep[0] = True
    keep[n - 1] = True
    acc = 0.0
    for i in range(len(inc)):
        if acc + inc[i] > 1.0 and acc > 0.0:
            keep[i] = True
            acc = 0.0
        acc += inc[i]
    return np.flatnonzero(keep)


def _adaptive(fine: np.ndarray, step: float, max_turn: float) -> np.ndarray:
    """Keep samples of a finely sampled curve so that, between kept ones, the arc length stays under
    ``step`` and the direction turns by at most about ``max_turn``: tight curves get closer poses."""
    if len(fine) < 3:
        return fine
    d = np.diff(fine, axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(ang))))
    turn[(ds[1:] < 1e-12) | (ds[:-1] < 1e-12)] = 0.0
    # one measure that grows by 1 per `step` of length or per `max_turn` of turning
    inc = ds / step + np.concatenate([[0.0], turn]) / max_turn
    return fine[_thin(inc)]


def sample_stroke(stroke: Stroke, step_mm: float, *, max_turn_rad: float = MAX_TURN_RAD) -> np.ndarray:
    """Points (K, 2) in drawing mm along what the pen draws, spaced ``step_mm`` or less.

    Bézier chains are sampled by arc length (``tspbot.path.sample_chain``) finely, then thinned so that
    consecutive points are at most ``step_mm`` apart and the pen direction turns at most about
    ``max_turn_rad`` between them (so the robot's joint path is smooth through tight curves); straight
    polylines are subdivided (same path, closing edge included for a closed stroke).
    """
    if stroke.beziers is not None and len(stroke.beziers):
        fine = np.asarray(stroke.polyline(step_mm / 8.0), dtype=np.float64)
        return _adaptive(fine, step_mm, max_turn_rad)
    return densify(np.asarray(stroke.polyline(), dtype=np.float64), step_mm)


def _dock_for(cell: Cell, layer: int, pen: Pen, arm: str | None = None) -> PenDock | None:
    """The dock of a pen (by name, then by layer slot); with ``arm``, only that arm's docks."""
    docks = [d for d in cell.docks if arm is None or d.arm == arm]
    for d in docks:
        if isinstance(d.pen, str) and d.pen == pen.name:
            return d
    for d in docks:
        if isinstance(d.pen, int) and d.pen == layer:
            return d
    return None


def _too_big(cell: Cell, mode: str, best: Rect, aspect_best: Rect | None, what: str) -> ReachabilityError:
    msg = (f"cell {cell.name} cannot reach {what}; it can draw at most {best.w:.0f} x {best.h:.0f} mm "
           f"at ({best.x:.0f}, {best.y:.0f}) mm on its canvas plane (mode {mode})")
    if aspect_best is not None and aspect_best.w > 0:
        msg += (f", or {aspect_best.w:.0f} x {aspect_best.h:.0f} mm at ({aspect_best.x:.0f}, "
                f"{aspect_best.y:.0f}) mm with the drawing's aspect ratio")
    return ReachabilityError(msg)


def _check_place_options(cell: Cell, mode: str, step_mm: float) -> None:
    if mode not in MODES:
        raise ParameterError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "concurrent" and (len(cell.robots) != 2 or cell.is_mobile):
        raise ParameterError(f"mode 'concurrent' needs a cell with two fixed arms; {cell.name} has "
                             f"{len(cell.robots)} arm(s){' on a mobile base' if cell.is_mobile else ''}")
    if not np.isfinite(step_mm) or step_mm <= 0:
        raise ParameterError(f"step_mm must be a positive number of mm, got {step_mm!r}")


def _mobile_canvas(cell: Cell, canvas: Rect | tuple[float, float] | None, dw: float, dh: float,
                   margin: float, resolution_m: float, reach: ReachMap | None,
                   standoffs_m: Sequence[float] | None) -> tuple[Cell, list[Region], Rect, Rect, float]:
    """A mobile cell's canvas: the cell at the chosen wall standoff, its base regions, the canvas
    rectangle, the largest canvas and the reachable area (m²)."""
    if standoffs_m is not None:
        size = (dw, dh) if canvas is None else (canvas.w, canvas.h) if isinstance(canvas, Rect) else canvas
        regs = plan_regions(cell, float(size[0]), float(size[1]), resolution_m=resolution_m,
                            margin_mm=margin, standoffs_m=standoffs_m,
                            at_mm=(canvas.x, canvas.y) if isinstance(canvas, Rect) else None)
        arm0 = next(r for r in cell.robots if r.mobile)
        d = float(np.dot(regs[0].bases[arm0.name][:3, 3] - cell.canvas.pose[:3, 3], cell.canvas.normal))
        cell = with_standoff(cell, d)
        reach = None
    rm = reach if reach is not None else mobile_reach(cell, resolution_m)
    if canvas is None:
        crect = None
        size = (dw, dh)
    elif isinstance(canvas, Rect):
        crect, size = canvas, (canvas.w, canvas.h)
    else:
        crect, size = None, (float(canvas[0]), float(canvas[1]))
    regions = plan_regions(cell, size[0], size[1], at_mm=None if crect is None else (crect.x, crect.y),
                           margin_mm=margin, reach=rm)
    x0 = min(r.rect.x for r in regions)
    y0 = min(r.rect.y for r in regions)
    target = Rect(x0, y0, size[0], size[1])
    best = largest_canvas(rm.mask, margin_mm=margin, resolution_mm=rm.resolution_mm, origin_mm=rm.origin_mm)
    return cell, regions, target, best, rm.area_m2()


def _static_canvas(cell: Cell, canvas: Rect | tuple[float, float] | None, mode: str, aspect: float,
                   margin: float, resolution_m: float, reach: ReachMap | None
                   ) -> tuple[list[Region], Rect, Rect, float]:
    """A fixed cell's canvas: its one region, the canvas rectangle (checked against the reach grid
    before any IK), the largest canvas and the reachable area (m²)."""
    reach_mode = "split" if mode == "concurrent" else mode
    info = drawable_canvas(cell, mode=reach_mode, resolution_m=resolution_m, margin_mm=margin, reach=reach)
    rm = info["reach"]
    m = rm.mask if mode == "shared" else rm.union
    best = info["rect"]
    best_aspect = largest_canvas(m, aspect=aspect, margin_mm=margin, resolution_mm=rm.resolution_mm,
                                 origin_mm=rm.origin_mm)
    if best_aspect.w <= 0:
        raise ReachabilityError(f"cell {cell.name}: no point of its canvas plane is reachable "
                                f"(mode {mode}); check the base and canvas poses")
    if canvas is None:
        target = best_aspect
    elif isinstance(canvas, Rect):
        target = canvas
    else:
        w, h = float(canvas[0]), float(canvas[1])
        if w <= 0 or h <= 0:
            raise ParameterError(f"canvas size must be positive, got {canvas!r}")
        cand = largest_canvas(m, aspect=w / h, margin_mm=margin, resolution_mm=rm.resolution_mm,
                              origin_mm=rm.origin_mm)
        if cand.w + 1e-6 < w:
            raise _too_big(cell, mode, best, cand, f"a {w:.0f} x {h:.0f} mm canvas")
        target = Rect(cand.x + (cand.w - w) / 2, cand.y + (cand.h - h) / 2, w, h)
    if target.w <= 0 or target.h <= 0:
        raise ParameterError(f"canvas size must be positive, got {target.w} x {target.h} mm")
    # Whole-rectangle check on the grid, before any IK on the strokes.
    probe = _rect_probe(target, rm.resolution_mm)
    inside = rm.lookup(probe) if mode == "shared" else _lookup_union(rm, probe)
    if not inside.all():
        raise _too_big(cell, mode, best, best_aspect,
                       f"the {target.w:.0f} x {target.h:.0f} mm canvas at ({target.x:.0f}, {target.y:.0f}) mm")
    regions = [Region(0, 0, 0, target, {r.name: r.base.copy() for r in cell.robots})]
    return regions, target, best, info["reachable_area_m2"]


class _PenWorks:
    """The :class:`PenWork` of each (arm, layer), made on first use with its dock and spare docks (a
    pen whose dock another arm holds is drawn with a duplicate pen, counted in ``stats``)."""

    def __init__(self, cell: Cell, mode: str, works: dict[str, ArmWork], limits: Mapping[str, float],
                 stats: dict[str, Any]) -> None:
        self.cell, self.mode, self.works, self.limits, self.stats = cell, mode, works, limits, stats
        self.pen_of: dict[tuple[str, int], PenWork] = {}

    def get(self, arm: str, li: int, pen: Pen) -> PenWork:
        key = (arm, li)
        if key not in self.pen_of:
            cell, works = self.cell, self.works
            dock = _dock_for(cell, li, pen, arm if self.mode == "concurrent" else None)
            if dock is not None and dock.arm != arm:
                self.stats["pens_duplicated"].append({"pen": pen.name, "arm": arm})
                dock = None
            dpose = None if dock is None else inv_pose(works[arm].base) @ dock.pose
            spares = [] if dock is None else [
                (d, inv_pose(works[arm].base) @ d.pose) for d in cell.docks
                if d is not dock and d.arm == dock.arm and d.pen == dock.pen]
            self.pen_of[key] = PenWork(pen, li, dock, dpose, spares=spares,
                                       max_length_m=self.limits.get(pen.name))
            works[arm].pens.append(self.pen_of[key])
        return self.pen_of[key]


def _layer_items(drawing: Drawing, limits: Mapping[str, float], scale: float) -> list[list[tuple]]:
    """(source stroke, pen run, stroke) per layer: a layer whose pen runs dry is cut into runs first."""
    return [[(si, 0, st) for si, st in enumerate(layer.strokes)] if layer.pen.name not in limits else
            [(si, r, st) for r, run in enumerate(pen_run_pieces(layer.strokes,
                                                                limits[layer.pen.name] * 1e3 / scale))
             for si, _off, st in run]
            for layer in drawing.layers]


def _concurrent_pieces(pts: np.ndarray, split_x: float, sides: list[str], stats: dict[str, Any]
                       ) -> list[tuple[str, np.ndarray]]:
    """A stroke cut on the line between the two arms' sides (each run to its side's arm), and again
    where each side's run crosses the edge of the band along the line, so that a stroke lies either
    near the other arm's side or clear of it."""
    assigned = _split_at_x(pts, split_x, sides)
    stats["handovers"] += len(assigned) - 1
    cut = []
    for arm, run in assigned:
        edge = split_x + (CONCURRENT_NEAR_MM if arm == sides[1] else -CONCURRENT_NEAR_MM)
        cut += [(arm, r) for _side, r in _split_at_x(run, edge, sides)]
    return cut


def _check_poses(works: dict[str, ArmWork], robots: dict[str, Any], cell: Cell, mode: str, best: Rect,
                 target: Rect) -> int:
    """Every pose through the robot's own check (the grid only samples cell centres); strokes in
    region order. Returns the number of poses; raises :class:`ReachabilityError` naming the first
    one out of reach."""
    n_poses = 0
    for w in works.values():
        for pw in w.pens:
            pw.strokes.sort(key=lambda s: s.region)
            for s in pw.strokes:
                ok = reachable_poses(robots[w.name], s.poses, options=cell.reach_options)
                n_poses += len(ok)
                if not ok.all():
                    k = int(np.flatnonzero(~ok)[0])
                    c = s.canvas_mm[k]
                    raise _too_big(cell, mode, best, None,
                                   f"canvas point ({c[0]:.1f}, {c[1]:.1f}) mm with arm {w.name} (pen "
                                   f"{pw.pen.name}) on the {target.w:.0f} x {target.h:.0f} mm canvas at "
                                   f"({target.x:.0f}, {target.y:.0f}) mm; use a smaller canvas or a "
                                   "larger margin_mm")
    return n_poses


def place(drawing: Drawing, cell: Cell, *, canvas: Rect | tuple[float, float] | None = None,
          mode: str = "shared", step_mm: float = 1.0, margin_mm: float | None = None,
          resolution_m: float = 0.01, reach: ReachMap | None = None,
          standoffs_m: Sequence[float] | None = None,
          pen_lengths_m: Mapping[str, float] | None = None) -> Placement:
    """Scale and place a drawing on the cell's canvas and map its strokes to pen-tip poses.

    Parameters
    ----------
    drawing : Drawing
    cell : Cell
    canvas : Rect or (w, h), optional
        Where to draw on the canvas plane (mm). A ``Rect`` fixes position and size, ``(w, h)`` only the
        size (placed inside the largest reachable canvas of that aspect). Default: a static cell draws
        on the largest reachable canvas of the drawing's aspect ratio; a mobile cell at the drawing's
        own size (split into regions).
        The drawing is scaled uniformly to fit and centred.
    mode : {"shared", "split"}
        ``"shared"``: the canvas lies in every arm's reach and each pen is drawn by the arm holding its
        dock (else round robin), as in the paper. ``"split"``: the canvas may use the union of the
        reaches; each stroke goes to its pen's arm where that arm reaches it and is handed over to
        another arm where it does not (cut at a point both reach when there is one).
        ``"concurrent"`` (two arms, drawing at once): the canvas may use the union of the reaches;
        every pen is drawn by both arms, each on its side of a vertical line across the canvas that
        shares the pen-down length equally (strokes are cut exactly on it), with the pen from its own
        dock where it has one.
    step_mm : float
        Sampling step along the strokes on the canvas (mm): consecutive poses are at most about this
        far apart (Bézier chains are sampled by arc length, straight segments subdivided).
    margin_mm : float, optional
        Margin from the edge of the reachable set (default the cell's ``canvas.margin_mm``).
    resolution_m : float
        Reachability grid step (m).
    reach : ReachMap, optional
        A precomputed map (static cells: :func:`reachability_map` of the cell).
    standoffs_m : sequence of float, optional
        Mobile wall cells: base distances from the wall to try (see :func:`plan_regions`).
    pen_lengths_m : mapping of str to float, optional
        Metres of line a pen draws before it runs dry, by pen name: each such layer is cut into runs
        of at most that length on the canvas, at the least visible joints
        (:func:`tspbot.path.split.pen_run_pieces`); the planner takes a fresh pen between runs.

    Returns
    -------
    Placement

    Raises
    ------
    ReachabilityError
        The requested canvas, or a pose on it, is out of reach; the message gives the largest canvas.
    """
    _check_place_options(cell, mode, step_mm)
    dw, dh = drawing.size_mm
    margin = cell.canvas.margin_mm if margin_mm is None else float(margin_mm)
    mobile = cell.is_mobile
    if mobile:
        cell, regions, target, best, area = _mobile_canvas(cell, canvas, dw, dh, margin, resolution_m, reach,
                                                           standoffs_m)
    else:
        regions, target, best, area = _static_canvas(cell, canvas, mode, dw / dh, margin, resolution_m, reach)
    scale = min(target.w / dw, target.h / dh)
    off = np.array([target.x + (target.w - scale * dw) / 2, target.y + (target.h - scale * dh) / 2])

    arms = cell.robots if not mobile else [r for r in cell.robots if r.mobile]
    names = [r.name for r in arms]
    works = {r.name: ArmWork(r.name, r.model, r.tcp_m, r.base.copy(),
                             [reg.bases[r.name] for reg in regions],
                             [inv_pose(reg.bases[r.name]) @ cell.canvas.pose for reg in regions])
             for r in arms}
    robots = {r.name: get_robot(r.model, r.tcp_m) for r in arms}
    stats = {"pieces": 0, "handovers": 0, "max_gap_mm": 0.0, "pens_duplicated": []}
    mirror = cell.canvas.mirror_axis
    limits = _pen_limits(drawing, pen_lengths_m)
    penworks = _PenWorks(cell, mode, works, limits, stats)
    items = _layer_items(drawing, limits, scale)
    all_polys = [[drawing_to_canvas(sample_stroke(s, step_mm / scale if scale > 0 else step_mm), off,
                                    scale, (dw, dh), mirror)
                  for _si, _r, s in layer_items] for layer_items in items]
    if mode == "concurrent":
        # the arm whose base lies further to the canvas's left (canvas x) takes the left side
        cx = {r.name: float(np.dot(r.base[:3, 3] - cell.canvas.pose[:3, 3], cell.canvas.pose[:3, 0]))
              for r in arms}
        sides = sorted(names, key=cx.get)
        split_at = [_balanced_split(p) for p in all_polys]  # per pen: both arms finish it together
        stats["split_x_mm"] = [float(x) for x in split_at]
    for li, layer in enumerate(drawing.layers):
        dock = _dock_for(cell, li, layer.pen)
        home = dock.arm if dock is not None and dock.arm in names else names[li % len(names)]
        pieces = clip_strokes_to_regions(all_polys[li], regions)
        for ii, plist in enumerate(pieces):
            si, pen_run = items[li][ii][:2]
            for k, (reg, pts) in enumerate(plist):
                if mode == "split" and len(names) > 1 and not mobile:
                    assigned = _split_between_arms(pts, home, names, works, robots, stats,
                                                   cell.reach_options, lift_m=cell.travel_mm * 1e-3)
                elif mode == "concurrent":
                    assigned = _concurrent_pieces(pts, split_at[li], sides, stats)
                else:
                    assigned = [(home, pts)]
                for arm, q in assigned:
                    poses = canvas_poses(works[arm].canvas_in_base[reg], q)
                    penworks.get(arm, li, layer.pen).strokes.append(
                        PlacedStroke(poses, q, reg, li, si, k, pen_run))
                    stats["pieces"] += 1
    if mode == "concurrent":
        for arm_i, arm in enumerate(sides):
            for pw in works[arm].pens:
                pw.strokes = _zone_order(pw.strokes, split_at[pw.layer], near_first=arm_i == 0)
    n_poses = _check_poses(works, robots, cell, mode, best, target)
    report = {
        "cell": cell.name, "mode": mode, "canvas_mm": target.as_list(), "scale": float(scale),
        "regions": [r.to_dict() for r in regions], "n_regions": len(regions),
        "base_moves": count_base_moves(regions), "reachable_area_m2": float(area),
        "max_canvas_mm": best.as_list(),
        "standoff_m": None if cell.mobile_base is None else cell.mobile_base.standoff_m, "n_poses": n_poses,
        "step_mm": float(step_mm), "lift_mm": cell.lift_mm, "travel_mm": cell.travel_mm,
        "arms": {w.name: {"model": w.model, "pens": [p.pen.name for p in w.pens],
                          "n_strokes": int(sum(len(p.strokes) for p in w.pens)), "n_poses": w.n_poses}
                 for w in works.values()},
        **stats,
    }
    report["origin_mm"] = [float(off[0]), float(off[1])]
    return Placement(cell.name, mode, target, float(scale), regions, list(works.values()),
                     cell.lift_mm, cell.travel_mm, float(step_mm), report,
                     origin_mm=(float(off[0]), float(off[1])), drawing_size_mm=(float(dw), float(dh)),
                     mirror=mirror)


MODES = ("shared", "split", "concurrent")


def _pen_limits(drawing: Drawing, pen_lengths_m: Mapping[str, float] | None) -> dict[str, float]:
    if not pen_lengths_m:
        return {}
    names = {layer.pen.name for layer in drawing.layers}
    unknown = sorted(set(pen_lengths_m) - names)
    if unknown:
        raise ParameterError(f"pen length given for {', '.join(map(repr, unknown))}, which the drawing "
                             f"does not use (its pens: {', '.join(sorted(names))})")
    out = {}
    for name, v in pen_lengths_m.items():
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ParameterError(f"pen {name!r}: the pen length must be a positive number of metres, got {v!r}")
        out[name] = float(v)
    return out


def _balanced_split(polys: list[np.ndarray]) -> float:
    """Canvas x (mm) with half of the polylines' length on either side (segments by their midpoints)."""
    xs, ws = [], []
    for p in polys:
        if len(p) > 1:
            xs.append(0.5 * (p[1:, 0] + p[:-1, 0]))
            ws.append(np.hypot(*np.diff(p, axis=0).T))
    if not xs:
        return 0.0
    x, w = np.concatenate(xs), np.concatenate(ws)
    o = np.argsort(x, kind="stable")
    c = np.cumsum(w[o])
    return float(x[o][min(int(np.searchsorted(c, 0.5 * c[-1])), len(x) - 1)])


#: Width (mm) of the band along the split line in which one arm's gripper can reach the other's:
#: two Robotiq 3F palms (140 mm across) plus the 10 mm margin plus room for the motion bound.
CONCURRENT_NEAR_MM = 200.0


def _zone_order(strokes: list[PlacedStroke], split_x: float, *, near_first: bool) -> list[PlacedStroke]:
    """Strokes near the split line (within :data:`CONCURRENT_NEAR_MM`) first or last, in drawing order.

    The left arm draws its near strokes first while the right arm draws its far ones, then the other
    way round: an arm near the line then always has the other arm at least the band's width away.
    """
    is_near = [abs(float(s.canvas_mm[:, 0].mean()) - split_x) < CONCURRENT_NEAR_MM for s in strokes]
    near = [s for s, n in zip(strokes, is_near, strict=True) if n]
    far = [s for s, n in zip(strokes, is_near, strict=True) if not n]
    return near + far if near_first else far + near


def _split_at_x(pts: np.ndarray, split_x: float, sides: list[str]) -> list[tuple[str, np.ndarray]]:
    """Cut a canvas polyline where it crosses ``x = split_x``: runs left of it go to ``sides[0]``.

    The crossing point ends one run and starts the next, so the two arms' lines meet exactly.
    """
    right = pts[:, 0] >= split_x
    if right.all() or not right.any():
        return [(sides[int(right[0])], pts)]
    out: list[tuple[str, np.ndarray]] = []
    start, start_pt = 0, pts[0]
    for i in np.flatnonzero(right[1:] != right[:-1]):  # a crossing between samples i and i + 1
        a, b = pts[i], pts[i + 1]
        cross = a + (split_x - a[0]) / (b[0] - a[0]) * (b - a)
        out.append((sides[int(right[i])], np.vstack([start_pt[None], pts[start + 1: i + 1], cross[None]])))
        start, start_pt = i, cross
    out.append((sides[int(right[-1])], np.vstack([start_pt[None], pts[start + 1:]])))
    clean = []
    for arm, run in out:
        keep = np.concatenate([[True], np.hypot(*np.diff(run, axis=0).T) > 1e-9])
        run = run[keep]
        if len(run) >= 2:
            clean.append((arm, run))
    return clean


def _rect_probe(r: Rect, res: float) -> np.ndarray:
    """Points covering a rectangle densely enough to hit every grid cell it overlaps."""
    nx = max(int(np.ceil(r.w / res)) + 1, 2)
    ny = max(int(np.ceil(r.h / res)) + 1, 2)
    eps = 1e-6
    gx, gy = np.meshgrid(np.linspace(r.x + eps, r.x1 - eps, nx), np.linspace(r.y + eps, r.y1 - eps, ny))
    return np.column_stack([gx.ravel(), gy.ravel()])


def _lookup_union(rm: ReachMap, pts: np.ndarray) -> np.ndarray:
    return np.logical_or.reduce([rm.lookup(pts, a) for a in rm.arms])


def _split_between_arms(pts: np.ndarray, home: str, names: list[str], works: dict[str, ArmWork],
                        robots: dict[str, Any], stats: dict[str, Any], options: dict[str, float],
                        *, lift_m: float = 0.0) -> list[tuple[str, np.ndarray]]:
    """Cut a canvas polyline into runs, each drawn by one arm that reaches all of it.

    The home arm (the pen's dock arm) draws as far as it reaches; where it cannot go on, the stroke is
    handed to an arm that reaches the next point, cut at the last point both reach (shared exactly) or,
    when they have none in common there, between two samples (the gap is recorded in ``max_gap_mm``).
    """
    # An arm covers a point when it reaches it at contact and lifted to travel height (to leave it).
    cover = {a: reachable_poses(robots[a], canvas_poses(works[a].canvas_in_base[0], pts), options=options)
             & reachable_poses(robots[a], canvas_poses(works[a].canvas_in_base[0], pts, height_m=lift_m),
                               options=options)
             for a in names}
    n = len(pts)
    order = [home] + [a for a in names if a != home]

    def run_end(arm: str, i: int) -> int:
        c = cover[arm][i:]
        bad = np.flatnonzero(~c)
        return i + (int(bad[0]) - 1 if len(bad) else len(c) - 1)

    cands = [a for a in order if cover[a][0]]
    if not cands:
        raise ReachabilityError(f"no arm reaches canvas point ({pts[0, 0]:.1f}, {pts[0, 1]:.1f}) mm")
    arm = max(cands, key=lambda a: (run_end(a, 0), -order.index(a)))
    out: list[tuple[str, np.ndarray]] = []
    start = 0
    while True:
        j = run_end(arm, start)
        if j == n - 1:
            out.append((arm, pts[start:]))
            return out
        nxt_c = [a for a in order if a != arm and cover[a][j + 1]]
        if not nxt_c:
            raise ReachabilityError(f"no arm reaches canvas point ({pts[j + 1, 0]:.1f}, "
                                    f"{pts[j + 1, 1]:.1f}) mm")
        nxt = max(nxt_c, key=lambda a: (run_end(a, j + 1), -order.index(a)))
        stats["handovers"] += 1
        if cover[nxt][j]:  # shared cut point
            if j > start:
                out.append((arm, pts[start:j + 1]))
            start = j
        else:
            out.append((arm, pts[start:j + 1]))
            stats["max_gap_mm"] = max(stats["max_gap_mm"], float(np.hypot(*(pts[j + 1] - pts[j]))))
            start = j + 1
        arm = nxt
