"""Compiled local search on an array tour: 2-opt, Or-opt, sequential k-opt and segment kicks.

The tour is an array ``tour`` (position -> node) with its inverse ``pos`` (node -> position). Every
change is a reversal of a circular range of positions; the shorter side is reversed, which gives the
same cyclic tour (possibly read the other way round), so every move below is written in terms of node
identities and re-reads the orientation when it is applied.

Reversals may be recorded in a journal so that an iterated-local-search step (kick + repair) can be
undone exactly when it made the tour longer.

Moves tried from a node ``t1`` (both tour directions), first improvement:

* 2-opt over the candidate neighbours of ``t2``;
* sequential moves of up to ``state[_DEPTH]`` exchanged edges (Lin-Kernighan steps, each a 2-opt
  move that keeps t1): when the 2-opt closing is not improving but the partial gain stays positive,
  the next exchanges are searched depth-first in the virtual tour after the first reversals,
  without applying them (see :func:`_sequential`), so a failed search costs no reversal;
* or-3opt: the other choice of ``t4`` (which alone would split the tour) closes ``t2..t3`` into a
  cycle, and a third exchange inside that segment reconnects it, either swapping two adjacent
  segments (pure segment insertion, any length) or reversing both in place;
* Or-opt: the segment of 1-3 nodes starting at ``t1`` is moved, in either orientation, next to a
  candidate neighbour of ``t1``.

``k2max`` is the breadth of the second exchange (0: no 3-opt, -1: plain 2-opt only, the benchmark
baseline); ``maxrev`` skips moves whose reversals would be longer (array reversals cost O(length),
so the kick phase keeps them short and a final unrestricted pass picks up what was skipped).

Don't-look bits are a FIFO queue of nodes whose surroundings changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

EPS = 1e-9  # minimum gain (coordinate units) that counts as an improvement

# layout of the small int64 state vector shared by the kernels
_Q_HEAD, _Q_COUNT, _J_COUNT, _J_OVERFLOW, _J_ON, _REVERSED, _DEPTH, _EVALS = 0, 1, 2, 3, 4, 5, 6, 7
# range mode (parallel kicks): moves confined to positions lo .. lo + len - 1 (len 0: whole tour)
_LO, _LEN = 8, 9
_NO_OR3 = 10  # 1: skip the or-3opt move
_K3, _K4, _K5 = 11, 12, 13  # breadths of the third, fourth and every later exchange
STATE_SIZE = 14


@njit(cache=True, inline="always")
def _dist(x, y, a, b):
    dx = x[a] - x[b]
    dy = y[a] - y[b]
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, inline="always")
def _succ(tour, pos, a):
    n = tour.shape[0]
    p = pos[a] + 1
    if p == n:
        p = 0
    return tour[p]


@njit(cache=True, inline="always")
def _pred(tour, pos, a):
    p = pos[a] - 1
    if p < 0:
        p = tour.shape[0] - 1
    return tour[p]


@njit(cache=True, inline="always")
def _ok(pos, state, a):
    """In range mode, whether node ``a`` lies strictly inside the range (its neighbours too)."""
    ln = state[_LEN]
    if ln == 0:
        return True
    n = pos.shape[0]
    r = pos[a] - state[_LO]
    if r < 0:
        r += n
    return 1 <= r <= ln - 2


@njit(cache=True)
def rev_range(tour, pos, start, length):
    """Reverse ``length`` consecutive positions starting at ``start`` (circular), in place."""
    n = tour.shape[0]
    a = start
    b = start + length - 1
    if b >= n:
        b -= n
    for _ in range(length // 2):
        ta = tour[a]
        tb = tour[b]
        tour[a] = tb
        pos[tb] = a
        tour[b] = ta
        pos[ta] = b
        a += 1
        if a == n:
            a = 0
        b -= 1
        if b < 0:
            b = n - 1


@njit(cache=True)
def _journal(journal, state, start, length):
    if state[_J_ON] == 0:
        return
    k = state[_J_COUNT]
    if k < journal.shape[0]:
        journal[k, 0] = start
        journal[k, 1] = length
        state[_J_COUNT] = k + 1
    else:
        state[_J_OVERFLOW] = 1


@njit(cache=True)
def reverse_path(tour, pos, i, j, journal, state):
    """Reverse the forward range of positions ``i..j`` or its complement, whichever is shorter."""
    n = tour.shape[0]
    length = j - i
    if length < 0:
        length += n
    length += 1
    ln = state[_LEN]
    if ln > 0:
        # range mode: reverse the side that lies inside the range, never touch the rest
        ri = i - state[_LO]
        if ri < 0:
            ri += n
        rj = j - state[_LO]
        if rj < 0:
            rj += n
        if ri > rj:
            i = j + 1
            if i == n:
                i = 0
            length = n - length
    elif 2 * length > n:
        i = j + 1
        if i == n:
            i = 0
        length = n - length
    if length > 1:
        rev_range(tour, pos, i, length)
        state[_REVERSED] += length
        _journal(journal, state, i, length)


@njit(cache=True)
def undo_journal(tour, pos, journal, state):
    """Undo every recorded reversal (newest first) and clear the journal."""
    for k in range(state[_J_COUNT] - 1, -1, -1):
        rev_range(tour, pos, journal[k, 0], journal[k, 1])
    state[_J_COUNT] = 0


@njit(cache=True)
def move_2opt(tour, pos, t1, t2, t3, t4, journal, state):
    """Remove edges (t1, t2), (t3, t4); add (t2, t3), (t1, t4). Needs t4 on t3's side towards t1."""
    if _succ(tour, pos, t1) == t2:
        reverse_path(tour, pos, pos[t2], pos[t4], journal, state)
    else:
        reverse_path(tour, pos, pos[t4], pos[t2], journal, state)


