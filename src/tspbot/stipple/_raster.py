"""Compiled raster kernels: exact nearest-site assignment with cell moments in one pass.

Sites live in a uniform bucket grid (a counting sort by bucket). The raster is walked in small
square tiles (about 0.8 point spacings): a ring search over the buckets finds the site nearest to
the tile centre, which bounds every sample's nearest distance and so yields a short exact candidate
list for the whole tile; each pixel, or each sub-sample of a pixel when supersampling, then takes
the nearest candidate by brute force. Measured against one ring search per sample: about 3x faster
at 10k points and 1.2-1.5x at 100k with 2x2 sub-samples.

Moments are accumulated relative to each site's position (``dx = x - site``) so that the second
moments keep their precision. Accumulator columns:
``mass, Σ m·dx, Σ m·dy, Σ m·dx², Σ m·dx·dy, Σ m·dy²``.

All coordinates are pixels: x right, y down, pixel (i, j) covers [j, j+1) x [i, i+1).
"""

from __future__ import annotations

import numpy as np
from numba import njit

N_MOMENTS = 6


@njit(cache=True, nogil=True)
def build_grid(points, cell, gw, gh):  # pragma: no cover - compiled
    """Counting-sort ``points`` (n, 2) into a ``gh`` x ``gw`` bucket grid of side ``cell`` px.

    Returns ``(start, order)``: sites of bucket ``b`` are ``order[start[b]:start[b + 1]]``.
    """
    n = points.shape[0]
    ncell = gw * gh
    start = np.zeros(ncell + 1, np.int64)
    bucket = np.empty(n, np.int64)
    inv = 1.0 / cell
    for k in range(n):
        bx = int(points[k, 0] * inv)
        by = int(points[k, 1] * inv)
        bx = min(max(bx, 0), gw - 1)
        by = min(max(by, 0), gh - 1)
        b = by * gw + bx
        bucket[k] = b
        start[b + 1] += 1
    for b in range(ncell):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for k in range(n):
        b = bucket[k]
        order[fill[b]] = k
        fill[b] += 1
    return start, order


@njit(cache=True, nogil=True)
def lbg_update(sites, acc, target, h, sub, width, height):  # pragma: no cover - compiled
    """One LBG step: split heavy cells along their major axis, drop light ones, move the rest.

    Returns ``(new_sites, n_split, n_removed)``; new sites are clipped to ``[0, width] x [0,
    height]``.
    """
    n = sites.shape[0]
    lo = (1.0 - 0.5 * h) * target
    hi = (1.0 + 0.5 * h) * target
    n_split = 0
    n_removed = 0
    for k in range(n):
        m = acc[k, 0]
        if m < lo:
            n_removed += 1
        elif m > hi:
            n_split += 1
    out = np.empty((n - n_removed + n_split, 2))
    # variance floor: one sub-sample is a square of side 1/sub
    vmin = 1.0 / (12.0 * sub * sub)
    o = 0
    for k in range(n):
        m = acc[k, 0]
        if m < lo:
            continue
        mx = acc[k, 1] / m
        my = acc[k, 2] / m
        cx = sites[k, 0] + mx
        cy = sites[k, 1] + my
        if m > hi:
            vxx = acc[k, 3] / m - mx * mx
            vxy = acc[k, 4] / m - mx * my
            vyy = acc[k, 5] / m - my * my
            half = 0.5 * (vxx + vyy)
            disc = np.sqrt(max(0.25 * (vxx - vyy) ** 2 + vxy * vxy, 0.0))
            lam = half + disc
            # eigenvector of the larger eigenvalue; pick the better-conditioned of two forms
            ax = vxy
            ay = lam - vxx
            bx_ = lam - vyy
            by_ = vxy
            if ax * ax + ay * ay >= bx_ * bx_ + by_ * by_:
                ex = ax
                ey = ay
            else:
                ex = bx_
                ey = by_
            nrm = np.sqrt(ex * ex + ey * ey)
            if nrm <= 1e-300:
                ex = 1.0
                ey = 0.0
            else:
                ex /= nrm
                ey /= nrm
            # centroids of the two halves of a uniform ellipse: 4/(3 pi) * 2 sd = 0.85 sd
            off = 0.8488263631567751 * np.sqrt(max(lam, vmin))
            out[o, 0] = cx + off * ex
            out[o, 1] = cy + off * ey
            out[o + 1, 0] = cx - off * ex
            out[o + 1, 1] = cy - off * ey
            o += 2
        else:
            out[o, 0] = cx
            out[o, 1] = cy
            o += 1
    for k in range(out.shape[0]):
        out[k, 0] = min(max(out[k, 0], 0.0), width)
        out[k, 1] = min(max(out[k, 1], 0.0), height)
    return out, n_split, n_removed


