"""Compiled search for crossing tour edges (uniform grid) and the 2-opt pass that removes them.

Two non-adjacent tour edges *cross* when each separates the other's endpoints (orientation tests with
a relative tolerance, so nearly-collinear triples count as collinear). Touching at one point is not a
crossing. Edges on one line that overlap over a positive length (a doubled stroke) are not counted as
crossings, because some point sets force them (any closed tour through collinear points goes out and
back), but the untangling pass removes every such overlap that a 2-opt move shortens.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_REL_TOL = 1e-12  # orientation tolerance relative to the product of the two edge lengths
_LONG_CELLS = 256  # edges covering more grid cells than this are checked against all edges


@njit(cache=True, inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    ux = bx - ax
    uy = by - ay
    vx = cx - ax
    vy = cy - ay
    cr = ux * vy - uy * vx
    scale = math.sqrt((ux * ux + uy * uy) * (vx * vx + vy * vy))
    if abs(cr) <= _REL_TOL * scale:
        return 0
    return 1 if cr > 0 else -1


@njit(cache=True)
def segment_conflict(ax, ay, bx, by, cx, cy, dx, dy):
    """0: no conflict, 1: proper crossing, 2: collinear overlap of positive length."""
    o1 = _orient(ax, ay, bx, by, cx, cy)
    o2 = _orient(ax, ay, bx, by, dx, dy)
    o3 = _orient(cx, cy, dx, dy, ax, ay)
    o4 = _orient(cx, cy, dx, dy, bx, by)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return 1
    if o1 == 0 and o2 == 0 and o3 == 0 and o4 == 0:
        # project on the longer axis of the union and compare intervals
        ex = max(ax, bx, cx, dx) - min(ax, bx, cx, dx)
        ey = max(ay, by, cy, dy) - min(ay, by, cy, dy)
        if ex >= ey:
            lo = max(min(ax, bx), min(cx, dx))
            hi = min(max(ax, bx), max(cx, dx))
            span = ex
        else:
            lo = max(min(ay, by), min(cy, dy))
            hi = min(max(ay, by), max(cy, dy))
            span = ey
        if hi - lo > 1e-9 * span and span > 0.0:
            return 2
    return 0


@njit(cache=True)
def find_conflicts(x, y, order, closed, overlaps, out):
    """Find crossing edge pairs; edge ``i`` joins ``order[i]`` and ``order[i + 1]`` (wrapping).

    Proper crossings always count; collinear overlaps only when ``overlaps`` is true.

    Writes up to ``out.shape[0]`` pairs ``(i, j, kind)`` with ``i < j`` into ``out`` and returns the
    total number of pairs found.
    """
    n = order.shape[0]
    m = n if closed else n - 1
    if n < 4 or m < 2:
        return 0
    xmin = x[order[0]]
    xmax = xmin
    ymin = y[order[0]]
    ymax = ymin
    total_len = 0.0
    for k in range(n):
        v = order[k]
        xmin = min(xmin, x[v])
        xmax = max(xmax, x[v])
        ymin = min(ymin, y[v])
        ymax = max(ymax, y[v])
    for e in range(m):
        a = order[e]
        b = order[(e + 1) % n]
        total_len += math.hypot(x[a] - x[b], y[a] - y[b])
    ext = max(xmax - xmin, ymax - ymin)
    if ext <= 0.0:
        return 0
    h = max(ext / math.sqrt(m), total_len / m)
    gx = int((xmax - xmin) / h) + 1
    gy = int((ymax - ymin) / h) + 1
    # cell ranges of each edge's bounding box
    c0x = np.empty(m, np.int64)
    c1x = np.empty(m, np.int64)
    c0y = np.empty(m, np.int64)
    c1y = np.empty(m, np.int64)
    is_long = np.zeros(m, np.bool_)
    counts = np.zeros(gx * gy + 1, np.int64)
    n_long = 0
    for e in range(m):
        a = order[e]
        b = order[(e + 1) % n]
        c0x[e] = min(int((min(x[a], x[b]) - xmin) / h), gx - 1)
        c1x[e] = min(int((max(x[a], x[b]) - xmin) / h), gx - 1)
        c0y[e] = min(int((min(y[a], y[b]) - ymin) / h), gy - 1)
        c1y[e] = min(int((max(y[a], y[b]) - ymin) / h), gy - 1)
        ncell = (c1x[e] - c0x[e] + 1) * (c1y[e] - c0y[e] + 1)
        if ncell > _LONG_CELLS:
            is_long[e] = True
            n_long += 1
            continue
        for cx in range(c0x[e], c1x[e] + 1):
            for cy in range(c0y[e], c1y[e] + 1):
                counts[cx * gy + cy + 1] += 1
    for c in range(gx * gy):
        counts[c + 1] += counts[c]
    fill = counts[:-1].copy()
    items = np.empty(counts[-1], np.int64)
    longs = np.empty(n_long, np.int64)
    nl = 0
    for e in range(m):
        if is_long[e]:
            longs[nl] = e
            nl += 1
            continue
        for cx in range(c0x[e], c1x[e] + 1):
            for cy in range(c0y[e], c1y[e] + 1):
                c = cx * gy + cy
                items[fill[c]] = e
                fill[c] += 1
    found = 0
    for cx in range(gx):
        for cy in range(gy):
            c = cx * gy + cy
            for p in range(counts[c], counts[c + 1]):
                e1 = items[p]
                for r in range(p + 1, counts[c + 1]):
                    e2 = items[r]
                    # count the pair only in the first cell the two boxes share
                    if max(c0x[e1], c0x[e2]) != cx or max(c0y[e1], c0y[e2]) != cy:
                        continue
                    found = _test_pair(x, y, order, n, m, closed, overlaps, e1, e2, out, found)
    for t in range(n_long):
        e1 = longs[t]
        for e2 in range(m):
            if e2 == e1 or (is_long[e2] and e2 < e1):
                continue
            found = _test_pair(x, y, order, n, m, closed, overlaps, e1, e2, out, found)
    return found


@njit(cache=True)
def _test_pair(x, y, order, n, m, closed, overlaps, e1, e2, out, found):
    i = min(e1, e2)
    j = max(e1, e2)
    if j == i + 1 or (closed and i == 0 and j == m - 1):
        return found  # adjacent edges share a node
    a = order[i]
    b = order[(i + 1) % n]
    c = order[j]
    d = order[(j + 1) % n]
    kind = segment_conflict(x[a], y[a], x[b], y[b], x[c], y[c], x[d], y[d])
    if kind == 1 or (kind == 2 and overlaps):
        if found < out.shape[0]:
            out[found, 0] = i
            out[found, 1] = j
            out[found, 2] = kind
        found += 1
    return found


@njit(cache=True)
def _reverse_positions(order, pos, i, length):
    n = order.shape[0]
    a = i
    b = i + length - 1
    for _ in range(length // 2):
        ta = order[a % n]
        tb = order[b % n]
        order[a % n] = tb
        pos[tb] = a % n
        order[b % n] = ta
        pos[ta] = b % n
        a += 1
        b -= 1


@njit(cache=True)
def untangle(x, y, order, closed, max_rounds):
    """Remove crossings (and shortening collinear overlaps) by 2-opt; modifies ``order`` in place.

    Every move shortens the tour (in exact arithmetic), so the pass ends. Returns ``(fixes, remaining)``: moves applied and
    proper crossings left (0 unless ``max_rounds`` ran out).
    """
    n = order.shape[0]
    pos = np.empty(n, np.int64)
    for k in range(n):
        pos[order[k]] = k
    fixes = 0
    cap = 4096
    for _round in range(max_rounds):
        out = np.empty((cap, 3), np.int64)
        total = find_conflicts(x, y, order, closed, True, out)
        if total == 0:
            return fixes, 0
        # node pairs, because positions change as moves are applied
        k = min(total, cap)
        nodes = np.empty((k, 4), np.int64)
        for t in range(k):
            i = out[t, 0]
            j = out[t, 1]
            nodes[t, 0] = order[i]
            nodes[t, 1] = order[(i + 1) % n]
            nodes[t, 2] = order[j]
            nodes[t, 3] = order[(j + 1) % n]
        progress = 0
        for t in range(k):
            a = nodes[t, 0]
            b = nodes[t, 1]
            c = nodes[t, 2]
            d = nodes[t, 3]
            pa = pos[a]
            pc = pos[c]
            # both edges still present, in either reading direction
            if order[(pa + 1) % n] == b:
                i = pa
            elif order[(pa - 1) % n] == b:
                i = (pa - 1) % n
            else:
                continue
            if order[(pc + 1) % n] == d:
                j = pc
            elif order[(pc - 1) % n] == d:
                j = (pc - 1) % n
            else:
                continue
            if not closed and (i == n - 1 or j == n - 1):
                continue
            if i > j:
                i, j = j, i
            if i == j:
                continue
            u1 = order[i]
            u2 = order[(i + 1) % n]
            v1 = order[j]
            v2 = order[(j + 1) % n]
            if u2 == v1 or v2 == u1:
                continue
            old = math.hypot(x[u1] - x[u2], y[u1] - y[u2]) + math.hypot(
                x[v1] - x[v2], y[v1] - y[v2]
            )
            new = math.hypot(x[u1] - x[v1], y[u1] - y[v1]) + math.hypot(
                x[u2] - x[v2], y[u2] - y[v2]
            )
            # Uncrossing a proper crossing shortens the tour in exact arithmetic (strict triangle
            # inequality), even where the gain is below float resolution (points 1e-80 apart next
            # to edges of length 1), so it needs no length test and the pass still terminates.
            proper = segment_conflict(x[u1], y[u1], x[u2], y[u2], x[v1], y[v1], x[v2], y[v2]) == 1
            if not proper and (new >= old * (1.0 - 1e-15) or old - new <= 0.0):
                continue
            length = j - i
            if closed and 2 * length > n:
                # the complement gives the same cycle
                _reverse_positions(order, pos, j + 1, n - length)
            else:
                _reverse_positions(order, pos, i + 1, length)
            fixes += 1
            progress += 1
        if progress == 0:
            break
    out = np.empty((0, 3), np.int64)
    return fixes, find_conflicts(x, y, order, closed, False, out)