@njit(cache=True)
def _push(q, inq, state, a):
    if inq[a] == 0:
        n = q.shape[0]
        k = state[_Q_HEAD] + state[_Q_COUNT]
        if k >= n:
            k -= n
        q[k] = a
        state[_Q_COUNT] += 1
        inq[a] = 1


@njit(cache=True)
def _pop(q, inq, state):
    n = q.shape[0]
    a = q[state[_Q_HEAD]]
    state[_Q_HEAD] += 1
    if state[_Q_HEAD] == n:
        state[_Q_HEAD] = 0
    state[_Q_COUNT] -= 1
    inq[a] = 0
    return a


@njit(cache=True)
def _apply_oropt(tour, pos, a, sf, sl, b, c, e, fwd, journal, state):
    """Move segment sf..sl (between a and b, read in direction ``fwd``) into edge (c, e).

    Result: edges (a, b), (c, sf), (e, sl), built from two or three valid 2-opt moves.
    """
    # orient the insertion edge as (u, v) with v following u in the reading direction
    nxt_c = _succ(tour, pos, c) if fwd else _pred(tour, pos, c)
    if nxt_c == e:
        u, v = c, e
    else:
        u, v = e, c
    mirrored = v == a
    if mirrored:
        # read the other way round so that the insertion edge lies after the segment
        a, b = b, a
        sf, sl = sl, sf
        u, v = v, u
    # a sf..sl b .. u v  ->  a u..b sl..sf v  ->  a b..u sl..sf v
    move_2opt(tour, pos, a, sf, v, u, journal, state)
    if u != b:
        move_2opt(tour, pos, a, u, sl, b, journal, state)
    # u now touches sl; c must touch the original first node (sl after mirroring)
    if (u == c) != mirrored:
        move_2opt(tour, pos, u, sl, v, sf, journal, state)


@njit(cache=True, inline="always")
def _refl(v, e):
    """Offset ``v`` after reversing the virtual offsets 1..e (offset 0 is t1, never moved)."""
    if 1 <= v <= e:
        return e + 1 - v
    return v


@njit(cache=True, inline="always")
def _roff(pos, p1, fwd, n, a):
    """Offset of node ``a`` from position ``p1`` (any base) in the reading direction."""
    return (pos[a] - p1) % n if fwd else (p1 - pos[a]) % n


