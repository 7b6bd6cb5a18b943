"""Shared helpers of the collision tests."""

from __future__ import annotations

import numpy as np

from tspbot.drawing import Drawing, Layer, Pen, Stroke


def _circle(cx, cy, r, n=90):
    a = np.linspace(0.0, 2 * np.pi, n)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def small_drawing(w=120.0, h=100.0) -> Drawing:
    layers = []
    for k, (name, col) in enumerate((("cyan", "#00a0e0"), ("magenta", "#e0007a"))):
        strokes = [Stroke(_circle(30 + 30 * k, 30 + 10 * j, 12.0), closed=False) for j in range(3)]
        layers.append(Layer(pen=Pen(name, col, 0.4), strokes=strokes))
    return Drawing(w, h, layers)
