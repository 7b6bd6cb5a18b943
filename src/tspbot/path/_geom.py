"""Compiled segment-soup geometry on a uniform grid: proper crossings and point-to-polyline distances.

Segments are rows ``(x0, y0, x1, y1)`` in mm. Plain numpy references (brute force) are in the tests.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["boxes_overlapping", "control_boxes", "count_crossings_ref", "crossing_pairs", "crossing_pairs_of",
           "cubic_chords", "grow_group_boxes", "points_to_cubic_groups", "points_to_segments",
           "polyline_segments"]


def polyline_segments(p: np.ndarray, closed: bool = False) -> np.ndarray:
    """Segments (S, 4) of the polyline through ``p`` (N, 2), with the closing edge when ``closed``."""
    p = np.ascontiguousarray(p, dtype=np.float64)
    if len(p) < 2:
        return np.zeros((0, 4))
    q = np.vstack([p, p[:1]]) if closed else p
    return np.ascontiguousarray(np.hstack([q[:-1], q[1:]]))


@njit(cache=True, nogil=True)
def _build_grid(segs, cell):
    ns = segs.shape[0]
    x0 = np.inf
    y0 = np.inf
    x1 = -np.inf
    y1 = -np.inf
    for i in range(ns):
        x0 = min(x0, segs[i, 0], segs[i, 2])
        y0 = min(y0, segs[i, 1], segs[i, 3])
        x1 = max(x1, segs[i, 0], segs[i, 2])
        y1 = max(y1, segs[i, 1], segs[i, 3])
    nx = int((x1 - x0) / cell) + 1
    ny = int((y1 - y0) / cell) + 1
    # Keep the table small for sparse, huge extents.
    while nx * ny > 4 * ns + 16:
        cell *= 1.5
        nx = int((x1 - x0) / cell) + 1
        ny = int((y1 - y0) / cell) + 1
    cnt = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(ns):
        cx0 = int((min(segs[i, 0], segs[i, 2]) - x0) / cell)
        cx1 = int((max(segs[i, 0], segs[i, 2]) - x0) / cell)
        cy0 = int((min(segs[i, 1], segs[i, 3]) - y0) / cell)
        cy1 = int((max(segs[i, 1], segs[i, 3]) - y0) / cell)
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                cnt[cy * nx + cx + 1] += 1
    for c in range(nx * ny):
        cnt[c + 1] += cnt[c]
    items = np.empty(cnt[nx * ny], dtype=np.int64)
    fill = cnt[:-1].copy()
    for i in range(ns):
        cx0 = int((min(segs[i, 0], segs[i, 2]) - x0) / cell)
        cx1 = int((max(segs[i, 0], segs[i, 2]) - x0) / cell)
        cy0 = int((min(segs[i, 1], segs[i, 3]) - y0) / cell)
        cy1 = int((max(segs[i, 1], segs[i, 3]) - y0) / cell)
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                c = cy * nx + cx
                items[fill[c]] = i
                fill[c] += 1
    return x0, y0, cell, nx, ny, cnt, items


@njit(cache=True, nogil=True)
def _orient(ax, ay, bx, by, cx, cy):
    v = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    if v > 0.0:
        return 1
    if v < 0.0:
        return -1
    return 0


@njit(cache=True, nogil=True)
def _proper(segs, i, j):
    ax, ay, bx, by = segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3]
    cx, cy, dx, dy = segs[j, 0], segs[j, 1], segs[j, 2], segs[j, 3]
    o1 = _orient(ax, ay, bx, by, cx, cy)
    o2 = _orient(ax, ay, bx, by, dx, dy)
    if o1 * o2 >= 0:
        return False
    o3 = _orient(cx, cy, dx, dy, ax, ay)
    o4 = _orient(cx, cy, dx, dy, bx, by)
    return o3 * o4 < 0


@njit(cache=True, nogil=True)
def _pairs(segs, cell, chain, query, masked):
    ns = segs.shape[0]
    if ns < 2:
        return np.zeros((0, 2), dtype=np.int64)
    x0, y0, cell, nx, ny, cnt, items = _build_grid(segs, cell)
    cap = 64
    out = np.empty((cap, 2), dtype=np.int64)
    n = 0
    for c in range(nx * ny):
        lo = cnt[c]
        hi = cnt[c + 1]
        for u in range(lo, hi):
            i = items[u]
            for w in range(u + 1, hi):
                j = items[w]
                if masked and not (query[i] or query[j]):
                    continue
                if chain and (abs(i - j) == 1 or abs(i - j) == ns - 1):
                    continue
                # bounding-box overlap and ownership of the pair by this cell
                bx0 = max(min(segs[i, 0], segs[i, 2]), min(segs[j, 0], segs[j, 2]))
                bx1 = min(max(segs[i, 0], segs[i, 2]), max(segs[j, 0], segs[j, 2]))
                by0 = max(min(segs[i, 1], segs[i, 3]), min(segs[j, 1], segs[j, 3]))
                by1 = min(max(segs[i, 1], segs[i, 3]), max(segs[j, 1], segs[j, 3]))
                if bx0 > bx1 or by0 > by1:
                    continue
                if int((by0 - y0) / cell) * nx + int((bx0 - x0) / cell) != c:
                    continue
                if _proper(segs, i, j):
                    if n == cap:
                        cap *= 2
                        grown = np.empty((cap, 2), dtype=np.int64)
                        grown[:n] = out[:n]
                        out = grown
                    out[n, 0] = min(i, j)
                    out[n, 1] = max(i, j)
                    n += 1
    return out[:n].copy()


@njit(cache=True, nogil=True)
def crossing_pairs(segs, cell, chain=False):
    """All pairs (i, j), i < j, of segments that cross properly (interiors meet at one point).

    Touching, shared endpoints and collinear overlaps are not crossings. Each pair is reported once: in the
    grid cell holding the low corner of the two bounding boxes' intersection. With ``chain`` the segments
    are consecutive pieces of one path: neighbours (i, i + 1) and (0, S - 1) are never counted, so that
    rounding at a shared end cannot make a crossing.
    """
    return _pairs(segs, cell, chain, np.zeros(0, dtype=np.bool_), False)


@njit(cache=True, nogil=True)
def crossing_pairs_of(segs, cell, chain, query):
    """:func:`crossing_pairs` restricted to pairs with at least one ``query`` (S,) bool segment."""
    return _pairs(segs, cell, chain, query, True)


def count_crossings_ref(segs: np.ndarray) -> int:
    """Brute-force O(S^2) numpy count of properly crossing segment pairs (test reference)."""
    a, b = segs[:, None, :2], segs[:, None, 2:]
    c, d = segs[None, :, :2], segs[None, :, 2:]

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    hit = (orient(a, b, c) * orient(a, b, d) < 0) & (orient(c, d, a) * orient(c, d, b) < 0)
    return int(np.triu(hit, 1).sum())


@njit(cache=True, nogil=True)
def points_to_segments(pts, segs, cell):
    """Exact distance from each point (P, 2) to the nearest of ``segs`` (ring search on the grid)."""
    x0, y0, cell, nx, ny, cnt, items = _build_grid(segs, cell)
    npt = pts.shape[0]
    out = np.empty(npt)
    for p in range(npt):
        px, py = pts[p, 0], pts[p, 1]
        cx = int(np.floor((px - x0) / cell))
        cy = int(np.floor((py - y0) / cell))
        best2 = np.inf
        best = np.inf
        r = 0
        rmax = max(nx, ny) + abs(cx) + abs(cy) + 1
        while r <= rmax:
            for gy in range(cy - r, cy + r + 1):
                if gy < 0 or gy >= ny:
                    continue
                for gx in range(cx - r, cx + r + 1):
                    if gx < 0 or gx >= nx:
                        continue
                    if max(abs(gx - cx), abs(gy - cy)) != r:
                        continue
                    c = gy * nx + gx
                    for u in range(cnt[c], cnt[c + 1]):
                        i = items[u]
                        ax, ay, bx, by = segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3]
                        dx = bx - ax
                        dy = by - ay
                        ll = dx * dx + dy * dy
                        t = 0.0
                        if ll > 0.0:
                            t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / ll))
                        ex = px - ax - t * dx
                        ey = py - ay - t * dy
                        best2 = min(best2, ex * ex + ey * ey)
            best = np.sqrt(best2)
            # Every segment not yet seen lies outside the square of cells searched so far, so at least
            # as far as that square's nearest side.
            gap = min(px - (x0 + (cx - r) * cell), x0 + (cx + r + 1) * cell - px,
                      py - (y0 + (cy - r) * cell), y0 + (cy + r + 1) * cell - py)
            if best <= gap:
                break
            r += 1
        out[p] = best
    return out


@njit(cache=True, nogil=True)
def boxes_overlapping(a, b, cell):
    """Mask (B,) of the boxes ``b`` (B, 4) ``(xmin, ymin, xmax, ymax)`` that overlap any box of ``a``."""
    nb = b.shape[0]
    out = np.zeros(nb, dtype=np.bool_)
    if a.shape[0] == 0:
        return out
    x0, y0, cell, nx, ny, cnt, items = _build_grid(a, cell)
    for i in range(nb):
        cx0 = max(int(np.floor((b[i, 0] - x0) / cell)), 0)
        cx1 = min(int(np.floor((b[i, 2] - x0) / cell)), nx - 1)
        cy0 = max(int(np.floor((b[i, 1] - y0) / cell)), 0)
        cy1 = min(int(np.floor((b[i, 3] - y0) / cell)), ny - 1)
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                c = cy * nx + cx
                for u in range(cnt[c], cnt[c + 1]):
                    j = items[u]
                    if (a[j, 0] <= b[i, 2] and b[i, 0] <= a[j, 2] and a[j, 1] <= b[i, 3]
                            and b[i, 1] <= a[j, 3]):
                        out[i] = True
                        break
                if out[i]:
                    break
            if out[i]:
                break
    return out


@njit(cache=True, nogil=True)
def control_boxes(bz, pad):
    """Boxes (M, 4) ``(xmin, ymin, xmax, ymax)`` of the control points (M, C, 2), grown by ``pad`` mm."""
    m = bz.shape[0]
    out = np.empty((m, 4))
    for i in range(m):
        x0, y0 = bz[i, 0, 0], bz[i, 0, 1]
        x1, y1 = x0, y0
        for c in range(1, bz.shape[1]):
            x0 = min(x0, bz[i, c, 0])
            x1 = max(x1, bz[i, c, 0])
            y0 = min(y0, bz[i, c, 1])
            y1 = max(y1, bz[i, c, 1])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = x0 - pad, y0 - pad, x1 + pad, y1 + pad
    return out


@njit(cache=True, nogil=True)
def _cubic_point(b, t):
    s = 1.0 - t
    w0, w1, w2, w3 = s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t
    return (w0 * b[0, 0] + w1 * b[1, 0] + w2 * b[2, 0] + w3 * b[3, 0],
            w0 * b[0, 1] + w1 * b[1, 1] + w2 * b[2, 1] + w3 * b[3, 1])


@njit(cache=True, nogil=True)
def points_to_cubic_groups(pts, group, pieces, cnt, nsub):
    """Largest distance (R,) from the points of each group to that group's cubics.

    ``pts`` (V, 2) in mm belong to group ``group[v]``; group ``g`` draws ``pieces[g, :cnt[g]]`` (cubics,
    (R, P, 4, 2)), each taken as ``nsub`` chords (a 15-degree chord of an arc of radius r sags by under
    1 % of r, so ``nsub = 4`` is ample for 60-degree arcs). Groups without points get 0; a group with
    points but no pieces gets ``inf``.
    """
    out = np.zeros(cnt.shape[0])
    for v in range(pts.shape[0]):
        g = group[v]
        px, py = pts[v, 0], pts[v, 1]
        best = np.inf
        for c in range(cnt[g]):
            b = pieces[g, c]
            qx, qy = b[0, 0], b[0, 1]
            for j in range(1, nsub + 1):
                x, y = _cubic_point(b, j / nsub)
                dx, dy = x - qx, y - qy
                ll = dx * dx + dy * dy
                u = 0.0
                if ll > 0.0:
                    u = min(1.0, max(0.0, ((px - qx) * dx + (py - qy) * dy) / ll))
                ex, ey = px - qx - u * dx, py - qy - u * dy
                best = min(best, ex * ex + ey * ey)
                qx, qy = x, y
        out[g] = max(out[g], np.sqrt(best))
    return out


@njit(cache=True, nogil=True)
def cubic_chords(bz, n):
    """Each cubic of ``bz`` (M, 4, 2) as ``n`` chords at uniform parameters: segments (M * n, 4)."""
    m = bz.shape[0]
    out = np.empty((m * n, 4))
    for i in range(m):
        px, py = bz[i, 0, 0], bz[i, 0, 1]
        for j in range(1, n + 1):
            if j == n:
                x, y = bz[i, 3, 0], bz[i, 3, 1]
            else:
                x, y = _cubic_point(bz[i], j / n)
            r = i * n + j - 1
            out[r, 0], out[r, 1], out[r, 2], out[r, 3] = px, py, x, y
            px, py = x, y
    return out


@njit(cache=True, nogil=True)
def grow_group_boxes(boxes, pieces, cnt):
    """Grow each box (R, 4) ``(xmin, ymin, xmax, ymax)`` in place over the control points of its group's
    cubics ``pieces[g, :cnt[g]]`` ((R, P, 4, 2))."""
    for g in range(cnt.shape[0]):
        for c in range(cnt[g]):
            for k in range(4):
                x, y = pieces[g, c, k, 0], pieces[g, c, k, 1]
                boxes[g, 0] = min(boxes[g, 0], x)
                boxes[g, 1] = min(boxes[g, 1], y)
                boxes[g, 2] = max(boxes[g, 2], x)
                boxes[g, 3] = max(boxes[g, 3], y)