@njit(cache=True, inline="always")
def _at(tour, p1, fwd, n, r):
    """Node at offset ``r`` from position ``p1`` in the reading direction."""
    return tour[(p1 + r) % n] if fwd else tour[(p1 - r) % n]


@njit(cache=True)
def _sequential(
    x,
    y,
    neigh,
    k2max,
    maxrev,
    tour,
    pos,
    t1,
    t2,
    t3,
    t4,
    fwd,
    g,
    e1,
    wi,
    wg,
    q,
    inq,
    journal,
    state,
):
    """Exchanges 2.. of a sequential move after the first, (t1 t2)(t4 t3) -> (t2 t3)(t4 t1).

    Each exchange is a 2-opt move that keeps t1: the node ``last`` after t1 gets a candidate ``c``
    and the node ``d`` before ``c`` becomes the new ``last``. The moves are not applied while they
    are searched: the tour after k of them is the real one with the virtual offsets 1..e_1, then
    1..e_2, ... reversed in turn, so a virtual neighbour costs k reflections and nothing is undone.
    Depth-first up to ``state[_DEPTH]`` exchanged edges, with breadth ``k2max`` for the second
    exchange, ``state[_K3]``, ``state[_K4]`` for the next two and ``state[_K5]`` later; the first
    closing with a gain is applied and its gain returned (0: none). ``wi`` (L, 4) and ``wg`` (L,)
    are scratch; row j of ``wi`` holds level j's ``last``, the end of the reflection the step into
    level j made, the candidate ``c`` whose cut made ``last``, and the next candidate index to try;
    ``wg[j]`` is the level's partial gain.
    """
    n = tour.shape[0]
    levels = min(state[_DEPTH] - 2, wi.shape[0] - 1)  # a closing writes the row after the last
    p1 = pos[t1]
    lv = 0
    wi[0, 0] = t4
    wi[0, 3] = 0
    wg[0] = g
    ends = wi[:, 1]  # ends[j]: the reflection in effect from level j on
    ends[0] = e1
    while lv >= 0:
        cut = t3 if lv == 0 else wi[lv, 2]  # ``last`` was cut from it: never re-add that edge
        if lv == 0:
            breadth = k2max
        else:
            breadth = state[_K3] if lv == 1 else (state[_K4] if lv == 2 else state[_K5])
        k = wi[lv, 3]
        last = wi[lv, 0]
        found = False
        while k < breadth:
            c = neigh[last, k]
            k += 1
            if c < 0:
                break
            gc = wg[lv] - _dist(x, y, last, c)
            if gc <= EPS:
                break
            if c == cut or not _ok(pos, state, c):
                continue
            v = _roff(pos, p1, fwd, n, c)
            for j in range(lv + 1):
                v = _refl(v, ends[j])
            if v < 3:
                continue  # t1, last itself, or last's virtual successor
            e = v - 1
            if min(e, n - e) > maxrev:
                continue
            r = e
            for j in range(lv, -1, -1):
                r = _refl(r, ends[j])
            d = _at(tour, p1, fwd, n, r)
            if not _ok(pos, state, d):
                continue
            # the removed edge (c, d) must not be one this move added
            if (c == t2 and d == t3) or (c == t3 and d == t2):
                continue
            added = False
            for j in range(lv):
                a0 = wi[j, 0]
                a1 = wi[j + 1, 2]
                if (c == a0 and d == a1) or (c == a1 and d == a0):
                    added = True
                    break
            if added:
                continue
            gd = gc + _dist(x, y, c, d)
            gain = gd - _dist(x, y, d, t1)
            if gain > EPS:
                wi[lv + 1, 2] = c
                wi[lv + 1, 0] = d
                move_2opt(tour, pos, t1, t2, t3, t4, journal, state)
                _push(q, inq, state, t1)
                _push(q, inq, state, t2)
                _push(q, inq, state, t3)
                _push(q, inq, state, t4)
                for j in range(lv + 1):
                    cj = wi[j + 1, 2]
                    dj = wi[j + 1, 0]
                    move_2opt(tour, pos, t1, wi[j, 0], cj, dj, journal, state)
                    _push(q, inq, state, cj)
                    _push(q, inq, state, dj)
                return gain
            if lv + 1 < levels:
                found = True
                wi[lv, 3] = k
                wi[lv + 1, 0] = d
                wi[lv + 1, 2] = c
                wi[lv + 1, 3] = 0
                ends[lv + 1] = e
                wg[lv + 1] = gd
                lv += 1
                break
        if not found:
            lv -= 1
    return 0.0


