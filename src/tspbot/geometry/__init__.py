"""Geometry shared by the stages: one home for each piece of maths.

* :mod:`tspbot.geometry.transforms`: rigid transforms (``inv_pose``, ``rot_z``);
* :mod:`tspbot.geometry.polyline`: distances to polylines (``polyline_distance`` exact,
  ``ordered_distance`` an O(M) upper bound for points along their own curve) and ``densify``;
* :mod:`tspbot.geometry.bezier`: cubic Bézier chains as polylines (``flatten_chain`` within a chord
  tolerance, ``sample_chain`` by arc length, ``stroke_polyline`` for a stroke).

Every module that needs one of these calls it from here.
"""

from __future__ import annotations

from tspbot.geometry.bezier import (
    flatten_chain,
    flatten_chain_reference,
    pieces_per_segment,
    sample_chain,
    stroke_polyline,
)
from tspbot.geometry.polyline import densify, densify_reference, ordered_distance, polyline_distance
from tspbot.geometry.transforms import inv_pose, rot_z

__all__ = [
    "densify",
    "densify_reference",
    "flatten_chain",
    "flatten_chain_reference",
    "inv_pose",
    "ordered_distance",
    "pieces_per_segment",
    "polyline_distance",
    "rot_z",
    "sample_chain",
    "stroke_polyline",
]
