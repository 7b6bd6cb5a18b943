"""Streaming collision check: kinematics, motion bound and every pair distance per block of samples.

The whole timeline is never held as capsule end points: each parallel task walks its stretch of
samples in blocks small enough to stay in cache, computes the capsules of every arm there (from joint
samples, or copied from given end points), their motion bound, and then the self, environment and
arm-arm distances of the block.

What is computed exactly is what the report needs: per sample and pair class, the least distance and a
pair attaining it wherever that distance is below ``max(margin, the least distance found so far in the
task's stretch)``; other samples get +inf. That keeps every sample below the margin (the violations) and
the first sample of the class minimum (the report's where) exact, and lets whole groups of samples skip
the pairs whose swept boxes are too far apart. Every skip uses a lower bound with a slack of
:data:`EPS`, so it never drops a pair that could set or tie the minimum; ties between pairs at one
sample go to the lowest pair index, whatever the visiting order.
"""

from __future__ import annotations

import numba
import numpy as np

from . import _fk, _kernels

OUTER = 8192  # samples per parallel task (each keeps its own running minima)
BLOCK = 256  # samples per scratch block (end points of every arm in L2 cache)
GROUP = 16  # samples per culling group (swept boxes of each capsule)
EPS = 1e-9  # m of slack on every lower bound used to skip a pair
OFF = -1e9  # inflation that switches a capsule off (its distances become huge)


# ------------------------------------------------------------------------------------ primitives
@numba.njit(cache=True, nogil=True, inline="always")
def _seg_d(P, i, u, a, j, b):
    """Core segment distance (m) of capsule a of arm i and capsule b of arm j at scratch row u."""
    d2, _, _ = _kernels._segseg(P[i, u, a, 0, 0], P[i, u, a, 0, 1], P[i, u, a, 0, 2],
                                P[i, u, a, 1, 0], P[i, u, a, 1, 1], P[i, u, a, 1, 2],
                                P[j, u, b, 0, 0], P[j, u, b, 0, 1], P[j, u, b, 0, 2],
                                P[j, u, b, 1, 0], P[j, u, b, 1, 1], P[j, u, b, 1, 2])
    return np.sqrt(d2)


@numba.njit(cache=True, nogil=True, inline="always")
def _box_d(P, i, u, a, C, R, H, m):
    """Core segment to box ``m`` distance (m), computed as :func:`_kernels.boxes_min` does."""
    ux = P[i, u, a, 1, 0] - P[i, u, a, 0, 0]
    uy = P[i, u, a, 1, 1] - P[i, u, a, 0, 1]
    uz = P[i, u, a, 1, 2] - P[i, u, a, 0, 2]
    mx, my, mz = _kernels._to_box(P[i, u, a, 0, 0] + 0.5 * ux, P[i, u, a, 0, 1] + 0.5 * uy,
                                  P[i, u, a, 0, 2] + 0.5 * uz, C, R, m)
    x0, y0, z0 = _kernels._to_box(P[i, u, a, 0, 0], P[i, u, a, 0, 1], P[i, u, a, 0, 2], C, R, m)
    x1, y1, z1 = 2.0 * mx - x0, 2.0 * my - y0, 2.0 * mz - z0
    return np.sqrt(_kernels._segbox2(x0, y0, z0, x1, y1, z1, H[m, 0], H[m, 1], H[m, 2]))


@numba.njit(cache=True, nogil=True, inline="always")
def _seg_gap2(P, i, u, a, lo0, lo1, lo2, hi0, hi1, hi2):
    """Squared gap between the box of capsule a's core segment at row u and the box (lo, hi)."""
    return _kernels._gap2(min(P[i, u, a, 0, 0], P[i, u, a, 1, 0]),
                          min(P[i, u, a, 0, 1], P[i, u, a, 1, 1]),
                          min(P[i, u, a, 0, 2], P[i, u, a, 1, 2]),
                          max(P[i, u, a, 0, 0], P[i, u, a, 1, 0]),
                          max(P[i, u, a, 0, 1], P[i, u, a, 1, 1]),
                          max(P[i, u, a, 0, 2], P[i, u, a, 1, 2]),
                          lo0, lo1, lo2, hi0, hi1, hi2)