@njit(cache=True)
def improve_node(x, y, neigh, k2max, maxrev, tour, pos, t1, wi, wg, q, inq, journal, state):
    """Try to improve the tour around ``t1``; apply the first improving move and return its gain."""
    n = tour.shape[0]
    kmax = neigh.shape[1]
    if not _ok(pos, state, t1):
        return 0.0
    for direction in range(2):
        fwd = direction == 0
        t2 = _succ(tour, pos, t1) if fwd else _pred(tour, pos, t1)
        if not _ok(pos, state, t2):
            continue
        d12 = _dist(x, y, t1, t2)
        for k in range(kmax):
            t3 = neigh[t2, k]
            if t3 < 0:
                break
            g1 = d12 - _dist(x, y, t2, t3)
            if g1 <= EPS:
                break
            if not _ok(pos, state, t3):
                continue
            t4 = _pred(tour, pos, t3) if fwd else _succ(tour, pos, t3)
            if t3 == t1 or t4 == t2 or not _ok(pos, state, t4):
                continue
            d34 = _dist(x, y, t3, t4)
            gain = g1 + d34 - _dist(x, y, t4, t1)
            p2 = pos[t2]
            seglen = _roff(pos, p2, fwd, n, t4)
            if min(seglen + 1, n - seglen - 1) > maxrev:
                continue  # too long a reversal for this phase
            if gain > EPS:
                move_2opt(tour, pos, t1, t2, t3, t4, journal, state)
                _push(q, inq, state, t1)
                _push(q, inq, state, t2)
                _push(q, inq, state, t3)
                _push(q, inq, state, t4)
                return gain
            if n < 8 or k2max <= 0:
                continue
            # deeper exchanges in the virtual tour where t2..t4 is reversed (t4 follows t1)
            gain = _sequential(
                x,
                y,
                neigh,
                k2max,
                maxrev,
                tour,
                pos,
                t1,
                t2,
                t3,
                t4,
                fwd,
                g1 + d34,
                seglen + 1,
                wi,
                wg,
                q,
                inq,
                journal,
                state,
            )
            if gain > 0.0:
                return gain
            # the other choice of t4 (after t3) closes t2..t3 into a cycle; a third exchange
            # (t5, t6) inside that segment reconnects it: segment swap or double reversal (or-3opt)
            u4 = _succ(tour, pos, t3) if fwd else _pred(tour, pos, t3)
            if state[_NO_OR3] != 0 or u4 == t1 or not _ok(pos, state, u4):
                continue
            off3 = seglen + 1
            gu = g1 + _dist(x, y, t3, u4)
            for kk in range(k2max):
                t5 = neigh[u4, kk]
                if t5 < 0:
                    break
                g2 = gu - _dist(x, y, u4, t5)
                if g2 <= EPS:
                    break
                off5 = _roff(pos, p2, fwd, n, t5)
                if off5 > off3 or not _ok(pos, state, t5):
                    continue  # t5 must lie in t2..t3
                for side in range(2):
                    after = side == 0
                    if after:
                        if t5 == t3:
                            continue
                        t6 = _succ(tour, pos, t5) if fwd else _pred(tour, pos, t5)
                    else:
                        if t5 == t2:
                            continue
                        t6 = _pred(tour, pos, t5) if fwd else _succ(tour, pos, t5)
                    if not _ok(pos, state, t6):
                        continue
                    gain = g2 + _dist(x, y, t5, t6) - _dist(x, y, t6, t1)
                    if gain > EPS:
                        if after:
                            # t1 [t2..t5][t6..t3] u4 -> t1 [t6..t3][t2..t5] u4
                            move_2opt(tour, pos, t1, t2, u4, t3, journal, state)
                            move_2opt(tour, pos, t1, t3, t5, t6, journal, state)
                            move_2opt(tour, pos, t3, t5, u4, t2, journal, state)
                        else:
                            # t1 [t2..t6][t5..t3] u4 -> t1 [t6..t2][t3..t5] u4
                            move_2opt(tour, pos, t1, t2, t5, t6, journal, state)
                            move_2opt(tour, pos, t2, t5, u4, t3, journal, state)
                        _push(q, inq, state, t1)
                        _push(q, inq, state, t2)
                        _push(q, inq, state, t3)
                        _push(q, inq, state, u4)
                        _push(q, inq, state, t5)
                        _push(q, inq, state, t6)
                        return gain
    if k2max < 0:
        return 0.0  # plain 2-opt (the benchmark baseline)
    # Or-opt: move the segment of 1..3 nodes that starts at t1
    for direction in range(2):
        fwd = direction == 0
        sf = t1
        sl = t1
        for seg in range(1, 4):
            if seg > 1:
                sl = _succ(tour, pos, sl) if fwd else _pred(tour, pos, sl)
            if n < seg + 4 or not _ok(pos, state, sl):
                break
            a = _pred(tour, pos, sf) if fwd else _succ(tour, pos, sf)
            b = _succ(tour, pos, sl) if fwd else _pred(tour, pos, sl)
            if not (_ok(pos, state, a) and _ok(pos, state, b)):
                break
            g0 = _dist(x, y, a, sf) + _dist(x, y, sl, b) - _dist(x, y, a, b)
            if g0 <= EPS:
                continue
            ps = pos[sf]
            for k in range(kmax):
                c = neigh[sf, k]
                if c < 0:
                    break
                dcs = _dist(x, y, c, sf)
                if dcs >= g0 - EPS:
                    break
                offc = _roff(pos, ps, fwd, n, c)
                if offc < seg or not _ok(pos, state, c):
                    continue  # inside the segment (or outside the range)
                if min(offc, n - offc) > maxrev:
                    continue
                for side in range(2):
                    e = _succ(tour, pos, c) if side == 0 else _pred(tour, pos, c)
                    if not _ok(pos, state, e):
                        continue
                    offe = _roff(pos, ps, fwd, n, e)
                    if offe < seg:
                        continue
                    if (c == a and e == b) or (c == b and e == a):
                        continue
                    delta = g0 + _dist(x, y, c, e) - dcs - _dist(x, y, e, sl)
                    if delta > EPS:
                        _apply_oropt(tour, pos, a, sf, sl, b, c, e, fwd, journal, state)
                        _push(q, inq, state, a)
                        _push(q, inq, state, b)
                        _push(q, inq, state, c)
                        _push(q, inq, state, e)
                        _push(q, inq, state, sf)
                        _push(q, inq, state, sl)
                        return delta
    return 0.0