@njit(cache=True, nogil=True)
def lloyd_update(sites, acc):  # pragma: no cover - compiled
    """Move every site with mass to its cell's centroid; return ``(new_sites, rms_shift_px)``."""
    n = sites.shape[0]
    out = sites.copy()
    shift = 0.0
    for k in range(n):
        m = acc[k, 0]
        if m > 0.0:
            dx = acc[k, 1] / m
            dy = acc[k, 2] / m
            out[k, 0] = sites[k, 0] + dx
            out[k, 1] = sites[k, 1] + dy
            shift += dx * dx + dy * dy
    return out, np.sqrt(shift / max(n, 1))


@njit(cache=True, nogil=True)
def hilbert_index(h, w):  # pragma: no cover - compiled
    """Position of every pixel (row-major, shape (h * w,)) along a Hilbert curve covering the
    image."""
    side = 1
    while side < max(h, w):
        side *= 2
    out = np.empty(h * w, np.int64)
    for i in range(h):
        for j in range(w):
            x = j
            y = i
            d = 0
            s = side // 2
            while s > 0:
                rx = 1 if (x & s) > 0 else 0
                ry = 1 if (y & s) > 0 else 0
                d += s * s * ((3 * rx) ^ ry)
                # rotate the quadrant so the curve stays continuous
                if ry == 0:
                    if rx == 1:
                        x = s - 1 - x
                        y = s - 1 - y
                    x, y = y, x
                s //= 2
            out[i * w + j] = d
    return out


@njit(cache=True, nogil=True, inline="always")
def _nearest(x, y, sites, start, cell, gw, gh):  # pragma: no cover - compiled
    """Squared distance to, and index of, the site nearest to (x, y): ring search over the
    buckets."""
    bx = min(max(int(x / cell), 0), gw - 1)
    by = min(max(int(y / cell), 0), gh - 1)
    best = np.inf
    bi = -1
    r = 0
    while True:
        y0 = by - r
        y1 = by + r
        x0 = bx - r
        x1 = bx + r
        for gy in range(max(y0, 0), min(y1, gh - 1) + 1):
            full = (gy == y0) | (gy == y1)  # a border row of the search window
            for gx in range(max(x0, 0), min(x1, gw - 1) + 1):
                if not full and gx != x0 and gx != x1:
                    continue
                bb = gy * gw + gx
                for t in range(start[bb], start[bb + 1]):
                    ddx = x - sites[t, 0]
                    ddy = y - sites[t, 1]
                    dd = ddx * ddx + ddy * ddy
                    if dd < best:
                        best = dd
                        bi = t
        if x0 <= 0 and y0 <= 0 and x1 >= gw - 1 and y1 >= gh - 1:
            break
        m = np.inf
        if x0 > 0:
            m = min(m, x - x0 * cell)
        if x1 < gw - 1:
            m = min(m, (x1 + 1) * cell - x)
        if y0 > 0:
            m = min(m, y - y0 * cell)
        if y1 < gh - 1:
            m = min(m, (y1 + 1) * cell - y)
        if m >= 0.0 and m * m >= best:
            break
        r += 1
    return best, bi