@numba.njit(cache=True, nogil=True, inline="always")
def _pair_gap2(P, i, u, a, j, b):
    return _seg_gap2(P, i, u, a,
                     min(P[j, u, b, 0, 0], P[j, u, b, 1, 0]), min(P[j, u, b, 0, 1], P[j, u, b, 1, 1]),
                     min(P[j, u, b, 0, 2], P[j, u, b, 1, 2]), max(P[j, u, b, 0, 0], P[j, u, b, 1, 0]),
                     max(P[j, u, b, 0, 1], P[j, u, b, 1, 1]), max(P[j, u, b, 0, 2], P[j, u, b, 1, 2]))


@numba.njit(cache=True, nogil=True, inline="always")
def _box_gap2(g, i, a, lo, hi, m):
    """Squared gap between the group box g[i, a] (lo xyz, hi xyz) and the box (lo[m], hi[m])."""
    return _kernels._gap2(g[i, a, 0], g[i, a, 1], g[i, a, 2], g[i, a, 3], g[i, a, 4], g[i, a, 5],
                          lo[m, 0], lo[m, 1], lo[m, 2], hi[m, 0], hi[m, 1], hi[m, 2])


@numba.njit(cache=True, nogil=True, inline="always")
def _caps_gap2(g, i, a, h, j, b):
    return _kernels._gap2(g[i, a, 0], g[i, a, 1], g[i, a, 2], g[i, a, 3], g[i, a, 4], g[i, a, 5],
                          h[j, b, 0], h[j, b, 1], h[j, b, 2], h[j, b, 3], h[j, b, 4], h[j, b, 5])


@numba.njit(cache=True, nogil=True, inline="always")
def _better(dd, q, best, bk):
    """Whether pair q at distance dd replaces (best, bk): smaller, or equal with a lower index."""
    return dd < best or (dd == best and bk >= 0 and q < bk)


# ------------------------------------------------------------------------------------ one block
@numba.njit(cache=True, nogil=True)
def _group_boxes(P, pad, m0, m1, ncap, rad, out):
    """Per arm and capsule over rows [m0, m1): core segment box (out[..., :6]) and radius plus the
    largest inflation (out[..., 6])."""
    for i in range(ncap.shape[0]):
        for a in range(ncap[i]):
            for c in range(3):
                out[i, a, c] = np.inf
                out[i, a, 3 + c] = -np.inf
            fmax = -np.inf
            for u in range(m0, m1):
                fmax = max(fmax, pad[i, u, a])
                for e in range(2):
                    for c in range(3):
                        v = P[i, u, a, e, c]
                        out[i, a, c] = min(out[i, a, c], v)
                        out[i, a, 3 + c] = max(out[i, a, 3 + c], v)
            out[i, a, 6] = rad[i, a] + fmax