@njit(cache=True)
def local_search(x, y, neigh, k2max, maxrev, tour, pos, q, inq, journal, state):
    """Process the queue until it is empty; return the total gain (length decrease)."""
    total = 0.0
    wi = np.empty((16, 4), np.int64)  # scratch of the sequential move search
    wg = np.empty(16)
    while state[_Q_COUNT] > 0:
        t1 = _pop(q, inq, state)
        state[_EVALS] += 1
        g = improve_node(x, y, neigh, k2max, maxrev, tour, pos, t1, wi, wg, q, inq, journal, state)
        if g > 0.0:
            total += g
            _push(q, inq, state, t1)
    return total


@njit(cache=True)
def _rand(rng):
    # xorshift64*: a tiny, fully deterministic generator whose state lives in rng[0]
    s = rng[0]
    s ^= s >> np.uint64(12)
    s ^= s << np.uint64(25)
    s ^= s >> np.uint64(27)
    rng[0] = s
    return s * np.uint64(2685821657736338717)


@njit(cache=True)
def _randint(rng, m):
    return np.int64((_rand(rng) >> np.uint64(11)) % np.uint64(m))


@njit(cache=True)
def _kick_delta(x, y, tour, base, offs):
    """Length change of the double bridge at ``offs`` after ``base``, and the removed edges' length."""
    n = tour.shape[0]
    p0 = (base + offs[0]) % n
    a1 = tour[p0]
    a2 = tour[(p0 + 1) % n]
    b1 = tour[(base + offs[1]) % n]
    b2 = tour[(base + offs[1] + 1) % n]
    c1 = tour[(base + offs[2]) % n]
    c2 = tour[(base + offs[2] + 1) % n]
    d1 = tour[(base + offs[3]) % n]
    d2 = tour[(base + offs[3] + 1) % n]
    ra = _dist(x, y, a1, a2)
    rb = _dist(x, y, b1, b2)
    rc = _dist(x, y, c1, c2)
    rd = _dist(x, y, d1, d2)
    delta = (
        (_dist(x, y, a1, c2) + _dist(x, y, d1, b2) + _dist(x, y, c1, a2) + _dist(x, y, b1, d2))
        - ra
        - rb
        - rc
        - rd
    )
    return delta, ra + rb + rc + rd


