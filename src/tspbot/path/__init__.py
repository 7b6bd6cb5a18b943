"""Path stage: bounded RDP simplification and curvature-bounded cubic Bézier splines.

Lengths in mm on the canvas, curvature in 1/mm. Defaults follow the paper: ``d_eps = 0.5`` mm and
``kappa_eps = 2.0`` /mm (a turning radius of at least 0.5 mm).
"""

from __future__ import annotations

from tspbot.geometry import sample_chain
from tspbot.path.smooth import SmoothResult, bezier_curvature, max_curvature, smooth
from tspbot.path.optimize import PathResult, count_crossings, optimize_path
from tspbot.path.simplify import simplify

__all__ = [
    "PathResult",
    "SmoothResult",
    "bezier_curvature",
    "count_crossings",
    "max_curvature",
    "optimize_path",
    "sample_chain",
    "simplify",
    "smooth",
]
