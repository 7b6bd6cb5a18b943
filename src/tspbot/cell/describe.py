"""A cell's human-readable summary (``tspbot cell show``): its arms, canvas, tool, mobile base and
obstacles, and the largest canvas it can draw.

Kept apart from :mod:`tspbot.cell.cell` (the data) because the drawable canvas needs the reachability
maps of :mod:`tspbot.cell.canvas`, which read the data.
"""

from __future__ import annotations

from tspbot.cell._geom import rpy_from_matrix
from tspbot.cell.canvas import drawable_canvas, mobile_reach, movable_axes
from tspbot.cell.cell import Cell

__all__ = ["describe_cell"]


def describe_cell(cell: Cell, *, drawable: bool = True, resolution_m: float = 0.01) -> str:
    """Human-readable summary (for ``tspbot cell show``); with ``drawable`` also the largest canvas.

    Computing the drawable canvas runs the reachability map (needs :mod:`tspbot.robot`).
    """
    lines = [f"cell {cell.name}" + (f" ({cell.source})" if cell.source else "")]
    if cell.description:
        lines.append(f"  {cell.description}")
    for r in cell.robots:
        xyz = r.base[:3, 3]
        rpy = rpy_from_matrix(r.base) + 0.0
        lines.append(f"  arm {r.name}: {r.model}, tcp {r.tcp_m * 1000:.0f} mm, base xyz "
                     f"({xyz[0]:.3f}, {xyz[1]:.3f}, {xyz[2]:.3f}) m rpy ({rpy[0]:.1f}, {rpy[1]:.1f}, "
                     f"{rpy[2]:.1f}) deg" + (", mobile" if r.mobile else ""))
    c = cell.canvas
    o, n = c.pose[:3, 3], c.normal
    lines.append(f"  canvas plane: origin ({o[0]:.3f}, {o[1]:.3f}, {o[2]:.3f}) m, normal "
                 f"({n[0]:.2f}, {n[1]:.2f}, {n[2]:.2f}), surface up to {c.max_w_mm:.0f} x "
                 f"{c.max_h_mm:.0f} mm, margin {c.margin_mm:.0f} mm")
    lines.append(f"  tool: {cell.tool.gripper}, speed {cell.speed_scale * 100:.0f}% of max joint speed, "
                 f"lift {cell.lift_mm:.0f} mm, travel {cell.travel_mm:.0f} mm")
    for d in cell.docks:
        p = d.pose[:3, 3]
        lines.append(f"  dock pen {d.pen!r} -> arm {d.arm} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m")
    if cell.mobile_base is not None:
        b = cell.mobile_base
        lines.append(f"  mobile base: {b.type}{' (omnidirectional)' if b.omnidirectional else ''}, "
                     f"standoff {b.standoff_m:.3f} m, x {b.x_limits_m} m, y {b.y_limits_m} m, body "
                     f"{' x '.join(f'{v:.2f}' for v in b.body_size_m)} m")
    t = cell.tool
    lines.append(f"  collision: safety margin {cell.safety_margin_mm:g} mm; pens "
                 f"{t.pen_length_m * 1000:.0f} mm long, {t.pen_diameter_m * 1000:.0f} mm thick; dock "
                 f"holders {' x '.join(f'{v * 1000:.0f}' for v in t.holder_size_m)} mm")
    for o in cell.obstacles:
        c = o.pose[:3, 3]
        lines.append(f"  obstacle {o.name}: box {' x '.join(f'{v:.3f}' for v in o.size_m)} m centred at "
                     f"({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m")
    if drawable:
        reach = mobile_reach(cell, resolution_m) if cell.is_mobile else None
        for mode in (("shared", "split") if len(cell.robots) > 1 else ("shared",)):
            info = drawable_canvas(cell, mode=mode, resolution_m=resolution_m, reach=reach)
            r = info["rect"]
            where = "from the nominal base pose" if cell.is_mobile else "on the canvas plane"
            lines.append(f"  drawable canvas ({mode}): {r.w:.0f} x {r.h:.0f} mm at ({r.x:.0f}, {r.y:.0f}) "
                         f"mm {where}; reachable area {info['reachable_area_m2']:.3f} m^2")
        if cell.is_mobile:
            axes = [a for a, f in zip("xy", movable_axes(cell), strict=True) if f]
            lines.append("  larger canvases: split into regions, the base moving along canvas "
                         + " and ".join(axes) if axes else "  the base cannot shift along the canvas")
    return "\n".join(lines)


