"""Stroke sampling for placement: gaps within the step, tight curves sampled by turn angle."""

from __future__ import annotations

import numpy as np

from tspbot.cell.placement import MAX_TURN_RAD, sample_stroke
from tspbot.drawing import Stroke


def _circle_beziers(r: float, n: int = 8) -> np.ndarray:
    k = 4 / 3 * np.tan(np.pi / (2 * n))
    a = np.linspace(0, 2 * np.pi, n + 1)
    p = r * np.c_[np.cos(a), np.sin(a)]
    t = r * np.c_[-np.sin(a), np.cos(a)]
    return np.stack([p[:-1], p[:-1] + k * t[:-1], p[1:] - k * t[1:], p[1:]], axis=1)


def test_gaps_and_turns_are_bounded():
    pts = sample_stroke(Stroke(np.zeros((2, 2)), _circle_beziers(0.5)), 1.0)
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    assert gaps.max() <= 1.0 + 1e-9
    # on a 0.5 mm circle the turn between samples is gap / r: bounded by the turn limit (+ one fine step)
    assert (gaps / 0.5).max() <= MAX_TURN_RAD * 1.25
    assert np.allclose(pts[0], pts[-1])  # closed circle: both ends kept


def test_straight_line_keeps_the_step():
    bz = np.array([[[0, 0], [10 / 3, 0], [20 / 3, 0], [10, 0]]], float)
    pts = sample_stroke(Stroke(np.zeros((2, 2)), bz), 1.0)
    gaps = np.diff(pts[:, 0])
    assert np.all(gaps > 0)
    assert gaps.max() <= 1.0 + 1e-9
    assert len(pts) <= 13
