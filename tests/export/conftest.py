"""Pytest fixtures of the export tests (helpers in export_fixtures.py)."""

from __future__ import annotations

import numpy as np
import pytest
from export_fixtures import ur_traj
from plan_samples import motion_plan

from tspbot.drawing import Drawing, Layer, Pen, Stroke


@pytest.fixture
def ur_plan():
    return motion_plan({"left": ur_traj("left", seed=1, prefix="left_"),
                        "right": ur_traj("right", seed=2, prefix="right_")})


@pytest.fixture
def drawing():
    bz = np.array(
        [[[10, 10], [40, 0], [60, 40], [90, 20]], [[90, 20], [100, 15], [110, 40], [100, 60]]],
        float,
    )
    rng = np.random.default_rng(3)
    walk = np.clip(np.cumsum(rng.normal(0, 2, size=(300, 2)), axis=0) + np.array([60, 40]), 1, [119, 79])
    return Drawing(
        120,
        80,
        [
            Layer(
                Pen("cyan", "#00ffff", 0.8),
                [Stroke(bz[:, [0, 3]].reshape(-1, 2)[[0, 1, 3]], bz), Stroke(walk)],
            ),
            Layer(
                Pen("magenta pen", "#ff00ff", 0.5),
                [Stroke([[20, 70], [100, 70], [60, 30]], closed=True), Stroke([[5, 5]])],
            ),
            Layer(Pen("black", "#000000", 0.3), []),
        ],
    )
