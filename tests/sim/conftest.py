"""Pytest fixtures of the sim tests (helpers in sim_fixtures.py)."""

from __future__ import annotations

import numpy as np
import pytest
from sim_fixtures import Scara, make_cell, plan_from_drawing  # noqa: F401

from tspbot.drawing import Drawing, Layer, Pen, Stroke


@pytest.fixture
def scara():
    return Scara()


@pytest.fixture
def cell():
    return make_cell()


@pytest.fixture
def two_pen_drawing():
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
                [Stroke([[20, 70], [100, 70], [60, 30]], closed=True), Stroke([[5, 5]])],
            ),
        ],
    )