@numba.njit(cache=True, nogil=True)
def _block(P, PL, pad, m, s0, ncap, rad, tool, has_local, ctx, spairs, nsp, epairs, nep, C, R, H,
           blo, bhi, riding, bdock, dockish, apairs, margin, bsf_s, bsf_e, bsf_a,
           ds, ks, de, ke, da, ka, gb, gl, hot):
    """Distances of scratch rows [0, m) (samples s0 + u) for every class; updates the running minima."""
    N = ncap.shape[0]
    for g0 in range(0, m, GROUP):
        g1 = min(m, g0 + GROUP)
        _group_boxes(P, pad, g0, g1, ncap, rad, gb)
        if PL.shape[0] > 0:
            _group_boxes(PL, pad, g0, g1, ncap, rad, gl)
        for i in range(N):
            # ---- self: pairs of one arm
            th = max(margin, bsf_s[i])
            nh = 0
            for p in range(nsp[i]):
                a, b = spairs[i, p, 0], spairs[i, p, 1]
                thr = th + gb[i, a, 6] + gb[i, b, 6] + EPS
                if thr <= 0.0 or _caps_gap2(gb, i, a, gb, i, b) >= thr * thr:
                    continue
                hot[nh] = p
                nh += 1
            if nh > 0:
                for u in range(g0, g1):
                    best = max(margin, bsf_s[i])
                    bk = -1
                    for h in range(nh):
                        p = hot[h]
                        a, b = spairs[i, p, 0], spairs[i, p, 1]
                        r_ = (rad[i, a] + pad[i, u, a]) + (rad[i, b] + pad[i, u, b])
                        thr = best + r_ + EPS
                        if thr <= 0.0 or _pair_gap2(P, i, u, a, i, b) >= thr * thr:
                            continue
                        dd = _seg_d(P, i, u, a, i, b) - r_
                        if _better(dd, p, best, bk):
                            best, bk = dd, p
                    if bk >= 0:
                        ds[i, s0 + u] = best
                        ks[i, s0 + u] = bk
                        bsf_s[i] = min(bsf_s[i], best)
            # ---- environment: capsules against boxes (riding boxes against the arm's own frame)
            th = max(margin, bsf_e[i])
            nh = 0
            for p in range(nep[i]):
                a, mb = epairs[i, p, 0], epairs[i, p, 1]
                thr = th + gb[i, a, 6] + EPS
                if thr <= 0.0:
                    continue
                g2 = _box_gap2(gl, i, a, blo, bhi, mb) if riding[mb] else _box_gap2(gb, i, a, blo,
                                                                                    bhi, mb)
                if g2 >= thr * thr:
                    continue
                hot[nh] = p
                nh += 1
            if nh > 0:
                for u in range(g0, g1):
                    cx = ctx[i, s0 + u]
                    best = max(margin, bsf_e[i])
                    bk = -1
                    for h in range(nh):
                        p = hot[h]
                        a, mb = epairs[i, p, 0], epairs[i, p, 1]
                        if cx >= 0 and tool[i, a] and dockish[mb] and bdock[mb] == cx:
                            continue  # the tool at the dock it is changing at: an allowed contact
                        r_ = rad[i, a] + pad[i, u, a]
                        thr = best + r_ + EPS
                        if thr <= 0.0:
                            continue
                        Q = PL if riding[mb] else P
                        if _seg_gap2(Q, i, u, a, blo[mb, 0], blo[mb, 1], blo[mb, 2], bhi[mb, 0],
                                     bhi[mb, 1], bhi[mb, 2]) >= thr * thr:
                            continue
                        dd = _box_d(Q, i, u, a, C, R, H, mb) - r_
                        if _better(dd, p, best, bk):
                            best, bk = dd, p
                    if bk >= 0:
                        de[i, s0 + u] = best
                        ke[i, s0 + u] = bk
                        bsf_e[i] = min(bsf_e[i], best)
        # ---- arm-arm: every capsule pair of two arms
        for ap in range(apairs.shape[0]):
            i, j = apairs[ap, 0], apairs[ap, 1]
            th = max(margin, bsf_a[ap])
            lo0 = lo1 = lo2 = np.inf
            hi0 = hi1 = hi2 = -np.inf
            rj = -np.inf
            for b in range(ncap[j]):
                lo0, lo1, lo2 = min(lo0, gb[j, b, 0]), min(lo1, gb[j, b, 1]), min(lo2, gb[j, b, 2])
                hi0, hi1, hi2 = max(hi0, gb[j, b, 3]), max(hi1, gb[j, b, 4]), max(hi2, gb[j, b, 5])
                rj = max(rj, gb[j, b, 6])
            nh = 0
            for a in range(ncap[i]):
                thr = th + gb[i, a, 6] + rj + EPS
                if thr <= 0.0 or _kernels._gap2(gb[i, a, 0], gb[i, a, 1], gb[i, a, 2], gb[i, a, 3],
                                                gb[i, a, 4], gb[i, a, 5], lo0, lo1, lo2, hi0, hi1,
                                                hi2) >= thr * thr:
                    continue
                for b in range(ncap[j]):
                    thr = th + gb[i, a, 6] + gb[j, b, 6] + EPS
                    if thr <= 0.0 or _caps_gap2(gb, i, a, gb, j, b) >= thr * thr:
                        continue
                    hot[nh] = a * ncap[j] + b
                    nh += 1
            if nh == 0:
                continue
            for u in range(g0, g1):
                best = max(margin, bsf_a[ap])
                bk = -1
                for h in range(nh):
                    p = hot[h]
                    a, b = p // ncap[j], p % ncap[j]
                    r_ = (rad[i, a] + pad[i, u, a]) + (rad[j, b] + pad[j, u, b])
                    thr = best + r_ + EPS
                    if thr <= 0.0 or _pair_gap2(P, i, u, a, j, b) >= thr * thr:
                        continue
                    dd = _seg_d(P, i, u, a, j, b) - r_
                    if _better(dd, p, best, bk):
                        best, bk = dd, p
                if bk >= 0:
                    da[ap, s0 + u] = best
                    ka[ap, s0 + u] = bk
                    bsf_a[ap] = min(bsf_a[ap], best)


