"""Compiled cubic Bézier kernels: curvature and handle search.

All coordinates are canvas millimetres; curvature is in 1/mm. A plain numpy reference of the curvature
lives in :mod:`tspbot.path.smooth` (``bezier_curvature``) and is what the tests compare against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["chain_max_curvature", "search_handles", "seg_eval"]


@njit(cache=True, nogil=True)
def _deriv_coeffs(x0, y0, x1, y1, x2, y2, x3, y3):
    """B'(t) = A t^2 + B t + C and B' x B'' = p2 t^2 + p1 t + p0 (a quadratic) of one cubic."""
    d0x, d0y = x1 - x0, y1 - y0
    d1x, d1y = x2 - x1, y2 - y1
    d2x, d2y = x3 - x2, y3 - y2
    ax, ay = 3.0 * (d0x - 2.0 * d1x + d2x), 3.0 * (d0y - 2.0 * d1y + d2y)
    bx, by = 6.0 * (d1x - d0x), 6.0 * (d1y - d0y)
    cx, cy = 3.0 * d0x, 3.0 * d0y
    p2 = -(ax * by - ay * bx)
    p1 = 2.0 * (cx * ay - cy * ax)
    p0 = cx * by - cy * bx
    return ax, ay, bx, by, cx, cy, p2, p1, p0


@njit(cache=True, nogil=True)
def _curv2(ax, ay, bx, by, cx, cy, p2, p1, p0, t):
    """Squared curvature at t from :func:`_deriv_coeffs` (inf at a cusp that bends, 0 if straight)."""
    dx = (ax * t + bx) * t + cx
    dy = (ay * t + by) * t + cy
    cr = (p2 * t + p1) * t + p0
    sp2 = dx * dx + dy * dy
    if sp2 <= 1e-100:
        if sp2 <= 1e-300:
            return 0.0 if cr == 0.0 else np.inf
        k = abs(cr) / (sp2 * np.sqrt(sp2))  # sp2 cubed would underflow
        return k * k
    return cr * cr / (sp2 * sp2 * sp2)


@njit(cache=True, nogil=True)
def _dist2_seg(px, py, ax, ay, bx, by):
    dx = bx - ax
    dy = by - ay
    ll = dx * dx + dy * dy
    ex = px - ax
    ey = py - ay
    if ll > 0.0:
        t = min(1.0, max(0.0, (ex * dx + ey * dy) / ll))
        ex -= t * dx
        ey -= t * dy
    return ex * ex + ey * ey


@njit(cache=True, nogil=True)
def seg_eval(x0, y0, x1, y1, x2, y2, x3, y3, ref, nsamp, kstop, dstop):
    """Max curvature and max distance to the 3-vertex reference polyline ``ref`` over nsamp+1 samples.

    Stops early (returning values above the limits) as soon as one sample exceeds ``kstop`` or ``dstop``.
    Squared figures are compared inside the loop (no square roots per sample).
    """
    ax, ay, bx, by, cx, cy, p2, p1, p0 = _deriv_coeffs(x0, y0, x1, y1, x2, y2, x3, y3)
    k2stop = kstop * kstop
    d2stop = dstop * dstop
    k2max = 0.0
    d2max = 0.0
    r0x, r0y, r1x, r1y, r2x, r2y = ref[0, 0], ref[0, 1], ref[1, 0], ref[1, 1], ref[2, 0], ref[2, 1]
    for j in range(nsamp + 1):
        t = j / nsamp
        k2 = _curv2(ax, ay, bx, by, cx, cy, p2, p1, p0, t)
        k2max = max(k2max, k2)
        s = 1.0 - t
        b0 = s * s * s
        b1 = 3.0 * s * s * t
        b2 = 3.0 * s * t * t
        b3 = t * t * t
        px = b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3
        py = b0 * y0 + b1 * y1 + b2 * y2 + b3 * y3
        d2 = min(_dist2_seg(px, py, r0x, r0y, r1x, r1y), _dist2_seg(px, py, r1x, r1y, r2x, r2y))
        d2max = max(d2max, d2)
        if k2max > k2stop or d2max > d2stop:
            break
    return np.sqrt(k2max), np.sqrt(d2max)


@njit(cache=True, nogil=True)
def search_handles(w0, t0, w1, t1, a0, b0, amax, bmax, ref, mults, kappa, dlim, nsamp, full_scan):
    """Choose handle lengths per segment so that curvature <= kappa and deviation <= dlim.

    Segment s runs from ``w0[s]`` (unit tangent ``t0[s]``) to ``w1[s]`` (unit tangent ``t1[s]``) with
    control points ``w0 + a t0`` and ``w1 - b t1``. Candidates are ``(a0 m0, b0 m1)`` for the multiplier
    pairs ``mults`` (sorted by distance from (1, 1), the first being (1, 1)), clipped to ``amax``/``bmax``.
    The first candidate meeting both limits wins; if none does, the one with the smallest
    ``max(kappa_max / kappa, dev / dlim[s])`` is returned with ``ok = False`` (with ``full_scan[s]``
    False, the default handles are returned instead, which is all the intermediate rounds need).

    Returns a, b, ok, kmax, dev (arrays of shape (S,)).
    """
    ns = w0.shape[0]
    a_out = np.empty(ns)
    b_out = np.empty(ns)
    ok = np.zeros(ns, dtype=np.bool_)
    k_out = np.empty(ns)
    d_out = np.empty(ns)
    # Intermediate rounds try only the candidates closest to the defaults.
    for s in range(ns):
        nc = mults.shape[0] if full_scan[s] else min(mults.shape[0], 9)
        x0, y0 = w0[s, 0], w0[s, 1]
        x3, y3 = w1[s, 0], w1[s, 1]
        found = False
        for c in range(nc):
            a = min(a0[s] * mults[c, 0], amax[s])
            b = min(b0[s] * mults[c, 1], bmax[s])
            x1 = x0 + a * t0[s, 0]
            y1 = y0 + a * t0[s, 1]
            x2 = x3 - b * t1[s, 0]
            y2 = y3 - b * t1[s, 1]
            km, dm = seg_eval(x0, y0, x1, y1, x2, y2, x3, y3, ref[s], nsamp, kappa, dlim[s])
            if km <= kappa and dm <= dlim[s]:
                a_out[s] = a
                b_out[s] = b
                k_out[s] = km
                d_out[s] = dm
                ok[s] = True
                found = True
                break
        if found:
            continue
        if not full_scan[s]:  # intermediate rounds only need to know that nothing fits
            a_out[s] = min(a0[s], amax[s])
            b_out[s] = min(b0[s], bmax[s])
            k_out[s] = np.inf
            d_out[s] = np.inf
            continue
        best = np.inf
        for c in range(nc):
            a = min(a0[s] * mults[c, 0], amax[s])
            b = min(b0[s] * mults[c, 1], bmax[s])
            x1 = x0 + a * t0[s, 0]
            y1 = y0 + a * t0[s, 1]
            x2 = x3 - b * t1[s, 0]
            y2 = y3 - b * t1[s, 1]
            # Early exit as soon as this candidate is already worse than the best one.
            km, dm = seg_eval(x0, y0, x1, y1, x2, y2, x3, y3, ref[s], nsamp, best * kappa,
                              best * dlim[s])
            score = max(km / kappa, dm / dlim[s])
            if score < best:
                best = score
                a_out[s] = a
                b_out[s] = b
                k_out[s] = km
                d_out[s] = dm
    return a_out, b_out, ok, k_out, d_out


@njit(cache=True, nogil=True)
def chain_max_curvature(bz, nsamp):
    """Max curvature of each segment of ``bz`` (M, 4, 2) over nsamp+1 uniform parameter samples."""
    m = bz.shape[0]
    out = np.zeros(m)
    for i in range(m):
        ax, ay, bx, by, cx, cy, p2, p1, p0 = _deriv_coeffs(
            bz[i, 0, 0], bz[i, 0, 1], bz[i, 1, 0], bz[i, 1, 1], bz[i, 2, 0], bz[i, 2, 1],
            bz[i, 3, 0], bz[i, 3, 1])
        k2 = 0.0
        for j in range(nsamp + 1):
            k2 = max(k2, _curv2(ax, ay, bx, by, cx, cy, p2, p1, p0, j / nsamp))
        out[i] = np.sqrt(k2)
    return out
