"""Compact, fast number formatting for SVG path data and G-code."""

from __future__ import annotations

import re

import numpy as np

_TRAIL = re.compile(r"(\.\d*?[1-9])0+\b|\.0+\b")
_NEGZERO = re.compile(r"(?<![\d.])-0(?![\d.])")


def compact(text: str) -> str:
    """Strip trailing zeros (``1.500`` -> ``1.5``, ``2.000`` -> ``2``) and ``-0`` from formatted numbers."""
    return _NEGZERO.sub("0", _TRAIL.sub(r"\1", text))


def pairs(points: np.ndarray, decimals: int = 3, sep: str = " ") -> str:
    """``"x,y x,y ..."`` for points of shape (N, 2), ``decimals`` digits, compacted."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return ""
    p = np.round(p, decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
    f = f"%.{decimals}f,%.{decimals}f"
    return compact(sep.join([f] * len(p)) % tuple(p.ravel()))


def number(x: float, decimals: int = 3) -> str:
    """One number, compacted."""
    return compact(f"{round(float(x), decimals) + 0.0:.{decimals}f}")