@numba.njit(cache=True, nogil=True)
def _outputs(N, NP, T):
    return (np.full((N, T), np.inf), np.full((N, T), -1, np.int64), np.full((N, T), np.inf),
            np.full((N, T), -1, np.int64), np.full((NP, T), np.inf), np.full((NP, T), -1, np.int64))


@numba.njit(cache=True, nogil=True)
def _scratch(N, L, P_max, any_local):
    P = np.zeros((N, BLOCK + 2, L, 2, 3))
    PL = np.zeros((N if any_local else 0, BLOCK + 2, L, 2, 3))
    pad = np.zeros((N, BLOCK, L))
    gb = np.empty((N, L, 7))
    gl = np.empty((N, L, 7))
    hot = np.empty(max(P_max, 1), np.int64)
    return P, PL, pad, gb, gl, hot


# ------------------------------------------------------------------------------------ drivers
@numba.njit(cache=True, nogil=True, parallel=True)
def check_joints(q, dof, pre, axes, tip, bases, bidx, fingers, pen, has_local, frames, local, nj,
                 lever, cushion, capstate, ncap, rad, tool, ctx, spairs, nsp, epairs, nep, C, R, H,
                 blo, bhi, riding, bdock, dockish, apairs, margin):
    """The check from joint samples: forward kinematics, motion bound and distances per block.

    Parameters (N arms, T samples, padded to the largest dof D, capsule count L, pair counts)
    ----------
    q : (N, T, D) joints (rad); dof : (N,); pre, axes, tip : (N, D, 4, 4), (N, D, 3), (N, 4, 4) the
        chains (see :func:`_fk.capsule_points`); bases : (N, B, 4, 4) base poses, bidx : (N, T) which one.
    fingers : (N, T) int8 (0 open, 1 closed); pen : (N, T) bool, a pen is held.
    has_local : (N,) bool, also the end points in the arm's own base frame (riding boxes).
    frames, local, nj, lever, cushion : (N, L), (N, L, 2, 3), (N, L), (N, L), (N, L) per capsule: link
        frame, end points in it, joints that move it, largest lever arm, spline cushion (m).
    capstate : (N, L) int8, when a capsule exists (0 always, 1 fingers open, 2 closed, 3 pen held).
    ncap, rad, tool : (N,), (N, L), (N, L) capsule count, radius (m), part of the tool.
    ctx : (N, T) int64, dock of the tool change at each sample, else -1.
    spairs, nsp : (N, S, 2), (N,) self pairs; epairs, nep : (N, E, 2), (N,) (capsule, box) pairs.
    C, R, H, blo, bhi : (M, 3), (M, 3, 3), (M, 3), (M, 3), (M, 3) boxes and their world boxes;
        riding : (M,) bool (in the arm's base frame); bdock : (M,) int64; dockish : (M,) bool (a dock
        holder or dock pen).
    apairs : (K, 2) int64 arm pairs (i, j); pair index of capsules (a, b) is ``a * ncap[j] + b``.
    margin : float (m).

    Returns
    -------
    ds, ks, de, ke : (N, T) self and environment distance (m) and pair index per sample (+inf, -1
        where not needed); da, ka : (K, T) the same for arm pairs.
    """
    N, T = q.shape[0], q.shape[1]
    L = rad.shape[1]
    NP = apairs.shape[0]
    ds, ks, de, ke, da, ka = _outputs(N, NP, T)
    pmax = max(spairs.shape[1], epairs.shape[1], L * L)
    any_local = False
    for i in range(N):
        any_local = any_local or has_local[i]
    n_out = (T + OUTER - 1) // OUTER
    for oc in numba.prange(n_out):
        P, PL, pad, gb, gl, hot = _scratch(N, L, pmax, any_local)
        F = np.zeros((pre.shape[1] + 2, 4, 4))
        eye = np.eye(4).reshape((1, 4, 4))
        bsf_s = np.full(N, np.inf)
        bsf_e = np.full(N, np.inf)
        bsf_a = np.full(max(NP, 1), np.inf)
        o1 = min(T, (oc + 1) * OUTER)
        for s0 in range(oc * OUTER, o1, BLOCK):
            m = min(o1, s0 + BLOCK) - s0
            for i in range(N):
                # this arm's arrays, taken once per block (a view costs reference counting)
                n_l, d_i = ncap[i], dof[i]
                qi, pi, ai, ti, bi, xi = q[i], pre[i], axes[i], tip[i], bases[i], bidx[i]
                fi, li_, ri, ji, vi, ci = frames[i], local[i], rad[i], nj[i], lever[i], cushion[i]
                for u in range(m + 1):
                    t = s0 + u
                    if t >= T:
                        break
                    _fk.fk_sample(qi, t, d_i, pi, ai, ti, bi, xi[t], fi, li_, n_l, F, P, i, u)
                    if has_local[i]:
                        _fk.fk_sample(qi, t, d_i, pi, ai, ti, eye, 0, fi, li_, n_l, F, PL, i, u)
                for u in range(m):
                    t = s0 + u
                    if t < T - 1:
                        _fk.bound_sample(P, i, u, u + 1, qi, t, t + 1, ri, ji, vi, ci, n_l, pad, u)
                    elif T > 1:  # the last sample keeps the bound of the step before it
                        _fk.fk_sample(qi, t - 1, d_i, pi, ai, ti, bi, xi[t - 1], fi, li_, n_l, F, P,
                                      i, BLOCK + 1)
                        _fk.bound_sample(P, i, BLOCK + 1, u, qi, t - 1, t, ri, ji, vi, ci, n_l, pad, u)
                    else:
                        for li in range(n_l):
                            pad[i, u, li] = ci[li]
                    f, hp = fingers[i, t], pen[i, t]
                    for li in range(n_l):
                        st = capstate[i, li]
                        if (st == 1 and f != 0) or (st == 2 and f != 1) or (st == 3 and not hp):
                            pad[i, u, li] = OFF
            _block(P, PL, pad, m, s0, ncap, rad, tool, has_local, ctx, spairs, nsp, epairs, nep, C, R,
                   H, blo, bhi, riding, bdock, dockish, apairs, margin, bsf_s, bsf_e, bsf_a,
                   ds, ks, de, ke, da, ka, gb, gl, hot)
    return ds, ks, de, ke, da, ka


