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
from tspbot.tour import _construct, _crossings
from tspbot.tour import _local_search as ls

__all__ = ["TourResult", "path_length", "solve_native", "tour_length_float", "warm_up"]

_JOURNAL_CAP = 1 << 15
_SECOND_LEVEL = 5  # breadth of the second exchange of a sequential move
_UNTANGLE_ROUNDS = 200
_WALK = 0  # random-walk steps between kick cut points (0: window kicks only)
_MINSEG = 1  # shortest segment a kick moves
_LOCAL = 100  # tour-order window of a kick
_TRIES = 1  # random kicks sampled per kick; the least lengthening one is applied
_OR3_MIN = 5_000  # points from which the or-3opt move is used
_THREADS = 2  # disjoint tour ranges kicked in parallel (fixed, for determinism)
_PARALLEL_MIN = 5_000  # points from which the ranges run in parallel
# edges exchanged per sequential move during the kicks, by threshold schedule (see below). Depth 6
# against 3 (breadths 3, 2, 1), 10 s, medians of seeds 1-3 (same-run pairs): mona-lisa100K +0.176 %
# against +0.235 % (depth 5 +0.168 %, 8 +0.190 %), d18512 +0.207 % against +0.246 % (5: +0.219 %, 8:
# +0.206 %), ml10k +0.182 % against +0.204 %, ml1k at 2 s +0.022 % against +0.236 %, although the
# deeper search makes 25-45 % fewer kicks. Plateau sets keep depth 3: pla85900 at 6 kpn, depth 5
# gave +0.885 % against +0.706 % with their threshold of 4.0 (better only with a lower one, and at
# 30 s depth 6 with 2.0 gave +0.464 % against +0.514 %, within those sets' noise).
_LK_DEPTH = {"small": 6, "large": 6, "plateau": 3}
# breadths of the third, fourth and every later exchange (the second has _SECOND_LEVEL). (5, 3, 2)
# against (3, 2, 1), same-run pairs (seeds 1-3 unless said): mona-lisa100K at 10 s +0.159 / 0.156 /
# 0.155 % against +0.164 / 0.172 / 0.163 %, at 30 s +0.097 / 0.102 % against +0.110 / 0.108 %
# (seeds 1-2); d18512 at 30 s +0.144 / 0.127 / 0.127 % against +0.170 / 0.135 / 0.151 % ((2, 2, 1):
# +0.145 / 0.132 / 0.125 %); ml10k at 10 s +0.207 / 0.183 / 0.121 % against +0.192 / 0.255 / 0.208 %.
# A kick costs about 1.5 times as much, so the search makes fewer of them in the same time.
_BREADTH3 = 5
_BREADTH4 = 3
_BREADTH5 = 2
# threshold accepting: a kick is kept when it lengthens the tour by less than tau times the mean
# length of the four edges it removed (the local spacing), tau falling linearly to 0 at _ACCEPT_END
# of the kick phase (the end is pure descent). tau starts at a schedule's floor and grows to its top
# with the kicks per node the budget allows, between `from` and `full`; the schedule depends on the
# instance. Gaps below are TSPLIB gaps at a fixed number of kicks per node (kpn), means of seeds,
# against a floor of 0 (the rule before: no threshold below 8 kpn):
# - small, below 20k points, floor 0.5, top 1.0 from 8 to 25 kpn: at 10 kpn (seeds 1-3) d18512
#   +0.412 % against +0.461 %, ml10k +0.441 % against +0.576 %; at 4 kpn d18512 +0.564 % against
#   +0.625 %; ml10k at 3 kpn +0.792 % against +0.840 %. A floor of 1.0 was as good on average but
#   left one seed of d18512 at +0.84 % (4 kpn): too much noise for a short search. The top, 1.0:
#   at 30 s d18512 +0.164 %, ml10k +0.158 % (medians of seeds 1-3) against +0.186 % and +0.191 %
#   with the older mean-edge rule.
# - large stipple sets, from 20k points, floor 0.15, top 0.2 from 8 to 16 kpn: mona-lisa100K at
#   4 kpn (seeds 3-6) +0.233 % against +0.259 % (tau 0.05 / 0.08 / 0.12 / 0.2 / 0.35: +0.241 /
#   0.240 / 0.234 / 0.239 / 0.259 %), at 10 kpn (seeds 1-2) +0.169 % against +0.192 % (constant
#   0.15: +0.168 %), at 1.5 kpn +0.350 % against +0.354 %. The top, 0.2: at 25 kpn constant 0.15
#   gave +0.1185 % against +0.1189 % (0.12: +0.124 %), at 60 s +0.120 / +0.114 % against +0.113 /
#   +0.112 % (seeds 1 / 2, same-run pairs), so from 16 kpn the schedule is the one before.
# - plateau, grid-like sets whose nearest distances tie (pla*), constant 4.0: pla85900 at 6 kpn
#   (seeds 1-2) +0.706 % against +1.032 %, held-out pla33810 at 20 kpn +0.400 % against +0.484 %
#   (but at 10 s, medians of seeds 1-3, +0.506 % against +0.408 %: plateau sets are the noisiest
#   here); at 30 s the top of 4.0 gave +0.462 % against +0.689 %
#   with the mean-edge rule (seed 0), pla33810 +0.312 % against +0.487 %: such sets have wide
#   plateaus of equally long tours for the search to cross.
# The schedules were tuned with depth 3; at depth 6, a small-set top of 1.5 against 1.0 gave ml10k
# +0.127 / 0.122 / 0.131 / 0.146 % against +0.122 / 0.156 / 0.150 / 0.148 % and d18512 +0.140 /
# 0.153 % against +0.140 / 0.143 % (30 s, seeds 1-4 and 1-2): not clearly better, so 1.0 stays.
_ACCEPT = 1.0  # scales every schedule's floor and top (0: pure descent)
_SCHEDULES = {  # kind: (floor, top, kicks per node from which tau grows from floor to top, full)
    "small": (0.5, 1.0, 8.0, 25.0),
    "large": (0.15, 0.2, 8.0, 16.0),
    "plateau": (4.0, 4.0, 8.0, 25.0),
}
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
        ``kicks_restored`` (whether the shortest tour of the kick phase had to be put back),
        ``candidate_kind`` (``"delaunay"`` or ``"alpha"``) and ``long_edge_share`` (the clustered-set
        test, see ``_construct.auto_candidate_lists``),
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
    global _compile_seconds, _parallel_ready, _PARALLEL_MIN
    t = time.perf_counter()
    pts = np.random.default_rng(0).random((40, 2))
    if _compile_seconds is None:
        _solve(pts, time_limit=None, seed=0, closed=False, max_kicks=20, progress=None, k=8)
        # the alpha-nearness kernels, which only clustered sets reach
        _construct.alpha_candidate_lists(pts, 8, ascent=2)
        _compile_seconds = time.perf_counter() - t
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
        neigh = _construct.candidate_lists(points, k)
        stats["candidate_kind"] = "delaunay"
    t1 = time.perf_counter()
    stats["candidates_s"] = t1 - t0
    order = _construct.greedy_tour(points, neigh)
    t2 = time.perf_counter()
    stats["construction_s"] = t2 - t1
    stats["greedy_length"] = tour_length_float(x, y, order)

    tour = order.astype(np.int64).copy()
    pos = np.empty(n, np.int64)
    pos[tour] = np.arange(n)
    q = np.empty(n, np.int64)
    inq = np.zeros(n, np.uint8)
    journal = np.empty((_JOURNAL_CAP, 2), np.int64)
    state = np.zeros(ls.STATE_SIZE, np.int64)
    state[ls._DEPTH] = _LS_DEPTH
    state[ls._K3] = _BREADTH3
    state[ls._K4] = _BREADTH4
    state[ls._K5] = _BREADTH5
    # or-3opt helps large instances but trapped the kicks on ml1k (+0.3 % vs +0.007 % measured)
    state[ls._NO_OR3] = 1 if n < _OR3_MIN else 0
    for v in tour:  # queue every node, in tour order
        ls._push(q, inq, state, v)
    k2 = min(_SECOND_LEVEL, neigh.shape[1])
    # short reversals first (cheap on an array), then one unrestricted pass
    ls.local_search(x, y, neigh, k2, min(n, 1000), tour, pos, q, inq, journal, state)
    if n > 1000:
        for v in tour:
            ls._push(q, inq, state, v)
        ls.local_search(x, y, neigh, k2, n, tour, pos, q, inq, journal, state)
    t3 = time.perf_counter()
    stats["local_search_s"] = t3 - t2
    stats["local_search_length"] = tour_length_float(x, y, tour)

    rng = _seed_state(seed)
    if _construct.tie_share(x, y, neigh) >= _PLATEAU_TIES:
        kind = "plateau"
    else:
        kind = "small" if n < _LARGE_MIN else "large"
    state[ls._DEPTH] = _LK_DEPTH[kind] if lk_depth is None else lk_depth
    rev0 = int(state[ls._REVERSED])
    c3 = time.process_time()
    counters = np.zeros(4, np.int64)
    window = int(min(1000, n - 2))
    maxrev = (
        max(5000, int(_MAXREV_FACTOR * math.sqrt(n)))
        if maxrev_override is None
        else maxrev_override
    )
    chunk = 64
    batch = _Batch(
        x, y, neigh, k2, maxrev, tour, pos, rng, window, q, inq, journal, state, counters
    )
    keeper = _Best(tour, stats["local_search_length"])
    floor, top, lo, hi = _SCHEDULES[kind]
    floor *= _ACCEPT
    top *= _ACCEPT
    stats["accept_schedule"] = kind
    stats["accept_top"] = top
    stats["accept_max"] = 0.0  # largest tau used (relative to the kick's removed edges)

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
            _report(progress, batch.totals(), x, y, tour, t0)
    elif deadline is not None:
        # reserve a little for untangling; batches sized to ~50 ms so the deadline is kept
        reserve = 0.05 + 2e-6 * n  # measured: the final pass and untangling take ~0.1 s at 100k
        span = max(deadline - reserve - t3, 1e-9)
        while True:
            if time.perf_counter() + reserve >= deadline:
                break
            tc = time.perf_counter()
            # kicks per node the whole budget allows, at the rate measured so far
            done_kicks = int(batch.totals()[0])
            expect = done_kicks + (done_kicks / max(tc - t3, 1e-9)) * (t3 + span - tc)
            done = kick_batch(threshold((tc - t3) / span, expect / n if done_kicks else 0.0), chunk)
            dt = time.perf_counter() - tc
            per = max(dt / max(done, 1), 1e-7)
            budget = min(0.05, max(deadline - reserve - time.perf_counter(), 0.0))
            chunk = int(max(1, min(1 << 20, budget / per)))
            _report(progress, batch.totals(), x, y, tour, t0)
    counters = batch.totals()
    stats["kicks_restored"] = keeper.restore(pos)
    stats["kick_s"] = time.perf_counter() - t3
    stats["kick_cpu_s"] = time.process_time() - c3
    batch.merge_stats()
    stats["kick_reversed"] = int(state[ls._REVERSED]) - rev0
    stats["parallel_ranges"] = batch.threads
    if maxrev < n and (counters[0] > 0):
        # kicks skipped long reversals: one unrestricted pass over every node
        for v in tour:
            ls._push(q, inq, state, v)
        ls.local_search(x, y, neigh, k2, n, tour, pos, q, inq, journal, state)
    t4 = time.perf_counter()
    stats["ils_s"] = t4 - t3
    stats["kicks"] = int(counters[0])
    stats["kicks_accepted"] = int(counters[1])
    stats["kicks_improved"] = int(counters[2])
    stats["kicks_undone"] = int(counters[3])
    stats["ils_length"] = tour_length_float(x, y, tour)
    stats["node_evaluations"] = int(state[ls._EVALS])
    stats["reversed_elements"] = int(state[ls._REVERSED])
    stats["lk_depth"] = int(state[ls._DEPTH])
    stats["max_reversal_in_kicks"] = int(maxrev)
    return _finish(points, x, y, tour, closed, neigh, t0, stats)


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
        self, x, y, neigh, k2, maxrev, tour, pos, rng, window, q, inq, journal, state, counters
    ):
        self.args = (x, y, neigh, k2, maxrev, tour, pos)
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
            self.journals = np.empty((t,) + journal.shape, np.int64)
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
                _LOCAL,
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
            _LOCAL,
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


def _report(progress, counters, x, y, tour, t0) -> None:
    if progress is not None:
        progress(
            {
                "kicks": int(counters[0]),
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
