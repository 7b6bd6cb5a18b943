"""See the result before drawing: render, replay, view in 3D, plot, report.

:func:`render_drawing` paints a drawing as ink on paper (the preview); :func:`replay` runs a motion
plan's joint trajectories through forward kinematics and returns what the pen tips draw, :func:`compare`
measures it against the plan and :func:`simulate` does both; :func:`animation_html` is the standalone
3D cell viewer (three.js, inlined; data from :func:`tspbot.sim.viewer.viewer_data`);
:mod:`tspbot.sim.figures` draws the run's figures (reachability, timeline, joint limits, pens, tone,
the simulated drawing) with matplotlib; :func:`report_html` is the run's report page.
"""

from __future__ import annotations

from tspbot.sim.animate import animation_html, write_animation
from tspbot.sim.render import render, render_drawing, render_traces, write_png
from tspbot.sim.replay import (
    ReplayResult,
    SimResult,
    compare,
    drawing_frame,
    fidelity,
    replay,
    simulate,
    tip_in_canvas,
)
from tspbot.sim.report_html import report_from_dir, report_html, write_report_html
from tspbot.sim.stages import stage_images, write_stage_images

__all__ = [
    "ReplayResult",
    "SimResult",
    "animation_html",
    "compare",
    "drawing_frame",
    "fidelity",
    "render",
    "render_drawing",
    "render_traces",
    "replay",
    "report_from_dir",
    "report_html",
    "simulate",
    "stage_images",
    "tip_in_canvas",
    "write_animation",
    "write_png",
    "write_report_html",
    "write_stage_images",
]