@numba.njit(cache=True, nogil=True, parallel=True)
def check_points(pts, infl, locs, has_local, ncap, rad, tool, ctx, spairs, nsp, epairs, nep, C, R,
                 H, blo, bhi, riding, bdock, dockish, apairs, margin):
    """:func:`check_joints` from given end points ``pts`` (tuple of (T, L_i, 2, 3)) and inflations
    ``infl`` (tuple of (T, L_i)); ``locs`` (tuple) has the end points in each arm's base frame where
    ``has_local`` (any array elsewhere)."""
    N, T = len(ncap), ctx.shape[1]
    L = rad.shape[1]
    NP = apairs.shape[0]
    ds, ks, de, ke, da, ka = _outputs(N, NP, T)
    pmax = max(spairs.shape[1], epairs.shape[1], L * L)
    any_local = False
    for i in range(N):
        any_local = any_local or has_local[i]
    n_out = (T + OUTER - 1) // OUTER
    for oc in numba.prange(n_out):
        P, PL, pad, gb, gl, hot = _scratch(N, L, pmax, any_local)
        bsf_s = np.full(N, np.inf)
        bsf_e = np.full(N, np.inf)
        bsf_a = np.full(max(NP, 1), np.inf)
        o1 = min(T, (oc + 1) * OUTER)
        for s0 in range(oc * OUTER, o1, BLOCK):
            m = min(o1, s0 + BLOCK) - s0
            for i in range(N):
                A, IA, AL = pts[i], infl[i], locs[i]
                for u in range(m):
                    for li in range(ncap[i]):
                        pad[i, u, li] = IA[s0 + u, li]
                        for e in range(2):
                            for c in range(3):
                                P[i, u, li, e, c] = A[s0 + u, li, e, c]
                                if has_local[i]:
                                    PL[i, u, li, e, c] = AL[s0 + u, li, e, c]
            _block(P, PL, pad, m, s0, ncap, rad, tool, has_local, ctx, spairs, nsp, epairs, nep, C, R,
                   H, blo, bhi, riding, bdock, dockish, apairs, margin, bsf_s, bsf_e, bsf_a,
                   ds, ks, de, ke, da, ka, gb, gl, hot)
    return ds, ks, de, ke, da, ka
