"""The native tour engine: candidates, greedy start, local search, iterated local search, untangling.

The points are first renumbered along a Hilbert curve (and the order mapped back at the end): the
kernels read coordinates, positions and candidate lists at random node ids, and with ids that follow
the plane those reads stay in cache (measured on mona-lisa100K: kicks 1.3 times faster on one thread,
1.7 times on two; no change at 10k points, whose arrays fit in cache anyway).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from tspbot.errors import ParameterError
from tspbot.tour import _construct, _crossings, _merge
from tspbot.tour import _local_search as ls

__all__ = ["TourResult", "path_length", "solve_native", "tour_length_float", "warm_up"]

_JOURNAL_CAP = 1 << 15
_SECOND_LEVEL = 5  # breadth of the second exchange of a sequential move
_UNTANGLE_ROUNDS = 200
_WALK = 0  # random-walk steps between kick cut points (0: window kicks only)
_MINSEG = 1  # shortest segment a kick moves
# tour-order window of a kick's cut points, by schedule: the double bridge's three segments lie
# within this many positions after a random node. Wider kicks cost more to repair but move more:
# at about the same CPU time, 300 beat 100 and 1000 on pla85900, 1000 beat 300 and 100 on
# clustered sets (small ones too: _kick_window). Stipple sets keep 100: 300 won on d18512 but made
# the drawings' small pens 1.2-1.75x slower at their fixed kicks, with tours no shorter
# (docs/tour-tuning.md)
_LOCAL = {"small": 100, "large": 100, "plateau": 300, "clustered": 1000}
_TRIES = 1  # random kicks sampled per kick; the least lengthening one is applied
_OR3_MIN = 5_000  # points from which the or-3opt move is used
_THREADS = 2  # disjoint tour ranges kicked in parallel (fixed, for determinism)
_PARALLEL_MIN = 5_000  # points from which the ranges run in parallel
# The measurements behind the constants below are in docs/tour-tuning.md.
# edges exchanged per sequential move during the kicks, by threshold schedule: deeper moves win on
# stipple sets although they make fewer kicks; grid-like (plateau) sets did better at depth 3
_LK_DEPTH = {"small": 6, "large": 6, "plateau": 3, "clustered": 6}
# breadths of the third, fourth and every later exchange (the second has _SECOND_LEVEL): wider
# searches cost ~1.5x per kick and still gave shorter tours at the same time
_BREADTH3 = 5
_BREADTH4 = 3
_BREADTH5 = 2
# threshold accepting: a kick is kept when it lengthens the tour by less than tau times the mean
# length of the four edges it removed (the local spacing), tau falling linearly to 0 at _ACCEPT_END
# of the kick phase (the end is pure descent). tau grows from a schedule's floor to its top with the
# kicks per node the budget allows: a short search cannot afford to wander, a long one can. Grid-like
# sets get a high constant tau: their wide plateaus of equally long tours must be crossed.
_ACCEPT = 1.0  # scales every schedule's floor and top (0: pure descent)
_SCHEDULES = {  # kind: (floor, top, kicks per node from which tau grows from floor to top, full)
    "small": (0.5, 1.0, 8.0, 25.0),
    "large": (0.15, 0.2, 8.0, 16.0),
    "plateau": (4.0, 4.0, 8.0, 25.0),
    # clustered sets from _LARGE_MIN points: four times the large-set tau (below, "small" is alike)
    "clustered": (0.6, 0.8, 8.0, 16.0),
}
# long-edge share (the candidates' clustered-set test) from which a set gets the clustered schedule:
# Gaussian blobs of 0.005-0.05 spread measure 0.18-0.004, stipples, d18512 and mona-lisa100K at most
# 0.001 (pla85900 0.02: grid-like sets are told apart first, as plateaus)
_CLUSTERED_SCHEDULE = 0.002
# independent kick runs merged by partition crossover (tour merging), by schedule; 1: one run.
# Off: at 3 kicks per node two half runs merged were 0.00-0.16 % longer than one run on mid-spread
# blobs and stipples (the merge gains 0.03-0.05 %, the halved runs lose more; docs/tour-tuning.md)
_MERGE_RUNS = {"small": 1, "large": 1, "plateau": 1, "clustered": 1}
# On tightly clustered sets (those given alpha lists), runs differ by how they route between the
# clusters and the merge takes the better routing part by part: at 20k points two merged half runs
# were 0.12-0.17 % shorter than one run at 3 kicks per node, but changed it by -0.25 to +0.49 % at
# 10, so this stays off too (2: merge them from _MERGE_ALPHA_MIN points; docs/tour-tuning.md)
_MERGE_RUNS_ALPHA = 1
_MERGE_ALPHA_MIN = 20_000
_MERGE_MIN = 5_000  # points from which the runs are merged (below, one run)
_LARGE_MIN = 20_000  # points from which a set that is not a plateau gets the "large" schedule
# candidate lists: "delaunay" (Delaunay + 5 nearest, the engine before issue 27), "alpha"
# (alpha-nearness after a short subgradient ascent, _construct.alpha_candidate_lists) or "auto":
# alpha on clustered sets, those whose minimum spanning tree has at least _CLUSTERED of its length in
# edges over 10 times its median edge. Measurements behind the threshold: docs/tour-candidates.md.
_CANDIDATES = "auto"
_ASCENT = 30  # subgradient iterations before the alpha rating
_CLUSTERED = 0.05
_ALPHA_KEEP = 3  # nearest neighbours kept in every alpha list whatever their alpha
_PLATEAU_TIES = 0.25  # share of points with tied nearest distances that makes a plateau set
_ACCEPT_END = 0.7
_LS_DEPTH = 3  # edges exchanged per move in the first local search (before the kicks)
_MAXREV_FACTOR = 30.0  # during kicks, reversals longer than this times sqrt(N) are skipped
_RENUMBER = True  # solve on Hilbert-curve renumbered points (cache locality; off: A/B benchmarks)
_compile_seconds: float | None = None
_parallel_ready = False  # the two-thread kick kernel is loaded
_merge_ready = False  # the partition crossover is loaded


@dataclass
class TourResult:
    """A tour (or open path) through every point.

    Attributes
    ----------
    order : ndarray, shape (N,), int64
        Visiting order, a permutation of ``range(N)``; an open path starts at ``order[0]``.
    length : float
        Euclidean length in the points' unit, closing edge included when ``closed``.
    closed : bool
        Whether the tour returns to its start.
    crossings : int
        Conflicting edge pairs left (proper crossings and collinear overlaps); 0 in practice.
    seconds : float
        Wall time of the solve, candidate lists included, first-call compilation excluded.
    stats : dict
        Counts and timings: ``candidates_s``, ``construction_s``, ``local_search_s``, ``ils_s``,
        ``untangle_s``, ``kicks``, ``kicks_accepted``, ``kicks_improved``, ``kicks_undone``,
        ``kick_s`` / ``kick_cpu_s`` (wall / CPU seconds of the kick phase, for kicks per second),
        ``kick_reversed`` (array entries moved by reversals during the kicks), ``accept_schedule`` /
        ``accept_top`` / ``accept_max`` (the threshold schedule chosen for the instance, its top
        and the largest tau used: a kick that lengthens the tour by less than tau times the mean
        of the edges it removed is kept),
        ``accept_schedule`` is ``"small"``, ``"large"``, ``"plateau"`` (grid-like sets) or
        ``"clustered"`` (from ``_LARGE_MIN`` points, a ``long_edge_share`` of at least
        ``_CLUSTERED_SCHEDULE``);
        ``kick_window`` (the tour-order window of the kicks' cut points, ``_LOCAL`` of the
        schedule, the clustered one on every clustered set), ``kicks_restored`` (whether the shortest tour of the kick phase had to be put
        back),
        ``candidate_kind`` (``"delaunay"`` or ``"alpha"``) and ``long_edge_share`` (the clustered-set
        test, see ``_construct.auto_candidate_lists``),
        ``merge_runs``, ``merge_run_lengths``, ``merge_gain``, ``merge_parts``, ``merge_s`` (only
        when kick runs are merged, as ``_MERGE_RUNS`` / ``_MERGE_RUNS_ALPHA`` ask: off by default),
        ``greedy_length``, ``local_search_length``, ``crossings_fixed``, ``compile_s``, ``backend``...
    """

    order: np.ndarray
    length: float
    closed: bool
    crossings: int
    seconds: float
    stats: dict[str, Any] = field(default_factory=dict)


def tour_length_float(
    x: np.ndarray, y: np.ndarray, order: np.ndarray, closed: bool = True
) -> float:
    """Euclidean length of ``order`` (numpy; the reference the kernels are checked against)."""
    if order.size < 2:
        return 0.0
    o = order if not closed else np.concatenate([order, order[:1]])
    return float(np.hypot(np.diff(x[o]), np.diff(y[o])).sum())


def path_length(points: np.ndarray, order: np.ndarray, closed: bool) -> float:
    """Euclidean length of the tour or path ``order`` through ``points`` (N, 2)."""
    return tour_length_float(points[:, 0], points[:, 1], np.asarray(order), closed)


@njit(cache=True)
def _improve_path_ends(x, y, neigh, path):
    """Shorten an open path by re-choosing its ends: prefix/suffix reversals (path 2-opt moves)."""
    n = path.shape[0]
    pos = np.empty(n, np.int64)
    for k in range(n):
        pos[path[k]] = k
    gain_total = 0.0
    improved = True
    while improved:
        improved = False
        for side in range(2):
            s = path[0] if side == 0 else path[n - 1]
            for k in range(neigh.shape[1]):
                c = neigh[s, k]
                if c < 0:
                    break
                p = pos[c]
                # new edge (s, c); the edge (c, c') towards s is removed and c' becomes the end
                if side == 0:
                    if p == 0 or p == 1:
                        continue
                    cp = path[p - 1]
                    gain = math.hypot(x[c] - x[cp], y[c] - y[cp]) - math.hypot(
                        x[c] - x[s], y[c] - y[s]
                    )
                    if gain > 1e-9:
                        a, b = 0, p - 1
                    else:
                        continue
                else:
                    if p == n - 1 or p == n - 2:
                        continue
                    cp = path[p + 1]
                    gain = math.hypot(x[c] - x[cp], y[c] - y[cp]) - math.hypot(
                        x[c] - x[s], y[c] - y[s]
                    )
                    if gain > 1e-9:
                        a, b = p + 1, n - 1
                    else:
                        continue
                while a < b:
                    ta = path[a]
                    tb = path[b]
                    path[a] = tb
                    pos[tb] = a
                    path[b] = ta
                    pos[ta] = b
                    a += 1
                    b -= 1
                gain_total += gain
                improved = True
                break
    return gain_total


def _seed_state(seed: int | np.random.Generator) -> np.ndarray:
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return np.array([int(rng.integers(1, 2**63 - 1))], dtype=np.uint64)


def _brute_force(points: np.ndarray) -> np.ndarray:
    n = points.shape[0]
    best = None
    best_len = math.inf
    for perm in itertools.permutations(range(1, n)):
        if perm[0] > perm[-1]:
            continue  # each cycle once per direction
        order = np.array((0, *perm), np.int64)
        length = path_length(points, order, True)
        if length < best_len - 1e-12:
            best, best_len = order, length
    assert best is not None
    return best


def warm_up(parallel: bool = True) -> float:
    """Load (or compile, on the very first run) the kernels; return the seconds it took so far.

    ``parallel=False`` skips the two-thread kick kernel, which only instances from
    ``_PARALLEL_MIN`` points use (its compile is a fifth of the engine's); it is loaded on the
    first call that needs it, still outside the time budget.
    """
    global _compile_seconds, _parallel_ready, _merge_ready, _PARALLEL_MIN
    t = time.perf_counter()
    pts = np.random.default_rng(0).random((40, 2))
    if _compile_seconds is None:
        _solve(pts, time_limit=None, seed=0, closed=False, max_kicks=20, progress=None, k=8)
        # the alpha-nearness kernels, which only clustered sets reach
        _construct.alpha_candidate_lists(pts, 8, ascent=2)
        _compile_seconds = time.perf_counter() - t
        t = time.perf_counter()
    if max(*_MERGE_RUNS.values(), _MERGE_RUNS_ALPHA) > 1 and not _merge_ready:
        # the crossover of merged runs (off by default), loaded outside the budget too
        t = time.perf_counter()
        order = hilbert_order(pts)
        _merge.partition_crossover(pts[:, 0].copy(), pts[:, 1].copy(), order, order[::-1])
        _merge_ready = True
        _compile_seconds += time.perf_counter() - t
        t = time.perf_counter()
    if parallel and not _parallel_ready:
        saved, _PARALLEL_MIN = _PARALLEL_MIN, 0
        try:
            _solve(pts, time_limit=None, seed=0, closed=True, max_kicks=20, progress=None, k=8)
        finally:
            _PARALLEL_MIN = saved
        _parallel_ready = True
        _compile_seconds += time.perf_counter() - t
    return _compile_seconds


def solve_native(
    points: np.ndarray,
    *,
    time_limit: float | None,
    seed: int | np.random.Generator,
    closed: bool,
    max_kicks: int | None,
    progress: Callable[[dict[str, Any]], None] | None,
    candidates: int = 8,
) -> TourResult:
    """Native engine (see :func:`tspbot.tour.solve_tour`); ``points`` already validated."""
    compile_s = warm_up(parallel=points.shape[0] >= _PARALLEL_MIN)
    res = _solve(
        points,
        time_limit=time_limit,
        seed=seed,
        closed=closed,
        max_kicks=max_kicks,
        progress=progress,
        k=candidates,
    )
    res.stats["compile_s"] = compile_s
    return res


def hilbert_order(points: np.ndarray, bits: int = 16) -> np.ndarray:
    """Order of ``points`` (N, 2) along a Hilbert curve over their bounding box.

    Returns an (N,) int64 permutation; ties (coincident cells) keep their input order.
    """
    n = points.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    lo = points.min(axis=0)
    ext = float((points.max(axis=0) - lo).max())
    side = 1 << bits
    # divide by the extent first: (side - 1) / ext overflows for a subnormal extent
    unit = (points - lo) / ext if ext > 0 else np.zeros_like(points)
    xi = np.minimum((unit[:, 0] * (side - 1)).astype(np.int64), side - 1)
    yi = np.minimum((unit[:, 1] * (side - 1)).astype(np.int64), side - 1)
    d = np.zeros(n, np.int64)
    s = side >> 1
    while s > 0:
        rx = (xi & s) > 0
        ry = (yi & s) > 0
        d += s * s * ((3 * rx.astype(np.int64)) ^ ry.astype(np.int64))
        # rotate the quadrant so the curve stays continuous
        flip = (~ry) & rx
        xi = np.where(flip, side - 1 - xi, xi)
        yi = np.where(flip, side - 1 - yi, yi)
        swap = ~ry
        xi, yi = np.where(swap, yi, xi), np.where(swap, xi, yi)
        s >>= 1
    return np.argsort(d, kind="stable").astype(np.int64)


@dataclass
class _Work:
    """The arrays the kernels share while one tour is improved (``tour``/``pos`` change in place)."""

    x: np.ndarray
    y: np.ndarray
    neigh: np.ndarray
    k2: int  # breadth of the second exchange
    tour: np.ndarray
    pos: np.ndarray
    q: np.ndarray
    inq: np.ndarray
    journal: np.ndarray
    state: np.ndarray

    def search(self, maxrev: int, nodes: np.ndarray | None = None) -> float:
        """Local search from ``nodes`` (default: every node, in tour order); return the gain."""
        for v in self.tour if nodes is None else nodes:
            ls._push(self.q, self.inq, self.state, v)
        return ls.local_search(
            self.x, self.y, self.neigh, self.k2, maxrev, self.tour, self.pos, self.q, self.inq,
            self.journal, self.state,
        )  # fmt: skip

    def clone(self) -> _Work:
        """A copy with its own tour, queue, journal and state (coordinates and lists shared)."""
        return _Work(
            self.x, self.y, self.neigh, self.k2, self.tour.copy(), self.pos.copy(), self.q.copy(),
            self.inq.copy(), self.journal.copy(), self.state.copy(),
        )  # fmt: skip


def _solve(
    points,
    *,
    time_limit,
    seed,
    closed,
    max_kicks,
    progress,
    k,
    maxrev_override=None,
    lk_depth=None,
    renumbered=False,
) -> TourResult:
    t0 = time.perf_counter()
    n = points.shape[0]
    stats: dict[str, Any] = {"backend": "native", "n": n}
    x = np.ascontiguousarray(points[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float64)
    if n <= 3:
        order = np.arange(n, dtype=np.int64)
        return _finish(points, x, y, order, closed, None, t0, stats)
    if n <= 8:
        order = _brute_force(points)
        return _finish(
            points, x, y, order, closed, _construct.candidate_lists(points, k), t0, stats
        )
    if not renumbered and _RENUMBER:
        # renumber the points along a Hilbert curve: neighbours in the plane get nearby ids, so the
        # kernels' random accesses to coordinates, positions and candidates stay in cache
        perm = hilbert_order(points)
        res = _solve(
            points[perm],
            time_limit=None
            if time_limit is None
            else max(0.0, time_limit - (time.perf_counter() - t0)),
            seed=seed,
            closed=closed,
            max_kicks=max_kicks,
            progress=progress,
            k=k,
            maxrev_override=maxrev_override,
            lk_depth=lk_depth,
            renumbered=True,
        )
        res.order = perm[res.order]
        res.seconds = time.perf_counter() - t0
        return res
    deadline = None if time_limit is None else t0 + time_limit
    neigh = _candidate_lists(points, k, stats)
    stats["candidates_s"] = time.perf_counter() - t0
    work = _start_tour(points, x, y, neigh, stats)
    t3 = time.perf_counter()
    kind = _instance_kind(x, y, neigh, n, stats.get("long_edge_share"))
    work.state[ls._DEPTH] = _LK_DEPTH[kind] if lk_depth is None else lk_depth
    maxrev = (
        max(5000, int(_MAXREV_FACTOR * math.sqrt(n)))
        if maxrev_override is None
        else maxrev_override
    )
    runs = _merge_runs(kind, n, stats.get("candidate_kind"))
    counters = _kick_runs(
        work,
        runs=runs,
        kind=kind,
        local=_kick_window(kind, stats.get("long_edge_share")),
        rng=_seed_state(seed),
        maxrev=maxrev,
        start=t3,
        deadline=deadline,
        max_kicks=max_kicks,
        progress=progress,
        t0=t0,
        stats=stats,
    )
    if maxrev < n and (counters[0] > 0):
        # kicks skipped long reversals: one unrestricted pass over every node
        work.search(n)
    t4 = time.perf_counter()
    stats["ils_s"] = t4 - t3
    stats["kicks"] = int(counters[0])
    stats["kicks_accepted"] = int(counters[1])
    stats["kicks_improved"] = int(counters[2])
    stats["kicks_undone"] = int(counters[3])
    stats["ils_length"] = tour_length_float(x, y, work.tour)
    stats["node_evaluations"] = int(work.state[ls._EVALS])
    stats["reversed_elements"] = int(work.state[ls._REVERSED])
    stats["lk_depth"] = int(work.state[ls._DEPTH])
    stats["max_reversal_in_kicks"] = int(maxrev)
    return _finish(points, x, y, work.tour, closed, neigh, t0, stats)


def _candidate_lists(points: np.ndarray, k: int, stats: dict[str, Any]) -> np.ndarray:
    """Candidate lists of the kind ``_CANDIDATES`` asks for; records which in ``stats``."""
    if _CANDIDATES == "auto":
        neigh, info = _construct.auto_candidate_lists(
            points, k, ascent=_ASCENT, clustered=_CLUSTERED, keep_nearest=_ALPHA_KEEP
        )
        stats["candidate_kind"] = info["kind"]
        stats["long_edge_share"] = info.get("long_edge_share")
    elif _CANDIDATES == "alpha":
        neigh = _construct.alpha_candidate_lists(
            points, k, ascent=_ASCENT, keep_nearest=_ALPHA_KEEP
        )
        stats["candidate_kind"] = "alpha"
    else:
        # the same lists as _construct.candidate_lists, with the clustered-set test for the schedule
        neigh, info = _construct.auto_candidate_lists(points, k, clustered=math.inf)
        stats["candidate_kind"] = "delaunay"
        stats["long_edge_share"] = info.get("long_edge_share")
    return neigh


def _start_tour(points, x, y, neigh, stats: dict[str, Any]) -> _Work:
    """Greedy-edge tour improved by a first local search (no kicks), with the kernels' arrays."""
    n = points.shape[0]
    t1 = time.perf_counter()
    order = _construct.greedy_tour(points, neigh)
    t2 = time.perf_counter()
    stats["construction_s"] = t2 - t1
    stats["greedy_length"] = tour_length_float(x, y, order)
    tour = order.astype(np.int64).copy()
    pos = np.empty(n, np.int64)
    pos[tour] = np.arange(n)
    state = np.zeros(ls.STATE_SIZE, np.int64)
    state[ls._DEPTH] = _LS_DEPTH
    state[ls._K3] = _BREADTH3
    state[ls._K4] = _BREADTH4
    state[ls._K5] = _BREADTH5
    # or-3opt helps large instances but trapped the kicks on small ones (docs/tour-tuning.md)
    state[ls._NO_OR3] = 1 if n < _OR3_MIN else 0
    work = _Work(
        x, y, neigh, min(_SECOND_LEVEL, neigh.shape[1]), tour, pos,
        np.empty(n, np.int64), np.zeros(n, np.uint8), np.empty((_JOURNAL_CAP, 2), np.int64), state,
    )  # fmt: skip
    # short reversals first (cheap on an array), then one unrestricted pass
    work.search(min(n, 1000))
    if n > 1000:
        work.search(n)
    stats["local_search_s"] = time.perf_counter() - t2
    stats["local_search_length"] = tour_length_float(x, y, tour)
    return work


def _instance_kind(x, y, neigh, n: int, long_edge_share: float | None) -> str:
    """The threshold schedule (and LK depth) of the instance: plateau, clustered, small or large.

    ``long_edge_share``: the clustered-set test of the candidate lists (None: not measured)."""
    if _construct.tie_share(x, y, neigh) >= _PLATEAU_TIES:
        return "plateau"
    if n < _LARGE_MIN:
        return "small"
    if long_edge_share is not None and long_edge_share >= _CLUSTERED_SCHEDULE:
        return "clustered"
    return "large"


def _kick_window(kind: str, long_edge_share: float | None) -> int:
    """The kicks' tour-order window: the schedule's, and the clustered one for every set that
    passes the clustered-set test, small ones included (their schedule stays "small")."""
    if kind == "small" and long_edge_share is not None and long_edge_share >= _CLUSTERED_SCHEDULE:
        return _LOCAL["clustered"]
    return _LOCAL[kind]


def _merge_runs(kind: str, n: int, candidate_kind: str | None) -> int:
    """How many independent kick runs to merge (1: a single run, no merge)."""
    if n < _MERGE_MIN:
        return 1
    runs = _MERGE_RUNS.get(kind, 1)
    if candidate_kind == "alpha" and n >= _MERGE_ALPHA_MIN:
        runs = max(runs, _MERGE_RUNS_ALPHA)
    return runs


def _kick_runs(
    work: _Work,
    *,
    runs: int,
    rng: np.ndarray,
    start: float,
    deadline: float | None,
    max_kicks: int | None,
    stats: dict[str, Any],
    **phase: Any,
) -> np.ndarray:
    """``runs`` independent kick phases from the tour in ``work``, the budget split evenly, merged
    by partition crossover into ``work`` (one run: just the phase). Returns the summed counters.

    Independent runs end in different local optima; where one run found the shorter path through a
    part of the plane, the crossover takes it, so the merged tour is never longer than the best run
    and usually shorter than one run given the whole budget (docs/tour-tuning.md).
    """
    if runs <= 1:
        return _kick_phase(
            work, rng=rng, start=start, deadline=deadline, max_kicks=max_kicks, stats=stats, **phase
        )
    n = work.tour.shape[0]
    seeds = np.random.default_rng(int(rng[0] % np.uint64(2**63))).integers(1, 2**63 - 1, runs)
    works = [work] + [work.clone() for _ in range(runs - 1)]
    counters = np.zeros(4, np.int64)
    lengths = []
    # the two crossovers and the repair took 0.3-0.9 s at 20k points (load 6-9): the last run
    # leaves about that time
    merge_s = 3e-5 * n
    for i, w in enumerate(works):
        run_rng = rng if i == 0 else np.array([seeds[i]], np.uint64)
        t = time.perf_counter()
        dl = None
        if deadline is not None:
            end = deadline - merge_s if i == runs - 1 else deadline
            dl = t + max(0.0, end - t) / (runs - i)
        mk = None if max_kicks is None else int(max_kicks) // runs + (i < int(max_kicks) % runs)
        counters += _kick_phase(
            w, rng=run_rng, start=t, deadline=dl, max_kicks=mk, stats=stats, counted=counters,
            **phase,
        )  # fmt: skip
        lengths.append(tour_length_float(w.x, w.y, w.tour))
    tm = time.perf_counter()
    best = int(np.argmin(lengths))
    child, length, parts_total = works[best].tour, lengths[best], 0
    for i, w in enumerate(works):
        if i == best:
            continue
        # the crossover's greedy choice depends on which tour is the base: try both, keep the shorter
        for a, b in ((child, w.tour), (w.tour, child)):
            c, _gain, parts = _merge.partition_crossover(work.x, work.y, a, b)
            lc = tour_length_float(work.x, work.y, c)
            if lc < length - 1e-12 * length:
                child, length, parts_total = c, lc, parts_total + parts
    gain_total = lengths[best] - length
    work.tour[:] = child  # may be works[0].tour itself
    work.pos[work.tour] = np.arange(n)
    work.search(phase["maxrev"])
    stats["merge_runs"] = runs
    stats["merge_run_lengths"] = lengths
    stats["merge_gain"] = gain_total
    stats["merge_parts"] = parts_total
    stats["merge_s"] = time.perf_counter() - tm
    stats["kick_s"] = time.perf_counter() - start
    return counters


def _kick_phase(
    work: _Work,
    *,
    kind: str,
    local: int,
    rng: np.ndarray,
    maxrev: int,
    start: float,
    deadline: float | None,
    max_kicks: int | None,
    progress,
    t0: float,
    stats: dict[str, Any],
    counted: np.ndarray | None = None,
) -> np.ndarray:
    """Iterated local search on ``work`` until ``max_kicks`` kicks are made or ``deadline``; the
    shortest tour of the phase is left in ``work``; ``local``: the kicks' tour-order window.
    Returns [kicks, accepted, improved, undone];
    ``counted``: the counters of earlier phases, added in progress reports."""
    n = work.tour.shape[0]
    state = work.state
    rev0 = int(state[ls._REVERSED])
    c3 = time.process_time()
    window = int(min(1000, n - 2))
    batch = _Batch(
        work.x, work.y, work.neigh, work.k2, maxrev, work.tour, work.pos, rng, window, work.q,
        work.inq, work.journal, state, np.zeros(4, np.int64), local,
    )  # fmt: skip
    keeper = _Best(work.tour, tour_length_float(work.x, work.y, work.tour))
    floor, top, lo, hi = _SCHEDULES[kind]
    floor *= _ACCEPT
    top *= _ACCEPT
    stats["accept_schedule"] = kind
    stats["accept_top"] = top
    stats["kick_window"] = batch.local
    stats.setdefault("accept_max", 0.0)  # largest tau used (relative to the kick's removed edges)

    def threshold(frac: float, kicks_per_node: float) -> float:
        # early kicks may lengthen the tour a little, which lets the search leave the basin of the
        # first local optimum; the end of the phase is pure descent
        tau = floor + (top - floor) * min(1.0, max(0.0, (kicks_per_node - lo) / (hi - lo)))
        return tau * max(0.0, 1.0 - frac / _ACCEPT_END)

    def kick_batch(tau: float, kicks: int) -> int:
        # one batch at threshold ``tau``, the shortest tour kept across it; returns kicks made
        keeper.before(tau > 0.0)
        stats["accept_max"] = max(stats["accept_max"], tau)
        done, gain = batch.run(kicks, tau)
        keeper.after(gain)
        return done

    if max_kicks is not None:
        total = left = int(max_kicks)
        while left > 0:
            thr = threshold(1.0 - left / max(total, 1), total / n)
            # smaller batches while accepting, so the shortest tour is caught more often
            left -= kick_batch(thr, min(left, 8192 if thr == 0.0 else 2048))
            _report(progress, batch.totals(), work.x, work.y, work.tour, t0, counted)
    elif deadline is not None:
        # reserve a little for untangling; batches sized to ~50 ms so the deadline is kept
        reserve = 0.05 + 2e-6 * n  # measured: the final pass and untangling take ~0.1 s at 100k
        span = max(deadline - reserve - start, 1e-9)
        chunk = 64
        while True:
            if time.perf_counter() + reserve >= deadline:
                break
            tc = time.perf_counter()
            # kicks per node the whole budget allows, at the rate measured so far
            done_kicks = int(batch.totals()[0])
            expect = done_kicks + (done_kicks / max(tc - start, 1e-9)) * (start + span - tc)
            frac = (tc - start) / span
            done = kick_batch(threshold(frac, expect / n if done_kicks else 0.0), chunk)
            dt = time.perf_counter() - tc
            per = max(dt / max(done, 1), 1e-7)
            budget = min(0.05, max(deadline - reserve - time.perf_counter(), 0.0))
            chunk = int(max(1, min(1 << 20, budget / per)))
            _report(progress, batch.totals(), work.x, work.y, work.tour, t0, counted)
    counters = batch.totals().copy()
    # added up over the runs of _kick_runs
    stats["kicks_restored"] = keeper.restore(work.pos) or stats.get("kicks_restored", False)
    stats["kick_s"] = time.perf_counter() - start
    stats["kick_cpu_s"] = stats.get("kick_cpu_s", 0.0) + time.process_time() - c3
    batch.merge_stats()
    stats["kick_reversed"] = stats.get("kick_reversed", 0) + int(state[ls._REVERSED]) - rev0
    stats["parallel_ranges"] = batch.threads
    return counters


class _Best:
    """Keeps the shortest tour of the kick phase once threshold accepting may lengthen the tour.

    The length is followed through the kernels' exact gain bookkeeping (no O(N) length per batch);
    the tour is copied only at batch boundaries where it is the shortest so far.
    """

    def __init__(self, tour: np.ndarray, length: float):
        self.tour = tour
        self.length = self.best = length
        self.saved: np.ndarray | None = None

    def before(self, accepting: bool) -> None:
        """Call before a batch; ``accepting``: whether the batch may keep lengthening kicks."""
        if accepting and self.saved is None:
            self.best = self.length
            self.saved = self.tour.copy()

    def after(self, gain: float) -> None:
        """Call after a batch with its total length decrease."""
        self.length -= gain
        if self.saved is not None and self.length < self.best:
            self.best = self.length
            self.saved = self.tour.copy()

    def restore(self, pos: np.ndarray) -> bool:
        """Put the shortest saved tour back if the current one is longer; return whether it did."""
        if self.saved is None or self.length <= self.best + 1e-9 * abs(self.best):
            return False
        self.tour[:] = self.saved
        pos[self.tour] = np.arange(self.tour.shape[0])
        self.length = self.best
        return True


class _Batch:
    """Runs kick batches: sequential below ``_PARALLEL_MIN`` points, else on ``_THREADS`` disjoint
    position ranges at once (their boundaries move every batch). The thread count is fixed, not the
    machine's, so the result depends only on the seed and the number of kicks."""

    def __init__(
        self, x, y, neigh, k2, maxrev, tour, pos, rng, window, q, inq, journal, state, counters,
        local,
    ):  # fmt: skip
        self.args = (x, y, neigh, k2, maxrev, tour, pos)
        self.local = int(local)  # tour-order window of a kick
        self.rng, self.window, self.q, self.inq = rng, window, q, inq
        self.journal, self.state, self.counters = journal, state, counters
        n = tour.shape[0]
        self.threads = _THREADS if n >= _PARALLEL_MIN else 1
        self.round = 0
        if self.threads > 1:
            t = self.threads
            seeds = np.random.default_rng(int(rng[0] % np.uint64(2**63))).integers(1, 2**63 - 1, t)
            self.rngs = seeds.astype(np.uint64).reshape(t, 1)
            self.qs = np.empty((t, n), np.int64)
            self.journals = np.empty((t, *journal.shape), np.int64)
            self.states = np.tile(state, (t, 1))
            self.states[:, ls._EVALS] = 0  # per-range counts, added to ``state`` at the end
            self.states[:, ls._REVERSED] = 0
            self.pcounters = np.zeros((t, 4), np.int64)

    def run(self, kicks: int, accept: float = 0.0) -> tuple[int, float]:
        """Run about ``kicks`` kicks in all, keeping those that lengthen the tour by at most
        ``accept`` times the mean length of the edges the kick removed; return how many were made
        (a multiple of the ranges) and the length decrease."""
        if self.threads == 1 or kicks < self.threads:
            gain = ls.ils(
                *self.args,
                self.rng,
                self.window,
                _WALK,
                _MINSEG,
                self.local,
                _TRIES,
                kicks,
                accept,
                self.q,
                self.inq,
                self.journal,
                self.state,
                self.counters,
            )
            return kicks, gain
        per = kicks // self.threads
        n = self.args[5].shape[0]
        # golden-ratio offsets: every part of the tour is away from a range boundary most rounds
        offset = int((self.round * 0.6180339887498949 % 1.0) * n)
        self.round += 1
        gain = ls.ils_parallel(
            *self.args,
            self.rngs,
            offset,
            self.local,
            _TRIES,
            per,
            accept,
            self.qs,
            self.inq,
            self.journals,
            self.states,
            self.pcounters,
        )
        return per * self.threads, gain

    def totals(self) -> np.ndarray:
        """Kick counters [kicks, accepted, improved, undone] over all ranges."""
        if self.threads == 1:
            return self.counters
        return self.counters + self.pcounters.sum(axis=0)

    def merge_stats(self) -> None:
        """Add the per-range evaluation counts to the main state (call once, at the end)."""
        if self.threads > 1:
            self.state[ls._EVALS] += self.states[:, ls._EVALS].sum()
            self.state[ls._REVERSED] += self.states[:, ls._REVERSED].sum()


def _report(progress, counters, x, y, tour, t0, counted=None) -> None:
    if progress is not None:
        progress(
            {
                "kicks": int(counters[0]) + (0 if counted is None else int(counted[0])),
                "length": tour_length_float(x, y, tour),
                "elapsed_s": time.perf_counter() - t0,
            }
        )


def _finish(points, x, y, tour, closed, neigh, t0, stats) -> TourResult:
    """Untangle, cut to a path when asked, and package the result."""
    n = tour.shape[0]
    tu = time.perf_counter()
    order = np.asarray(tour, dtype=np.int64).copy()
    fixes, remaining = (
        _crossings.untangle(x, y, order, True, _UNTANGLE_ROUNDS) if n >= 4 else (0, 0)
    )
    if not closed and n >= 2:
        # cut the longest edge, then let the path choose better ends
        nxt = np.roll(order, -1)
        cut = int(np.argmax(np.hypot(x[order] - x[nxt], y[order] - y[nxt])))
        order = np.roll(order, -(cut + 1))
        if neigh is not None and n >= 4:
            stats["path_end_gain"] = float(_improve_path_ends(x, y, neigh, order))
        if n >= 4:
            f2, remaining = _crossings.untangle(x, y, order, False, _UNTANGLE_ROUNDS)
            fixes += f2
    stats["crossings_fixed"] = int(fixes)
    stats["untangle_s"] = time.perf_counter() - tu
    length = tour_length_float(x, y, order, closed)
    return TourResult(
        order=order,
        length=length,
        closed=closed,
        crossings=int(remaining),
        seconds=time.perf_counter() - t0,
        stats=stats,
    )


def check_points(points: Any) -> np.ndarray:
    """Validate and convert points to a contiguous (N, 2) float64 array."""
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"points must be an (N, 2) array of numbers: {exc}") from exc
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ParameterError(f"points must have shape (N, 2), got {arr.shape}; pass x, y columns")
    if not np.all(np.isfinite(arr)):
        raise ParameterError("points contain NaN or infinite coordinates; remove them first")
    return np.ascontiguousarray(arr)
