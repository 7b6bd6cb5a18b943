"""Pens that run dry: where an arm takes a fresh pen of the same colour.

A pen draws ``max_length_m`` of line before it runs dry. The placement cuts each such layer into pen
runs at the least visible joints (:func:`tspbot.path.split.pen_runs`); an arm that draws a whole layer
in order then takes a fresh pen exactly at those cuts. An arm that draws only part of a layer, or in
another order (``--mode concurrent``), uses less of each run: it changes pen at a run boundary only
when what it draws up to the next boundary would not fit the pen, and mid-run (at a stroke boundary)
only where a run's share would otherwise overflow the pen.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

__all__ = ["fresh_pen_starts", "pen_lives"]

_EPS_M = 1e-9


def fresh_pen_starts(lengths_m: Sequence[float], runs: Sequence[int], max_length_m: float | None) -> list[int]:
    """Indices of the strokes before which a fresh pen is taken (never 0).

    Parameters
    ----------
    lengths_m : sequence of float
        Pen-down length of each stroke in drawing order (m).
    runs : sequence of int
        The pen run of the layer each stroke belongs to.
    max_length_m : float or None
        Metres one pen draws; None: one pen does everything.

    Returns
    -------
    list of int
        Ascending; between two of them (and after the last) no pen draws more than ``max_length_m``,
        except a single stroke that is longer by itself.
    """
    n = len(lengths_m)
    if max_length_m is None or n == 0:
        return []
    lengths = np.asarray(lengths_m, float)
    runs = np.asarray(runs, int)
    if len(runs) != n:
        raise ValueError(f"{len(runs)} run indices for {n} strokes")
    # length from each stroke to the next change of run (the stretch a fresh pen would start on)
    ahead = np.zeros(n)
    acc = 0.0
    for k in range(n - 1, -1, -1):
        if k + 1 < n and runs[k + 1] != runs[k]:
            acc = 0.0
        acc += lengths[k]
        ahead[k] = acc
    out: list[int] = []
    used = 0.0
    for k in range(n):
        if k > 0 and used > 0:
            boundary = runs[k] != runs[k - 1]
            if (boundary and used + ahead[k] > max_length_m + _EPS_M) or \
                    used + lengths[k] > max_length_m + _EPS_M:
                out.append(k)
                used = 0.0
        used += lengths[k]
    return out


def pen_lives(n: int, starts: Sequence[int]) -> list[range]:
    """The stroke index ranges each pen draws, from :func:`fresh_pen_starts`."""
    bounds = [0, *starts, n]
    return [range(a, b) for a, b in itertools.pairwise(bounds) if b > a]
