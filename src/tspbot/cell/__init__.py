"""Work cells and canvas planning.

Cell files (TOML, presets ``dual-ur5e`` and ``mobile-iiwa``), reachability maps of the canvas plane
with the pen perpendicular to it, the largest drawable canvas (shared by both arms or split between
them), sub-canvases and base poses for a mobile manipulator, and the placement of a drawing as pen-tip
poses in each arm's base frame.
"""

from __future__ import annotations

from tspbot.cell.canvas import (
                                Region,
                                clip_strokes_to_regions,
                                count_base_moves,
                                drawable_canvas,
                                largest_canvas,
                                mobile_reach,
                                movable_axes,
                                plan_regions,
                                with_standoff,
)
from tspbot.cell.cell import (
                                CanvasPlane,
                                Cell,
                                DockGeometry,
                                MobileBase,
                                Obstacle,
                                PenDock,
                                RobotSpec,
                                Tool,
                                list_presets,
                                load_cell,
                                parse_cell,
)
from tspbot.cell.describe import describe_cell
from tspbot.cell.placement import ArmWork, PenWork, PlacedStroke, Placement, place, sample_stroke
from tspbot.cell.reach import (
                                ReachMap,
                                ReachMap3D,
                                Rect,
                                canvas_poses,
                                reachability_map,
                                reachability_map_3d,
                                reachable_by_ik,
                                reachable_poses,
)

__all__ = [
                                "ArmWork",
                                "CanvasPlane",
                                "Cell",
                                "DockGeometry",
                                "MobileBase",
                                "Obstacle",
                                "PenDock",
                                "PenWork",
                                "PlacedStroke",
                                "Placement",
                                "ReachMap",
                                "ReachMap3D",
                                "Rect",
                                "Region",
                                "RobotSpec",
                                "Tool",
                                "canvas_poses",
                                "clip_strokes_to_regions",
                                "count_base_moves",
                                "describe_cell",
                                "drawable_canvas",
                                "largest_canvas",
                                "list_presets",
                                "load_cell",
                                "mobile_reach",
                                "movable_axes",
                                "parse_cell",
                                "place",
                                "plan_regions",
                                "reachability_map",
                                "reachability_map_3d",
                                "reachable_by_ik",
                                "reachable_poses",
                                "sample_stroke",
                                "with_standoff",
]