@njit(cache=True, nogil=True)
def accumulate_band(dens, r0, r1, sub, sites, start, cell, gw, gh, tile, acc):  # pragma: no cover
    """Assign the sub-samples of pixel rows ``r0:r1`` to their nearest site and add their moments.

    Parameters
    ----------
    dens : (H, W) float64, the darkness; pixels <= 0 are skipped (they carry no mass).
    sub : int, sub-samples per pixel side; sample (a, b) of pixel (i, j) sits at
        ``(j + (b + .5)/sub, i + (a + .5)/sub)`` and carries ``dens[i, j] / sub**2``.
    sites : (n, 2) float64, sorted by bucket (``start`` indexes into it directly).
    cell, gw, gh : bucket side in px and grid size, as given to :func:`build_grid`.
    tile : int, side in pixels of the square tiles the rows are walked in.
    acc : (n, 6) float64, accumulated into (not cleared).

    Per tile: take the site p_c nearest to the tile centre and u, its distance to the farthest tile
    corner. Every sample q of the tile has p_c within u, so its nearest site lies within u of the
    tile: those sites are the only candidates, and each sample takes the nearest of them by brute
    force.
    """
    W = dens.shape[1]
    inv_sub = 1.0 / sub
    w_sub = 1.0 / (sub * sub)
    cand = np.empty(sites.shape[0], np.int64)
    cx_ = np.empty(sites.shape[0])
    cy_ = np.empty(sites.shape[0])
    for ti in range(r0, r1, tile):
        ti1 = min(ti + tile, r1)
        for tj in range(0, W, tile):
            tj1 = min(tj + tile, W)
            has = False
            for i in range(ti, ti1):
                for j in range(tj, tj1):
                    if dens[i, j] > 0.0:
                        has = True
                        break
                if has:
                    break
            if not has:
                continue
            cx = 0.5 * (tj + tj1)
            cy = 0.5 * (ti + ti1)
            _, pc = _nearest(cx, cy, sites, start, cell, gw, gh)
            # every sample q of the tile has a site within |q - p_c| <= u (the farthest tile corner)
            ux = max(sites[pc, 0] - tj, tj1 - sites[pc, 0])
            uy = max(sites[pc, 1] - ti, ti1 - sites[pc, 1])
            u2 = ux * ux + uy * uy
            rad = np.sqrt(u2)
            gx0 = min(max(int((tj - rad) / cell), 0), gw - 1)
            gx1 = min(max(int((tj1 + rad) / cell), 0), gw - 1)
            gy0 = min(max(int((ti - rad) / cell), 0), gh - 1)
            gy1 = min(max(int((ti1 + rad) / cell), 0), gh - 1)
            nc = 0
            for gy in range(gy0, gy1 + 1):
                for gx in range(gx0, gx1 + 1):
                    bb = gy * gw + gx
                    for t in range(start[bb], start[bb + 1]):
                        # candidates: sites within u of the tile rectangle
                        px = sites[t, 0]
                        py = sites[t, 1]
                        ddx = max(tj - px, 0.0, px - tj1)
                        ddy = max(ti - py, 0.0, py - ti1)
                        if ddx * ddx + ddy * ddy <= u2:
                            cand[nc] = t
                            cx_[nc] = px
                            cy_[nc] = py
                            nc += 1
            for i in range(ti, ti1):
                for j in range(tj, tj1):
                    d = dens[i, j]
                    if d <= 0.0:
                        continue
                    dm = d * w_sub
                    for a in range(sub):
                        qy = i + (a + 0.5) * inv_sub
                        for b in range(sub):
                            qx = j + (b + 0.5) * inv_sub
                            best = np.inf
                            bk = 0
                            for k in range(nc):
                                ddx = qx - cx_[k]
                                ddy = qy - cy_[k]
                                dd = ddx * ddx + ddy * ddy
                                if dd < best:
                                    best = dd
                                    bk = k
                            t = cand[bk]
                            dx = qx - cx_[bk]
                            dy = qy - cy_[bk]
                            acc[t, 0] += dm
                            acc[t, 1] += dm * dx
                            acc[t, 2] += dm * dy
                            acc[t, 3] += dm * dx * dx
                            acc[t, 4] += dm * dx * dy
                            acc[t, 5] += dm * dy * dy
    return acc
