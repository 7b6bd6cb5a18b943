"""Real plans for the viewer, figure and report tests, each built once per session.

- :func:`dual_plan`: the two-pen test drawing placed and planned on the dual-UR5e cell (a few seconds);
- :func:`mobile_plan`: two strokes on a wall canvas planned for the mobile iiwa (a few seconds);
- :func:`pipeline_run`: ``tspbot art`` (250 points of a 96 x 75 px Starry Night) and ``tspbot plan``
  on the dual-UR5e cell, written into a folder laid out like the web app's runs (``art/``, ``plan/``).
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from functools import cache
from pathlib import Path

import numpy as np

from tspbot.drawing import Drawing, Layer, Pen, Stroke

SAMPLE = Path(__file__).resolve().parents[2] / "src/tspbot/data/starry_night_576x448.jpg"


def two_pen_drawing() -> Drawing:
    bz = np.array(
        [[[10, 10], [40, 0], [60, 40], [90, 20]], [[90, 20], [100, 15], [110, 40], [100, 60]]],
        float,
    )
    return Drawing(
        120,
        80,
        [
            Layer(
                Pen("cyan", "#00ffff", 0.8), [Stroke(bz[:, [0, 3]].reshape(-1, 2)[[0, 1, 3]], bz)]
            ),
            Layer(
                Pen("yellow", "#ffff00", 0.8),
                [Stroke([[20, 70], [100, 70], [60, 30]], closed=True)],
            ),
        ],
    )


@cache
def dual_plan():
    """(drawing, cell, placement, plan) of the two-pen drawing on the dual-UR5e cell."""
    from tspbot.cell import load_cell, place
    from tspbot.motion import plan_motion

    d = two_pen_drawing()
    cell = load_cell("dual-ur5e")
    pl = place(d, cell)
    return d, cell, pl, plan_motion(pl, cell)


@cache
def mobile_plan():
    """(drawing, cell, placement, plan) of two strokes along a 1.4 m wall canvas on the mobile iiwa
    (the base drives between regions; a few seconds)."""
    from tspbot.cell import load_cell, place
    from tspbot.motion import plan_motion

    cell = load_cell("mobile-iiwa")
    d = Drawing(
        1400,
        200,
        [
            Layer(
                Pen("black", "#000000", 0.5),
                [Stroke([[20, 100], [1380, 120]]), Stroke([[700, 20], [700, 180]])],
            )
        ],
    )
    pl = place(d, cell)
    return d, cell, pl, plan_motion(pl, cell)


@cache
def pipeline_run() -> Path:
    """A run folder with ``art/`` and ``plan/`` written by the pipeline (kept for the session)."""
    from PIL import Image

    from tspbot.pipeline import ArtOptions, art, plan, write_art

    tmp = Path(tempfile.mkdtemp(prefix="tspbot-viewer-tests-"))
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    root = tmp / "starry-run"
    root.mkdir()
    img = root.parent / "starry.png"
    Image.open(SAMPLE).convert("RGB").resize((96, 75)).save(img)
    write_art(art(img, ArtOptions(points=250)), root / "art")
    plan(root / "art", "dual-ur5e", root / "plan")
    return root
