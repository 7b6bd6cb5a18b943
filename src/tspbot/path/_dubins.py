"""Dubins connections (shortest curvature-bounded paths between two poses) as cubic Bézier chains.

A pose is a position (mm) and a heading (radians). Between two poses the six Dubins words (LSL, RSR,
LSR, RSL, RLR, LRL; L/R an arc of radius ``r`` turning left/right, S a straight) are built geometrically
from the turning circles, then each one is *verified* by walking it from the start pose: a word whose end
misses the goal pose is discarded, so a degenerate configuration can never yield a wrong path. Arcs are
drawn as cubics of at most 60 degrees with the 4/3 tan(phi / 4) handle (curvature within 0.17 % of the
circle's), straights as degenerate cubics (control points at thirds).

Used by :mod:`tspbot.path._curvature_repair` to replace any piece of the spline that still exceeds the curvature
bound: the replacement meets the bound everywhere and keeps the end poses, so the chain stays G1.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["MAX_PIECES", "PIECE_MAX_ANGLE", "build_word", "build_words", "word_lengths"]

PIECE_MAX_ANGLE = math.pi / 3.0
_TWO_PI = 2.0 * math.pi
# (first turn, middle kind, last turn): turn +1 left, -1 right; middle 0 straight, else the middle turn.
_WORDS = np.array([[1, 0, 1], [-1, 0, -1], [1, 0, -1], [-1, 0, 1], [-1, 1, -1], [1, -1, 1]],
                  dtype=np.int64)
MAX_PIECES = 3 * 6 + 1  # three arcs of < 2 pi in 60-degree pieces, one straight


@njit(cache=True, nogil=True)
def _mod2pi(a):
    a = np.fmod(a, _TWO_PI)
    if a < 0.0:
        a += _TWO_PI
    # angles within rounding of a full turn are no turn at all
    if a > _TWO_PI - 1e-9:
        a = 0.0
    return a


@njit(cache=True, nogil=True)
def _heading_at(cx, cy, px, py, s, r):
    # On a circle of centre c traversed with turn s, the left normal n(theta) = s (c - P) / r.
    nx = s * (cx - px) / r
    ny = s * (cy - py) / r
    return math.atan2(-nx, ny)


@njit(cache=True, nogil=True)
def _word(x0, y0, th0, x1, y1, th1, r, w0, wm, w1):
    """Segment parameters (arc angle, straight length or middle arc angle, arc angle) of one word.

    Returns ``ok, a0, mid, a1, g`` with arc angles >= 0 in radians, the straight length in mm, and
    ``g`` (5, 2): first circle centre, middle circle centre (CCC), last circle centre, and the two
    junction points, so that pieces can be drawn between exact end points.
    """
    g = np.zeros((5, 2))
    c0x = x0 - w0 * r * math.sin(th0)
    c0y = y0 + w0 * r * math.cos(th0)
    c1x = x1 - w1 * r * math.sin(th1)
    c1y = y1 + w1 * r * math.cos(th1)
    vx = c1x - c0x
    vy = c1y - c0y
    dd = math.hypot(vx, vy)
    if wm == 0:
        if w0 == w1:
            phi = math.atan2(vy, vx) if dd > 1e-12 else th0
            ln = dd
        else:
            if dd < 2.0 * r:
                return False, 0.0, 0.0, 0.0, g
            ln = math.sqrt(max(dd * dd - 4.0 * r * r, 0.0))
            phi = math.atan2(vy, vx) + math.atan2(2.0 * w0 * r, ln)
        a0 = _mod2pi(w0 * (phi - th0))
        a1 = _mod2pi(w1 * (th1 - phi))
        g[0, 0], g[0, 1] = c0x, c0y
        g[2, 0], g[2, 1] = c1x, c1y
        g[3, 0], g[3, 1] = c0x + w0 * r * math.sin(phi), c0y - w0 * r * math.cos(phi)
        g[4, 0], g[4, 1] = c1x + w1 * r * math.sin(phi), c1y - w1 * r * math.cos(phi)
        return True, a0, ln, a1, g
    # CCC: a middle circle of radius r tangent to both end circles (two choices; the caller tries both
    # through ``wm`` = +-1 selecting the side).
    if dd > 4.0 * r or dd < 1e-12:
        return False, 0.0, 0.0, 0.0, g
    h = math.sqrt(max(4.0 * r * r - 0.25 * dd * dd, 0.0))
    side = float(wm)
    cmx = 0.5 * (c0x + c1x) - side * h * vy / dd
    cmy = 0.5 * (c0y + c1y) + side * h * vx / dd
    j0x, j0y = 0.5 * (c0x + cmx), 0.5 * (c0y + cmy)
    j1x, j1y = 0.5 * (cmx + c1x), 0.5 * (cmy + c1y)
    tha = _heading_at(c0x, c0y, j0x, j0y, float(w0), r)
    thb = _heading_at(c1x, c1y, j1x, j1y, float(w1), r)
    a0 = _mod2pi(w0 * (tha - th0))
    am = _mod2pi(-w0 * (thb - tha))
    a1 = _mod2pi(w1 * (th1 - thb))
    g[0, 0], g[0, 1] = c0x, c0y
    g[1, 0], g[1, 1] = cmx, cmy
    g[2, 0], g[2, 1] = c1x, c1y
    g[3, 0], g[3, 1] = j0x, j0y
    g[4, 0], g[4, 1] = j1x, j1y
    return True, a0, am, a1, g


@njit(cache=True, nogil=True)
def _walk(x, y, th, r, turn, amount):
    """Pose after an arc (turn = +-1, amount = angle) or a straight (turn = 0, amount = length)."""
    if turn == 0:
        return x + amount * math.cos(th), y + amount * math.sin(th), th
    cx = x - turn * r * math.sin(th)
    cy = y + turn * r * math.cos(th)
    th2 = th + turn * amount
    return cx + turn * r * math.sin(th2), cy - turn * r * math.cos(th2), th2


@njit(cache=True, nogil=True)
def _parts(w, a0, mid, a1):
    """The three parts (turn, amount) of word row ``w``."""
    t = np.empty(3, dtype=np.int64)
    m = np.empty(3)
    t[0], m[0] = w[0], a0
    if w[1] == 0:
        t[1], m[1] = 0, mid
    else:
        t[1], m[1] = -w[0], mid
    t[2], m[2] = w[2], a1
    return t, m


@njit(cache=True, nogil=True)
def _verified(x0, y0, th0, x1, y1, th1, r, t, m, tol):
    x, y, th = x0, y0, th0
    for k in range(3):
        x, y, th = _walk(x, y, th, r, t[k], m[k])
    dth = np.fmod(th - th1, _TWO_PI)
    if dth > math.pi:
        dth -= _TWO_PI
    elif dth < -math.pi:
        dth += _TWO_PI
    return math.hypot(x - x1, y - y1) <= tol and abs(dth) <= 1e-6


@njit(cache=True, nogil=True)
def word_lengths(p0, th0, p1, th1, r):
    """Lengths (R, 6) in mm of the Dubins words between poses (``inf`` where a word does not exist).

    Columns: LSL, RSR, LSR, RSL, RLR, LRL (each CCC word the shorter of its two middle-circle sides).
    ``p0``/``p1`` (R, 2) mm, ``th0``/``th1`` (R,) radians, ``r`` mm.
    """
    n = p0.shape[0]
    out = np.full((n, 6), np.inf)
    for i in range(n):
        tol = 1e-7 * (1.0 + r + math.hypot(p1[i, 0] - p0[i, 0], p1[i, 1] - p0[i, 1]))
        for w in range(6):
            best = np.inf
            for side in (1, -1):
                wm = 0 if _WORDS[w, 1] == 0 else side
                ok, a0, mid, a1, _ = _word(p0[i, 0], p0[i, 1], th0[i], p1[i, 0], p1[i, 1], th1[i], r,
                                        _WORDS[w, 0], wm, _WORDS[w, 2])
                if ok:
                    t, m = _parts(_WORDS[w], a0, mid, a1)
                    if _verified(p0[i, 0], p0[i, 1], th0[i], p1[i, 0], p1[i, 1], th1[i], r, t, m, tol):
                        ln = r * (a0 + a1) + (mid if _WORDS[w, 1] == 0 else r * mid)
                        best = min(best, ln)
                if _WORDS[w, 1] == 0:
                    break
            out[i, w] = best
    return out


@njit(cache=True, nogil=True)
def _arc_pieces(out, n, c, ax, ay, bx, by, th, turn, ang, r):
    """Cubics of one arc from A to B (exact end points) about centre c; returns the new count."""
    npc = max(1, math.ceil(ang / PIECE_MAX_ANGLE - 1e-9))
    step = ang / npc
    h = (4.0 / 3.0) * math.tan(step / 4.0) * r
    x, y = ax, ay
    rx, ry = ax - c[0], ay - c[1]
    for j in range(npc):
        eth = th + turn * step
        if j == npc - 1:
            ex, ey = bx, by
        else:
            cs, sn = math.cos(turn * step * (j + 1)), math.sin(turn * step * (j + 1))
            ex, ey = c[0] + cs * rx - sn * ry, c[1] + sn * rx + cs * ry
        out[n, 0, 0], out[n, 0, 1] = x, y
        out[n, 1, 0], out[n, 1, 1] = x + h * math.cos(th), y + h * math.sin(th)
        out[n, 2, 0], out[n, 2, 1] = ex - h * math.cos(eth), ey - h * math.sin(eth)
        out[n, 3, 0], out[n, 3, 1] = ex, ey
        x, y, th = ex, ey, eth
        n += 1
    return n


@njit(cache=True, nogil=True)
def build_word(p0, th0, p1, th1, r, word, out):
    """Write the cubics of Dubins word ``word`` (0-5, the shorter CCC side) between two poses.

    ``out`` (MAX_PIECES, 4, 2) receives the pieces; returns how many (0 if the word does not exist, or
    if the poses coincide so that nothing is left to draw).
    Pieces run between exactly computed end points (the poses, the tangent or junction points), so the
    chain closes on ``p1`` without any correction; parts shorter than 1e-6 mm are left out (a cubic that
    small has its curvature swamped by rounding), the next piece starting where the last one ended.
    """
    tol = 1e-7 * (1.0 + r + math.hypot(p1[0] - p0[0], p1[1] - p0[1]))
    best = np.inf
    bt = np.zeros(3, dtype=np.int64)
    bm = np.zeros(3)
    bg = np.zeros((5, 2))
    for side in (1, -1):
        wm = 0 if _WORDS[word, 1] == 0 else side
        ok, a0, mid, a1, g = _word(p0[0], p0[1], th0, p1[0], p1[1], th1, r, _WORDS[word, 0], wm,
                                   _WORDS[word, 2])
        if ok:
            t, m = _parts(_WORDS[word], a0, mid, a1)
            if _verified(p0[0], p0[1], th0, p1[0], p1[1], th1, r, t, m, tol):
                ln = r * (a0 + a1) + (mid if _WORDS[word, 1] == 0 else r * mid)
                if ln < best:
                    best = ln
                    bt[:] = t
                    bm[:] = m
                    bg[:] = g
        if _WORDS[word, 1] == 0:
            break
    if best == np.inf:
        return 0
    # the four points the three parts run between
    pts = np.empty((4, 2))
    pts[0, 0], pts[0, 1] = p0[0], p0[1]
    pts[1] = bg[3]
    pts[2] = bg[4]
    pts[3, 0], pts[3, 1] = p1[0], p1[1]
    centre = (bg[0], bg[1], bg[2])
    n = 0
    th = th0
    x, y = p0[0], p0[1]
    for k in range(3):
        bx, by = pts[k + 1, 0], pts[k + 1, 1]
        if bt[k] == 0:
            # A straight starts where the last piece ended, so it absorbs any rounding gap exactly.
            if math.hypot(bx - x, by - y) <= 1e-6:
                continue
            out[n, 0, 0], out[n, 0, 1] = x, y
            out[n, 1, 0], out[n, 1, 1] = x + (bx - x) / 3.0, y + (by - y) / 3.0
            out[n, 2, 0], out[n, 2, 1] = x + 2.0 * (bx - x) / 3.0, y + 2.0 * (by - y) / 3.0
            out[n, 3, 0], out[n, 3, 1] = bx, by
            x, y = bx, by
            n += 1
            continue
        ang = bm[k]
        if r * ang > 1e-6:
            n = _arc_pieces(out, n, centre[k], x, y, bx, by, th, bt[k], ang, r)
            x, y = bx, by
        th = th + bt[k] * ang
    if n == 0:  # the poses coincide (within 1e-6 mm): nothing to draw, the chain joins directly
        return 0
    # pieces left out leave gaps of rounding size only; join exactly
    for q in range(1, n):
        out[q, 0, 0], out[q, 0, 1] = out[q - 1, 3, 0], out[q - 1, 3, 1]
    out[0, 0, 0], out[0, 0, 1] = p0[0], p0[1]
    out[n - 1, 3, 0], out[n - 1, 3, 1] = p1[0], p1[1]
    return n


@njit(cache=True, nogil=True)
def build_words(p0, th0, p1, th1, r, words):
    """:func:`build_word` for many pose pairs: pieces (R, MAX_PIECES, 4, 2) and their counts (R,)."""
    n = p0.shape[0]
    out = np.zeros((n, MAX_PIECES, 4, 2))
    cnt = np.zeros(n, dtype=np.int64)
    for i in range(n):
        cnt[i] = build_word(p0[i], th0[i], p1[i], th1[i], r, words[i], out[i])
    return out, cnt
