"""Canvas sizing: the largest rectangle in a reachable set, drawable canvases, mobile sub-canvases."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from tspbot.cell._rect import widest_by_height
from tspbot.cell.cell import Cell
from tspbot.cell.reach import ReachMap, Rect, reach_radius, reachability_map
from tspbot.errors import ParameterError, ReachabilityError
from tspbot.geometry import inv_pose

__all__ = [
    "Region",
    "clip_strokes_to_regions",
    "count_base_moves",
    "drawable_canvas",
    "largest_canvas",
    "mobile_reach",
    "movable_axes",
    "plan_regions",
    "with_standoff",
]


def _erode(mask: np.ndarray, cells: int) -> np.ndarray:
    if cells <= 0:
        return mask
    st = np.ones((2 * cells + 1, 2 * cells + 1), bool)
    # Outside the grid counts as reachable: the grid edge is the surface edge, not the reach edge.
    return ndimage.binary_erosion(mask, structure=st, border_value=1)


def _margin_cells(margin_mm: float, res_mm: float) -> int:
    if not np.isfinite(margin_mm) or margin_mm < 0:
        raise ParameterError(f"margin_mm must be >= 0, got {margin_mm!r}")
    return math.ceil(margin_mm / res_mm - 1e-9)


def largest_canvas(mask: ReachMap | np.ndarray, *, aspect: float | None = None, margin_mm: float = 0.0,
                   resolution_mm: float | None = None, origin_mm: tuple[float, float] = (0.0, 0.0)) -> Rect:
    """The largest all-reachable rectangle, of a given aspect ratio or the absolute largest.

    Parameters
    ----------
    mask : ReachMap or ndarray of bool, shape (rows, cols)
        A reachability map (its intersection ``mask`` is used) or a cell grid; cell ``(i, j)`` covers
        ``[x0 + j r, x0 + (j + 1) r) × [y0 + i r, y0 + (i + 1) r)`` mm.
    aspect : float, optional
        Width / height of the wanted rectangle; None for the largest area.
    margin_mm : float
        Keep this far (mm) from unreachable cells (the mask is eroded first).
    resolution_mm, origin_mm
        Cell size and grid origin (mm) for a plain array (default 1 mm, (0, 0)).

    Returns
    -------
    Rect
        In mm; ``w == h == 0`` when nothing is reachable. With ``aspect`` the rectangle is the largest of
        that shape inside the best block of cells, centred in it.
    """
    if isinstance(mask, ReachMap):
        m, res, org = mask.mask, mask.resolution_mm, mask.origin_mm
    else:
        m = np.asarray(mask, dtype=bool)
        res = 1.0 if resolution_mm is None else float(resolution_mm)
        org = (float(origin_mm[0]), float(origin_mm[1]))
    if m.ndim != 2:
        raise ParameterError("mask must be a 2-D boolean grid")
    if not np.isfinite(res) or res <= 0:
        raise ParameterError(f"resolution_mm must be positive, got {res!r}")
    if aspect is not None and (not np.isfinite(aspect) or aspect <= 0):
        raise ParameterError(f"aspect (width / height) must be positive, got {aspect!r}")
    m = _erode(m, _margin_cells(margin_mm, res))
    if m.size == 0 or not m.any():
        return Rect(org[0], org[1], 0.0, 0.0)
    w, top, left = widest_by_height(m)
    hs = np.arange(len(w))
    if aspect is None:
        h = int(np.argmax(hs * w))
        return Rect(float(org[0] + left[h] * res), float(org[1] + top[h] * res), float(w[h] * res), float(h * res))
    # Height of the aspect rectangle that fits a block h cells tall and w[h] wide.
    s = np.minimum(hs * res, w * res / aspect)
    s[0] = 0.0
    h = int(np.argmax(s))
    sh, sw = float(s[h]), float(s[h]) * aspect
    bx, by = float(org[0] + left[h] * res), float(org[1] + top[h] * res)
    return Rect(float(bx + (w[h] * res - sw) / 2), float(by + (h * res - sh) / 2), sw, sh)


def drawable_canvas(cell: Cell, *, mode: str = "shared", aspect: float | None = None,
                    resolution_m: float = 0.01, margin_mm: float | None = None,
                    reach: ReachMap | None = None) -> dict[str, Any]:
    """The largest canvas the cell can draw without moving a base.

    ``mode="shared"``: inside the intersection of the arms' reach (the paper's choice); ``"split"``:
    inside their union (each arm draws the part it reaches). Returns ``{"rect": Rect, "reach":
    ReachMap, "reachable_area_m2": float, "mode": str}``.
    """
    if mode not in ("shared", "split"):
        raise ParameterError(f"mode must be 'shared' or 'split', got {mode!r}")
    rm = reach if reach is not None else reachability_map(cell, resolution_m=resolution_m)
    m = rm.mask if mode == "shared" else rm.union
    margin = cell.canvas.margin_mm if margin_mm is None else margin_mm
    rect = largest_canvas(m, aspect=aspect, margin_mm=margin, resolution_mm=rm.resolution_mm,
                          origin_mm=rm.origin_mm)
    return {"rect": rect, "reach": rm, "reachable_area_m2": rm.area_m2(m), "mode": mode}


@dataclass(frozen=True)
class Region:
    """One sub-canvas of a mobile drawing and where the base stands to draw it.

    Attributes
    ----------
    index : int
        Position in drawing order.
    row, col : int
        Place in the grid of regions (row along canvas y, column along canvas x).
    rect : Rect
        The sub-canvas on the canvas plane (mm); regions tile the canvas exactly once.
    bases : dict of str to ndarray (4, 4)
        World pose of each arm's base while drawing this region (m).
    """

    index: int
    row: int
    col: int
    rect: Rect
    bases: dict[str, np.ndarray]

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "row": self.row, "col": self.col, "rect_mm": self.rect.as_list(),
                "base_xyz_m": {k: [float(v) for v in b[:3, 3]] for k, b in self.bases.items()}}


def movable_axes(cell: Cell) -> tuple[bool, bool]:
    """Whether the mobile base can shift the reach along canvas x and canvas y (horizontal axes)."""
    if not cell.is_mobile:
        return (False, False)
    ax = cell.canvas.pose[:3, :2]
    return (bool(abs(ax[2, 0]) < 1e-6), bool(abs(ax[2, 1]) < 1e-6))


def count_base_moves(regions: Sequence[Region]) -> int:
    """Number of times the base moves between consecutive regions."""
    n = 0
    for a, b in itertools.pairwise(regions):
        if any(not np.allclose(a.bases[k], b.bases[k], atol=1e-9) for k in a.bases):
            n += 1
    return n


def mobile_reach(cell: Cell, resolution_m: float) -> ReachMap:
    """Reach of the mobile arms at their nominal base, over a window not clipped along movable axes."""
    mx, my = movable_axes(cell)
    inv_c = inv_pose(cell.canvas.pose)
    lo, hi = np.array([np.inf, np.inf]), np.array([-np.inf, -np.inf])
    for r in cell.robots:
        if r.mobile:
            c = (inv_c @ r.base)[:2, 3] * 1e3
            rad = reach_radius(r.model, r.tcp_m) * 1e3
            lo, hi = np.minimum(lo, c - rad), np.maximum(hi, c + rad)
    if not mx:
        lo[0], hi[0] = max(lo[0], 0.0), min(hi[0], cell.canvas.max_w_mm)
    if not my:
        lo[1], hi[1] = max(lo[1], 0.0), min(hi[1], cell.canvas.max_h_mm)
    res = resolution_m * 1e3
    # Snap the window to the resolution so maps of shifted bases line up.
    lo = np.floor(lo / res) * res
    b = Rect(float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1]))
    arms = [r.name for r in cell.robots if r.mobile]
    return reachability_map(cell, arms, resolution_m=resolution_m, bounds_mm=b)


def _best_tile(m: np.ndarray, res: float, need_w: float, need_h: float, mx: bool, my: bool
               ) -> tuple[int, int, int, int] | None:
    """(top, left, h, w) in cells of the tile that covers the canvas in the fewest regions."""
    w, top, left = widest_by_height(m)
    best, best_key = None, None
    for h in range(1, len(w)):
        if w[h] == 0:
            continue
        th, tw = h * res, w[h] * res
        if (not my and th < need_h - 1e-9) or (not mx and tw < need_w - 1e-9):
            continue
        nx = math.ceil(need_w / tw - 1e-9) if mx else 1
        ny = math.ceil(need_h / th - 1e-9) if my else 1
        key = (nx * ny, -th * tw)
        if best_key is None or key < best_key:
            best, best_key = (int(top[h]), int(left[h]), h, int(w[h])), key
    return best


def with_standoff(cell: Cell, standoff_m: float) -> Cell:
    """A copy of a mobile cell with the mobile arms moved to ``standoff_m`` from the canvas plane (m)."""
    mb = cell.mobile_base
    if mb is None:
        raise ParameterError(f"cell {cell.name} has no mobile base")
    if not np.isfinite(standoff_m) or standoff_m <= 0:
        raise ParameterError(f"standoff_m must be a positive number of metres, got {standoff_m!r}")
    shift = (standoff_m - mb.standoff_m) * cell.canvas.normal
    robots = []
    for r in cell.robots:
        b = r.base.copy()
        if r.mobile:
            b[:3, 3] += shift
        robots.append(dataclasses.replace(r, base=b))
    return dataclasses.replace(cell, robots=robots,
                               mobile_base=dataclasses.replace(mb, standoff_m=float(standoff_m)))


def plan_regions(cell: Cell, canvas_w_mm: float, canvas_h_mm: float, *,
                 at_mm: tuple[float, float] | None = None, resolution_m: float = 0.01,
                 margin_mm: float | None = None, reach: ReachMap | None = None,
                 standoffs_m: Sequence[float] | None = None) -> list[Region]:
    """Split a canvas into sub-canvases the arm reaches from one base pose each, in drawing order.

    The reach is mapped once at the nominal base; moving the (omnidirectional, fixed-yaw) base along a
    horizontal canvas axis shifts it rigidly. The canvas is cut into ``nx × ny`` equal rectangles no
    larger than the best reachable tile (the fewest regions wins, then the largest tile), each region's
    base is the nominal base shifted to put the region inside the tile, and the order is boustrophedon
    (rows along canvas y, alternating direction along x). A static cell gives one region.

    Parameters
    ----------
    cell : Cell
    canvas_w_mm, canvas_h_mm : float
        Size of the drawing on the canvas plane (mm).
    at_mm : (float, float), optional
        Canvas-plane position of the drawing's top-left corner (mm). Default: 0 along movable axes,
        centred in the reachable band along fixed ones (e.g. the height on a wall).
    resolution_m, margin_mm, reach
        Reachability grid step (m), margin from the reach edge (default the cell's), a precomputed map
        (nominal base; :func:`reachability_map` with ``bounds_mm`` unclipped along movable axes).
    standoffs_m : sequence of float, optional
        Base distances from the canvas plane (m) to try (a mobile cell whose canvas normal is
        horizontal, e.g. a wall); the one giving the fewest regions wins, ties going to the one closest
        to the cell's own standoff. Default: the cell's standoff only.

    Raises
    ------
    ReachabilityError
        The canvas cannot be covered (too tall for the reach on a wall, base limits, static cell).
    """
    for v, what in ((canvas_w_mm, "canvas_w_mm"), (canvas_h_mm, "canvas_h_mm")):
        if not np.isfinite(v) or v <= 0:
            raise ParameterError(f"{what} must be a positive number of mm, got {v!r}")
    if standoffs_m is not None:
        if cell.mobile_base is None or abs(cell.canvas.normal[2]) > 1e-6:
            raise ParameterError("standoffs_m needs a mobile cell whose canvas normal is horizontal")
        best: tuple[tuple[int, float], list[Region]] | None = None
        errors = []
        for d in standoffs_m:
            try:
                regs = plan_regions(with_standoff(cell, float(d)), canvas_w_mm, canvas_h_mm, at_mm=at_mm,
                                    resolution_m=resolution_m, margin_mm=margin_mm)
            except ReachabilityError as exc:
                errors.append(str(exc))
                continue
            key = (len(regs), abs(float(d) - cell.mobile_base.standoff_m))
            if best is None or key < best[0]:
                best = (key, regs)
        if best is None:
            raise ReachabilityError(errors[0] if errors else "no standoff to try")
        return best[1]
    mx, my = movable_axes(cell)
    margin = cell.canvas.margin_mm if margin_mm is None else margin_mm
    if reach is None:
        reach = mobile_reach(cell, resolution_m) if cell.is_mobile else reachability_map(
            cell, resolution_m=resolution_m)
    res = reach.resolution_mm
    m = _erode(reach.mask, _margin_cells(margin, res))
    tile = _best_tile(m, res, canvas_w_mm, canvas_h_mm, mx, my)
    if tile is None:
        big = largest_canvas(m, resolution_mm=res, origin_mm=reach.origin_mm)
        raise ReachabilityError(
            f"cell {cell.name} cannot cover a {canvas_w_mm:.0f} x {canvas_h_mm:.0f} mm canvas"
            + (" (its base moves along canvas " + " and ".join(a for a, f in (("x", mx), ("y", my)) if f)
               + " only)" if mx or my else " without a mobile base")
            + f"; from one base pose it can draw at most {big.w:.0f} x {big.h:.0f} mm at "
              f"({big.x:.0f}, {big.y:.0f}) mm on its canvas plane")
    top, left, th_c, tw_c = tile
    t = reach.cell_rect(top, left, th_c, tw_c)
    nx = math.ceil(canvas_w_mm / t.w - 1e-9) if mx else 1
    ny = math.ceil(canvas_h_mm / t.h - 1e-9) if my else 1
    rw, rh = canvas_w_mm / nx, canvas_h_mm / ny
    if at_mm is None:
        ax = 0.0 if mx else t.x + (t.w - canvas_w_mm) / 2
        ay = 0.0 if my else t.y + (t.h - canvas_h_mm) / 2
    else:
        ax, ay = float(at_mm[0]), float(at_mm[1])
        if (not mx and (ax < t.x - 1e-6 or ax + canvas_w_mm > t.x1 + 1e-6)) or (
                not my and (ay < t.y - 1e-6 or ay + canvas_h_mm > t.y1 + 1e-6)):
            raise ReachabilityError(
                f"cell {cell.name}: a {canvas_w_mm:.0f} x {canvas_h_mm:.0f} mm canvas at ({ax:.0f}, "
                f"{ay:.0f}) mm leaves the reachable band; it fits within x {t.x:.0f}..{t.x1:.0f}"
                f", y {t.y:.0f}..{t.y1:.0f} mm on the canvas plane")
    if ax < -1e-6 or ay < -1e-6 or ax + canvas_w_mm > cell.canvas.max_w_mm + 1e-6 \
            or ay + canvas_h_mm > cell.canvas.max_h_mm + 1e-6:
        raise ReachabilityError(
            f"cell {cell.name}: a {canvas_w_mm:.0f} x {canvas_h_mm:.0f} mm canvas at ({ax:.0f}, {ay:.0f}) "
            f"mm does not fit its {cell.canvas.max_w_mm:.0f} x {cell.canvas.max_h_mm:.0f} mm surface")
    rot = cell.canvas.pose[:3, :3]
    mb = cell.mobile_base
    regions: list[Region] = []
    for row in range(ny):
        cols = range(nx) if row % 2 == 0 else range(nx - 1, -1, -1)
        for col in cols:
            # Last column/row ends exactly at the canvas edge so the tiling has no sliver.
            x0 = ax + col * rw
            x1 = ax + canvas_w_mm if col == nx - 1 else ax + (col + 1) * rw
            y0 = ay + row * rh
            y1 = ay + canvas_h_mm if row == ny - 1 else ay + (row + 1) * rh
            rect = Rect(x0, y0, x1 - x0, y1 - y0)
            d = np.array([(x0 + x1) / 2 - (t.x + t.x1) / 2 if mx else 0.0,
                          (y0 + y1) / 2 - (t.y + t.y1) / 2 if my else 0.0, 0.0]) * 1e-3
            shift = rot @ d
            bases = {}
            for r in cell.robots:
                b = r.base.copy()
                if r.mobile:
                    b[:3, 3] += shift
                    if mb is not None and not (mb.x_limits_m[0] - 1e-9 <= b[0, 3] <= mb.x_limits_m[1] + 1e-9
                                               and mb.y_limits_m[0] - 1e-9 <= b[1, 3] <= mb.y_limits_m[1] + 1e-9):
                        raise ReachabilityError(
                            f"cell {cell.name}: region at ({x0:.0f}, {y0:.0f}) mm needs the base of arm "
                            f"{r.name} at ({b[0, 3]:.2f}, {b[1, 3]:.2f}) m, outside its limits x "
                            f"{mb.x_limits_m} m, y {mb.y_limits_m} m")
                bases[r.name] = b
            regions.append(Region(len(regions), row, col, rect, bases))
    return regions


def clip_strokes_to_regions(polylines: Sequence[np.ndarray], regions: Sequence[Region]
                            ) -> list[list[tuple[int, np.ndarray]]]:
    """Cut polylines (canvas-plane mm) at region borders.

    Each polyline becomes pieces ``(region_index, points (K, 2))`` in path order; a piece lies in one
    region, and consecutive pieces share their cut point exactly (the same coordinates end one piece and
    start the next, so the stitched drawing is the original polyline, gap 0 mm; the cut point lies on
    the original segment to float rounding, ~1e-12 mm). The pen lifts at each cut.

    Raises
    ------
    ReachabilityError
        A point lies outside every region.
    """
    if not regions:
        raise ParameterError("no regions to clip to")
    xs = sorted({r.rect.x for r in regions} | {r.rect.x1 for r in regions})
    ys = sorted({r.rect.y for r in regions} | {r.rect.y1 for r in regions})
    xb, yb = np.array(xs[1:-1]), np.array(ys[1:-1])
    lut = -np.ones((len(ys) - 1, len(xs) - 1), np.int64)
    for r in regions:
        lut[r.row, r.col] = r.index
    outer = Rect(xs[0], ys[0], xs[-1] - xs[0], ys[-1] - ys[0])

    def region_of(p: np.ndarray) -> np.ndarray:
        return lut[np.searchsorted(yb, p[:, 1], "right"), np.searchsorted(xb, p[:, 0], "right")]

    out: list[list[tuple[int, np.ndarray]]] = []
    for poly in polylines:
        p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            out.append([])
            continue
        if not outer.contains(p, tol=1e-6).all():
            k = int(np.flatnonzero(~outer.contains(p, tol=1e-6))[0])
            raise ReachabilityError(f"point ({p[k, 0]:.1f}, {p[k, 1]:.1f}) mm lies outside the regions "
                                    f"({outer.x:.0f}..{outer.x1:.0f}, {outer.y:.0f}..{outer.y1:.0f} mm)")
        if len(p) == 1:
            out.append([(int(region_of(p)[0]), p.copy())])
            continue
        a, b = p[:-1], p[1:]
        cross = np.zeros(len(a), bool)
        for bnd, k in ((xb, 0), (yb, 1)):
            if len(bnd):
                cross |= np.searchsorted(bnd, a[:, k], "right") != np.searchsorted(bnd, b[:, k], "right")
        pieces_pts = [p[:1]]
        for s in range(len(a)):
            if cross[s]:
                d = b[s] - a[s]
                ts, pts = [], []
                for bnd, k in ((xb, 0), (yb, 1)):
                    if d[k] == 0:
                        continue
                    for v in bnd[(bnd > min(a[s, k], b[s, k])) & (bnd <= max(a[s, k], b[s, k]))]:
                        tt = (v - a[s, k]) / d[k]
                        if 0.0 < tt < 1.0:
                            q = a[s] + tt * d
                            q[k] = v  # exactly on the border
                            ts.append(tt)
                            pts.append(q)
                for i in np.argsort(ts, kind="stable"):
                    pieces_pts.append(pts[i][None])
            pieces_pts.append(b[s][None])
        q = np.vstack(pieces_pts)
        reg = region_of((q[:-1] + q[1:]) / 2)
        cuts = np.flatnonzero(reg[1:] != reg[:-1]) + 1  # segment index where the region changes
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [len(reg)]])
        out.append([(int(reg[s0]), q[s0:e0 + 1].copy()) for s0, e0 in zip(starts, ends, strict=True)])
    return out
