"""Fixtures for the robot tests: the two models and drawing paths on a canvas (metres)."""

from __future__ import annotations

import numpy as np
import pytest
from _robot_paths import bezier_strokes

from tspbot import robot


@pytest.fixture(scope="session")
def ur5e() -> robot.RobotModel:
    return robot.load("ur5e")


@pytest.fixture(scope="session")
def iiwa7() -> robot.RobotModel:
    return robot.load("iiwa7")


@pytest.fixture(scope="session")
def drawing_xy() -> np.ndarray:
    """About 2 m of 1 mm-sampled Bezier strokes on a 30 x 25 cm canvas."""
    return bezier_strokes(12, rng=7)
