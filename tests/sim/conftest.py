"""Pytest fixtures of the sim tests (helpers in sim_fixtures.py)."""

from __future__ import annotations

import pytest
import viewer_fixtures
from sim_fixtures import Scara, make_cell, plan_from_drawing  # noqa: F401

from tspbot.drawing import Stroke


@pytest.fixture
def scara():
    return Scara()


@pytest.fixture
def cell():
    return make_cell()


@pytest.fixture
def two_pen_drawing():
    """The viewer tests' two-pen drawing, with a single-point stroke (a dot) added to its second pen."""
    d = viewer_fixtures.two_pen_drawing()
    d.layers[1].strokes.append(Stroke([[5, 5]]))
    return d