@njit(cache=True)
def segment_kick(
    x, y, neigh, tour, pos, rng, window, walk, minseg, local, tries, q, inq, journal, state
):
    """Apply a local double-bridge kick and queue its 8 endpoints.

    Returns ``(increase, removed)``: the length increase and the total length of the 4 removed edges.

    The segments ``S1 S2 S3`` between four cut points become ``S3 S2 S1`` (a double bridge: 4 edges
    change, no single 2-opt or 3-opt move undoes it). With ``walk > 0`` the cut points come from
    random walks of ``walk`` steps in the candidate graph from a random node (close in the plane),
    kept when the segments have at least ``minseg`` nodes and span at most ``window`` positions.
    Otherwise (the default) the cuts are random positions within ``local`` positions after a random
    node; ``tries > 1`` samples several such kicks and applies the least lengthening one.
    """
    n = tour.shape[0]
    if state[_LEN] > 0:
        # range mode: the whole kick (cut edges included) stays inside the range
        span = min(local, state[_LEN] - 3)
        base = (state[_LO] + _randint(rng, state[_LEN] - span - 2)) % n
        v = tour[base]
        walk = 0
    else:
        v = _randint(rng, n)
        base = pos[v]
    kw = min(neigh.shape[1], 5)
    offs = np.empty(4, np.int64)
    ok = False
    for _attempt in range(8 if walk > 0 else 0):
        offs[0] = 0
        w = v
        for j in range(1, 4):
            for _step in range(walk):
                w2 = neigh[w, _randint(rng, kw)]
                if w2 >= 0:
                    w = w2
            o = pos[w] - base
            if o > n // 2:
                o -= n
            elif o < -(n // 2):
                o += n
            offs[j] = o
        offs.sort()
        if (
            offs[0] + minseg <= offs[1]
            and offs[1] + minseg <= offs[2]
            and offs[2] + minseg <= offs[3]
            and offs[3] - offs[0] <= window
        ):
            ok = True
            break
    if not ok:
        # window kicks: sample a few, keep the one that lengthens the tour least
        span = min(local, n - 2) if state[_LEN] == 0 else min(local, state[_LEN] - 3)
        best = np.inf
        cand = np.empty(4, np.int64)
        for _t in range(tries):
            while True:
                cand[0] = 0
                cand[1] = 1 + _randint(rng, span)
                cand[2] = 1 + _randint(rng, span)
                cand[3] = 1 + _randint(rng, span)
                cand.sort()
                if cand[0] < cand[1] and cand[1] < cand[2] and cand[2] < cand[3]:
                    break
            dlt, _ = _kick_delta(x, y, tour, base, cand)
            if dlt < best:
                best = dlt
                offs[:] = cand
    p0 = (base + offs[0]) % n
    l1 = offs[1] - offs[0]
    l2 = offs[2] - offs[1]
    l3 = offs[3] - offs[2]
    a1 = tour[p0]
    a2 = tour[(p0 + 1) % n]
    b1 = tour[(p0 + l1) % n]
    b2 = tour[(p0 + l1 + 1) % n]
    c1 = tour[(p0 + l1 + l2) % n]
    c2 = tour[(p0 + l1 + l2 + 1) % n]
    d1 = tour[(p0 + l1 + l2 + l3) % n]
    d2 = tour[(p0 + l1 + l2 + l3 + 1) % n]
    delta, removed = _kick_delta(x, y, tour, base, offs)
    start = (p0 + 1) % n
    total = l1 + l2 + l3
    rev_range(tour, pos, start, total)
    _journal(journal, state, start, total)
    for s, ln in ((start, l3), ((start + l3) % n, l2), ((start + l3 + l2) % n, l1)):
        if ln > 1:
            rev_range(tour, pos, s, ln)
            _journal(journal, state, s, ln)
    for node in (a1, a2, b1, b2, c1, c2, d1, d2):
        _push(q, inq, state, node)
    return delta, removed


@njit(cache=True)
def ils(
    x,
    y,
    neigh,
    k2max,
    maxrev,
    tour,
    pos,
    rng,
    window,
    walk,
    minseg,
    local,
    tries,
    n_kicks,
    accept,
    q,
    inq,
    journal,
    state,
    counters,
):
    """Run ``n_kicks`` kick + repair steps, keeping each unless it made the tour longer by more than
    ``accept`` times the mean length of the four edges the kick removed (the local spacing; 0: keep
    only steps that do not lengthen the tour).

    ``counters`` accumulates [kicks, accepted, improved, undone]. Returns the total length decrease.
    """
    total = 0.0
    for _ in range(n_kicks):
        state[_J_COUNT] = 0
        state[_J_OVERFLOW] = 0
        state[_J_ON] = 1
        up, removed = segment_kick(
            x, y, neigh, tour, pos, rng, window, walk, minseg, local, tries, q, inq, journal, state
        )
        down = local_search(x, y, neigh, k2max, maxrev, tour, pos, q, inq, journal, state)
        counters[0] += 1
        change = up - down
        if change > accept * 0.25 * removed + 1e-7 and state[_J_OVERFLOW] == 0:
            undo_journal(tour, pos, journal, state)
            counters[3] += 1
        else:
            total -= change
            counters[1] += 1
            if change < -1e-7:
                counters[2] += 1
    state[_J_ON] = 0
    state[_J_COUNT] = 0
    return total


@njit(cache=True, parallel=True, nogil=True)
def ils_parallel(
    x,
    y,
    neigh,
    k2max,
    maxrev,
    tour,
    pos,
    rngs,
    offset,
    local,
    tries,
    n_kicks,
    accept,
    qs,
    inq,
    journals,
    states,
    counters,
):
    """``ils`` on T disjoint position ranges at once (one thread each), starting at ``offset``.

    Every move and kick of a range stays inside it, and a node outside a range never moves into it,
    so the threads never touch the same entries and the result does not depend on scheduling.
    """
    n = tour.shape[0]
    t_count = states.shape[0]
    ln = n // t_count
    total = np.zeros(t_count)
    for t in prange(t_count):
        st = states[t]
        st[_LO] = (offset + t * ln) % n
        st[_LEN] = ln
        total[t] = ils(
            x,
            y,
            neigh,
            k2max,
            maxrev,
            tour,
            pos,
            rngs[t],
            n,
            0,
            1,
            local,
            tries,
            n_kicks,
            accept,
            qs[t],
            inq,
            journals[t],
            st,
            counters[t],
        )
        st[_LEN] = 0
    return total.sum()
