"""Tour stage: a short, crossing-free tour (or open path) through stipple points.

Public API
----------
solve_tour(points, *, time_limit=5.0, seed=0, closed=True, backend="auto", ...) -> TourResult
count_crossings(points, order, *, closed=True) -> int
tsplib : read/write TSPLIB instances and tours, TSPLIB tour lengths.

The native engine (numba) builds candidate lists (Delaunay + nearest neighbours; on clustered sets,
those whose spanning tree has long edges between dense parts, the alpha-nearest of Helsgaun's LKH
after a short subgradient ascent, so that the few long edges between clusters are candidates), a
greedy-edge tour, improves it with 2-opt, Or-opt, or-3opt and sequential (Lin-Kernighan) moves of up to 6
exchanged edges (3 on grid-like sets; neighbour lists, don't-look queue) on an array tour, then runs
an iterated local search with local double-bridge kicks until the time budget is spent (from 5,000
points on two disjoint tour ranges in parallel, deterministically), and finally removes every
crossing by 2-opt. Early kicks may lengthen the tour by a little against the local point spacing
(threshold accepting, falling to zero; the threshold's schedule depends on the size of the set, on
whether it is grid-like or clustered and on the kicks per point the budget allows), which lets the
search leave the basin of its first local optimum; the shortest tour seen is kept.
"""

from __future__ import annotations

from tspbot.tour import tsplib
from tspbot.tour._api import count_crossings, solve_tour
from tspbot.tour._solver import TourResult

__all__ = ["TourResult", "count_crossings", "solve_tour", "tsplib"]
