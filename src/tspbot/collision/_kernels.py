"""Numeric core of the collision checks: capsule and box distances over timelines and swept sets.

A body is a set of capsules (segment ``p0``-``p1`` and radius ``r``); the environment adds oriented
boxes (centre ``c`` (3,), rotation ``R`` (3, 3) whose columns are the box axes in the world, half
extents ``h`` (3,)). Lengths are metres, arrays float64. The surface distance of two shapes is the
distance of their core segments (or segment and box) minus the radii: a negative value is a lower
bound of the penetration depth and is reported as computed.

Each kernel has a plain numpy reference with a ``_ref`` suffix, for the tests.
"""

from __future__ import annotations

import numba
import numpy as np

# Squared length (m^2) below which a segment is treated as a point (a 1e-12 m error at most).
_EPS2 = 1e-24
# sin^2 of the angle between segments below which the four endpoint candidates are also tried:
# the line solution loses accuracy there, and each candidate is a real point pair (never too near).
_NEAR_PARALLEL = 1e-6
# Samples per parallel work item of the timeline kernels (scratch arrays are per item).
_CHUNK_T = 512
# Samples per chunk of the swept-set hierarchy.
_CHUNK_S = 16


# ------------------------------------------------------------------------------------- primitives


@numba.njit(cache=True, nogil=True)
def _clamp01(x: float) -> float:
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@numba.njit(cache=True, nogil=True)
def _segseg(p0x, p0y, p0z, p1x, p1y, p1z, q0x, q0y, q0z, q1x, q1y, q1z):
    """Squared distance (m^2) of segments [p0, p1], [q0, q1] and the parameters s, t in [0, 1]."""
    ux, uy, uz = p1x - p0x, p1y - p0y, p1z - p0z
    vx, vy, vz = q1x - q0x, q1y - q0y, q1z - q0z
    wx, wy, wz = p0x - q0x, p0y - q0y, p0z - q0z
    a = ux * ux + uy * uy + uz * uz
    e = vx * vx + vy * vy + vz * vz
    f = vx * wx + vy * wy + vz * wz
    b = 0.0
    c = 0.0
    near = False
    if a <= _EPS2:
        s = 0.0
        t = _clamp01(f / e) if e > _EPS2 else 0.0
    else:
        c = ux * wx + uy * wy + uz * wz
        if e <= _EPS2:
            t = 0.0
            s = _clamp01(-c / a)
        else:
            b = ux * vx + uy * vy + uz * vz
            denom = a * e - b * b
            near = denom <= _NEAR_PARALLEL * a * e
            # (anti)parallel within rounding: any s is a line solution; the re-clamping picks t
            s = _clamp01((b * f - c * e) / denom) if denom > 1e-15 * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    dx, dy, dz = wx + s * ux - t * vx, wy + s * uy - t * vy, wz + s * uz - t * vz
    d2 = dx * dx + dy * dy + dz * dz
    if near:
        # p0 and p1 against [q0, q1], then q0 and q1 against [p0, p1]
        tt = _clamp01(f / e)
        dx, dy, dz = wx - tt * vx, wy - tt * vy, wz - tt * vz
        dd = dx * dx + dy * dy + dz * dz
        if dd < d2:
            d2, s, t = dd, 0.0, tt
        tt = _clamp01((f + b) / e)
        dx, dy, dz = wx + ux - tt * vx, wy + uy - tt * vy, wz + uz - tt * vz
        dd = dx * dx + dy * dy + dz * dz
        if dd < d2:
            d2, s, t = dd, 1.0, tt
        ss = _clamp01(-c / a)
        dx, dy, dz = wx + ss * ux, wy + ss * uy, wz + ss * uz
        dd = dx * dx + dy * dy + dz * dz
        if dd < d2:
            d2, s, t = dd, ss, 0.0
        ss = _clamp01((b - c) / a)
        dx, dy, dz = wx + ss * ux - vx, wy + ss * uy - vy, wz + ss * uz - vz
        dd = dx * dx + dy * dy + dz * dz
        if dd < d2:
            d2, s, t = dd, ss, 1.0
    return d2, s, t


@numba.njit(cache=True, nogil=True)
def segment_segment(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray,
                    q1: np.ndarray) -> tuple[float, float, float]:
    """Distance between segments [p0, p1] and [q0, q1] (each (3,), m) and the closest parameters.

    Returns
    -------
    d : float
        Distance in m, ``|p0 + s (p1 - p0) - q0 - t (q1 - q0)|``.
    s, t : float
        Parameters in [0, 1] of the closest points.
    """
    d2, s, t = _segseg(p0[0], p0[1], p0[2], p1[0], p1[1], p1[2],
                       q0[0], q0[1], q0[2], q1[0], q1[1], q1[2])
    return np.sqrt(d2), s, t


@numba.njit(cache=True, nogil=True)
def _slab(u0, u1, h, lo, hi):
    """Clip the parameter interval [lo, hi] of a segment to the slab |x| <= h of one axis."""
    du = u1 - u0
    if du == 0.0:
        if u0 < -h or u0 > h:
            return 1.0, 0.0
        return lo, hi
    ta = (-h - u0) / du
    tb = (h - u0) / du
    if ta > tb:
        ta, tb = tb, ta
    return max(lo, ta), min(hi, tb)


@numba.njit(cache=True, nogil=True)
def _point_box2(x, y, z, hx, hy, hz):
    """Squared distance from a point to the box |x| <= h, both in the box frame."""
    acc = 0.0
    dx = abs(x) - hx
    if dx > 0.0:
        acc += dx * dx
    dy = abs(y) - hy
    if dy > 0.0:
        acc += dy * dy
    dz = abs(z) - hz
    if dz > 0.0:
        acc += dz * dz
    return acc


@numba.njit(cache=True, nogil=True)
def _edges2(x0, y0, z0, x1, y1, z1, hx, hy, hz, best):
    """Least of ``best`` and the squared distances from the segment to the 4 edges along x."""
    for sy in (-1.0, 1.0):
        for sz in (-1.0, 1.0):
            ey, ez = sy * hy, sz * hz
            d2, _, _ = _segseg(x0, y0, z0, x1, y1, z1, -hx, ey, ez, hx, ey, ez)
            if d2 < best:
                best = d2
    return best


@numba.njit(cache=True, nogil=True)
def _segbox2(x0, y0, z0, x1, y1, z1, hx, hy, hz):
    """Squared distance from a segment to the solid box |x| <= h, both in the box frame."""
    lo, hi = _slab(x0, x1, hx, 0.0, 1.0)
    if lo <= hi:
        lo, hi = _slab(y0, y1, hy, lo, hi)
    if lo <= hi:
        lo, hi = _slab(z0, z1, hz, lo, hi)
    if lo <= hi:
        return 0.0
    # Both ends in the region of one face (within the other two extents, beyond the same face): every
    # point's nearest box point is on that face, so the distance is the nearer end's (a table under
    # an arm: the common case, without the 12 edge distances).
    if abs(x0) <= hx and abs(x1) <= hx and abs(y0) <= hy and abs(y1) <= hy and z0 * z1 > 0.0:
        e = min(abs(z0), abs(z1)) - hz
        return e * e
    if abs(y0) <= hy and abs(y1) <= hy and abs(z0) <= hz and abs(z1) <= hz and x0 * x1 > 0.0:
        e = min(abs(x0), abs(x1)) - hx
        return e * e
    if abs(z0) <= hz and abs(z1) <= hz and abs(x0) <= hx and abs(x1) <= hx and y0 * y1 > 0.0:
        e = min(abs(y0), abs(y1)) - hy
        return e * e
    # Outside the box the distance along the segment is convex and linear over each face region,
    # so its minimum is at an endpoint or where the nearest box point is on an edge.
    best = min(_point_box2(x0, y0, z0, hx, hy, hz), _point_box2(x1, y1, z1, hx, hy, hz))
    best = _edges2(x0, y0, z0, x1, y1, z1, hx, hy, hz, best)
    best = _edges2(y0, z0, x0, y1, z1, x1, hy, hz, hx, best)
    best = _edges2(z0, x0, y0, z1, x1, y1, hz, hx, hy, best)
    return best


@numba.njit(cache=True, nogil=True)
def _to_box(px, py, pz, C, R, m):
    """World point to the frame of box ``m`` of the stacks C (M, 3), R (M, 3, 3)."""
    dx, dy, dz = px - C[m, 0], py - C[m, 1], pz - C[m, 2]
    return (R[m, 0, 0] * dx + R[m, 1, 0] * dy + R[m, 2, 0] * dz,
            R[m, 0, 1] * dx + R[m, 1, 1] * dy + R[m, 2, 1] * dz,
            R[m, 0, 2] * dx + R[m, 1, 2] * dy + R[m, 2, 2] * dz)


@numba.njit(cache=True, nogil=True)
def segment_box(p0: np.ndarray, p1: np.ndarray, c: np.ndarray, R: np.ndarray,
                h: np.ndarray) -> float:
    """Distance (m) from the segment [p0, p1] (each (3,)) to a solid oriented box.

    ``c`` (3,) is the centre, ``R`` (3, 3) has the box axes in the world as columns and ``h`` (3,)
    holds the half extents. 0 when the segment touches or enters the box.
    """
    x0 = R[0, 0] * (p0[0] - c[0]) + R[1, 0] * (p0[1] - c[1]) + R[2, 0] * (p0[2] - c[2])
    y0 = R[0, 1] * (p0[0] - c[0]) + R[1, 1] * (p0[1] - c[1]) + R[2, 1] * (p0[2] - c[2])
    z0 = R[0, 2] * (p0[0] - c[0]) + R[1, 2] * (p0[1] - c[1]) + R[2, 2] * (p0[2] - c[2])
    x1 = R[0, 0] * (p1[0] - c[0]) + R[1, 0] * (p1[1] - c[1]) + R[2, 0] * (p1[2] - c[2])
    y1 = R[0, 1] * (p1[0] - c[0]) + R[1, 1] * (p1[1] - c[1]) + R[2, 1] * (p1[2] - c[2])
    z1 = R[0, 2] * (p1[0] - c[0]) + R[1, 2] * (p1[1] - c[1]) + R[2, 2] * (p1[2] - c[2])
    return np.sqrt(_segbox2(x0, y0, z0, x1, y1, z1, h[0], h[1], h[2]))


# ------------------------------------------------------------------------------------- checks


@numba.njit(cache=True, nogil=True)
def _check_capsules(A, r, infl):
    if A.shape[2] != 2 or A.shape[3] != 3:
        raise ValueError("capsule endpoints must have shape (N, L, 2, 3)")
    if r.shape[0] != A.shape[1]:
        raise ValueError("radii must have shape (L,)")
    if infl.shape[0] != A.shape[0] or infl.shape[1] != A.shape[1]:
        raise ValueError("inflation must have shape (N, L)")


@numba.njit(cache=True, nogil=True)
def _check_pairs(pairs, na, nb):
    if pairs.shape[1] != 2:
        raise ValueError("pairs must have shape (P, 2)")
    for q in range(pairs.shape[0]):
        if pairs[q, 0] < 0 or pairs[q, 0] >= na or pairs[q, 1] < 0 or pairs[q, 1] >= nb:
            raise IndexError("pair index out of range")


@numba.njit(cache=True, nogil=True)
def _spheres(A, T0, T1, out):
    """Bounding spheres of the core segments of samples [T0, T1): out (T1 - T0, L, 4)."""
    for t in range(T0, T1):
        for a in range(A.shape[1]):
            ux = A[t, a, 1, 0] - A[t, a, 0, 0]
            uy = A[t, a, 1, 1] - A[t, a, 0, 1]
            uz = A[t, a, 1, 2] - A[t, a, 0, 2]
            out[t - T0, a, 0] = A[t, a, 0, 0] + 0.5 * ux
            out[t - T0, a, 1] = A[t, a, 0, 1] + 0.5 * uy
            out[t - T0, a, 2] = A[t, a, 0, 2] + 0.5 * uz
            out[t - T0, a, 3] = 0.5 * np.sqrt(ux * ux + uy * uy + uz * uz)


@numba.njit(cache=True, nogil=True)
def _aabbs(A, T0, T1, out):
    """Boxes of the core segments of samples [T0, T1): out (T1 - T0, L, 6), lo xyz then hi xyz."""
    for t in range(T0, T1):
        for a in range(A.shape[1]):
            for c in range(3):
                x0, x1 = A[t, a, 0, c], A[t, a, 1, c]
                out[t - T0, a, c] = min(x0, x1)
                out[t - T0, a, 3 + c] = max(x0, x1)


@numba.njit(cache=True, nogil=True)
def _gap2(lo0, lo1, lo2, hi0, hi1, hi2, mo0, mo1, mo2, mi0, mi1, mi2):
    """Squared gap (m^2) between the boxes (lo, hi) and (mo, mi)."""
    # max, not if: the signs are unpredictable and a mispredicted branch costs more than the test
    gx = max(max(mo0 - hi0, lo0 - mi0), 0.0)
    gy = max(max(mo1 - hi1, lo1 - mi1), 0.0)
    gz = max(max(mo2 - hi2, lo2 - mi2), 0.0)
    return gx * gx + gy * gy + gz * gz


@numba.njit(cache=True, nogil=True)
def _sample_boxes(A, r, infl, t, out):
    """Per capsule of sample t: segment box and radius plus inflation, out (7, L)."""
    for a in range(A.shape[1]):
        for c in range(3):
            x0, x1 = A[t, a, 0, c], A[t, a, 1, c]
            out[c, a] = min(x0, x1)
            out[3 + c, a] = max(x0, x1)
        out[6, a] = r[a] + infl[t, a]


@numba.njit(cache=True, nogil=True)
def _capsule_d(A, i, a, B, j, b):
    """Distance (m) of the core segments of capsule a of A[i] and capsule b of B[j]."""
    d2, _, _ = _segseg(A[i, a, 0, 0], A[i, a, 0, 1], A[i, a, 0, 2],
                       A[i, a, 1, 0], A[i, a, 1, 1], A[i, a, 1, 2],
                       B[j, b, 0, 0], B[j, b, 0, 1], B[j, b, 0, 2],
                       B[j, b, 1, 0], B[j, b, 1, 1], B[j, b, 1, 2])
    return np.sqrt(d2)


@numba.njit(cache=True, nogil=True)
def _nth(n, prev):
    """The n-th pair to try: the previous sample's best first, then the rest in order."""
    if n == 0:
        return prev
    return n - 1 if n <= prev else n


# ------------------------------------------------------------------------------------- timelines


@numba.njit(cache=True, nogil=True, parallel=True)
def pairs_min(A: np.ndarray, ra: np.ndarray, ia: np.ndarray, B: np.ndarray, rb: np.ndarray,
              ib: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the least surface distance over capsule pairs of two bodies.

    Parameters
    ----------
    A, B : (T, La, 2, 3), (T, Lb, 2, 3)
        Capsule endpoints (m) of each body at each of T samples. B may be A (self-collision).
    ra, rb : (La,), (Lb,)
        Capsule radii (m).
    ia, ib : (T, La), (T, Lb)
        Per-sample extra radius (m), e.g. a bound on the motion between samples.
    pairs : (P, 2) int64
        Capsule index in A, capsule index in B.

    Returns
    -------
    d : (T,)
        ``min over pairs of segdist - ra - ia - rb - ib`` (m); +inf when P is 0.
    k : (T,) int64
        Index into ``pairs`` of a pair attaining it; -1 when P is 0.

    Notes
    -----
    Per sample the previous sample's nearest pair is computed first; then a capsule of A is
    skipped when the box around all of B's segments is too far, and a pair when the gap of the two
    segment boxes is. A very negative inflation switches a capsule off (its distances become huge).
    """
    T, La, Lb, P = A.shape[0], A.shape[1], B.shape[1], pairs.shape[0]
    _check_capsules(A, ra, ia)
    _check_capsules(B, rb, ib)
    if B.shape[0] != T:
        raise ValueError("A and B must have the same number of samples")
    _check_pairs(pairs, La, Lb)
    d = np.full(T, np.inf)
    k = np.full(T, -1, np.int64)
    if P == 0:
        return d, k
    # pair index of each (a, b), the first one where a pair is listed twice
    idx = np.full((La, Lb), -1, np.int64)
    for q in range(P - 1, -1, -1):
        idx[pairs[q, 0], pairs[q, 1]] = q
    nch = (T + _CHUNK_T - 1) // _CHUNK_T
    for ch in numba.prange(nch):
        # per capsule of the current sample: segment box (lo xyz, hi xyz) and radius + inflation
        ba = np.empty((7, La))
        bb = np.empty((7, Lb))
        pa = -1
        pb = -1
        for t in range(ch * _CHUNK_T, min(T, (ch + 1) * _CHUNK_T)):
            _sample_boxes(A, ra, ia, t, ba)
            _sample_boxes(B, rb, ib, t, bb)
            # B's whole-body box and largest radius: one test clears all of a's pairs at once
            lx = ly = lz = np.inf
            hx = hy = hz = -np.inf
            rbmax = 0.0
            for b in range(Lb):
                lx, ly, lz = min(lx, bb[0, b]), min(ly, bb[1, b]), min(lz, bb[2, b])
                hx, hy, hz = max(hx, bb[3, b]), max(hy, bb[4, b]), max(hz, bb[5, b])
                rbmax = max(rbmax, bb[6, b])
            best = np.inf
            bk = -1
            if pa >= 0:
                # the previous sample's nearest pair first: a tight bound from the start
                best = _capsule_d(A, t, pa, B, t, pb) - (ba[6, pa] + bb[6, pb])
                bk = idx[pa, pb]
            for a in range(La):
                thr = best + ba[6, a] + rbmax
                if thr <= 0.0 or _gap2(ba[0, a], ba[1, a], ba[2, a], ba[3, a], ba[4, a], ba[5, a],
                                       lx, ly, lz, hx, hy, hz) >= thr * thr:
                    continue
                for b in range(Lb):
                    q = idx[a, b]
                    if q < 0 or (a == pa and b == pb):
                        continue
                    rad = ba[6, a] + bb[6, b]
                    thr = best + rad
                    # The gap of the segments' boxes bounds their distance from below; on
                    # arm-like bodies it is about twice as selective as bounding spheres.
                    if thr <= 0.0 or _gap2(ba[0, a], ba[1, a], ba[2, a], ba[3, a], ba[4, a],
                                           ba[5, a], bb[0, b], bb[1, b], bb[2, b], bb[3, b],
                                           bb[4, b], bb[5, b]) >= thr * thr:
                        continue
                    dd = _capsule_d(A, t, a, B, t, b) - rad
                    if dd < best:
                        best = dd
                        bk = q
            d[t] = best
            k[t] = bk
            if bk >= 0:
                pa, pb = pairs[bk, 0], pairs[bk, 1]
    return d, k


@numba.njit(cache=True, nogil=True, parallel=True)
def pairs_min_noprune(A: np.ndarray, ra: np.ndarray, ia: np.ndarray, B: np.ndarray,
                      rb: np.ndarray, ib: np.ndarray,
                      pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pairs_min` with every exact segment distance computed (the benchmark's baseline)."""
    T, La, Lb, P = A.shape[0], A.shape[1], B.shape[1], pairs.shape[0]
    _check_capsules(A, ra, ia)
    _check_capsules(B, rb, ib)
    if B.shape[0] != T:
        raise ValueError("A and B must have the same number of samples")
    _check_pairs(pairs, La, Lb)
    d = np.full(T, np.inf)
    k = np.full(T, -1, np.int64)
    for t in numba.prange(T):
        best = np.inf
        bk = -1
        for q in range(P):
            a, b = pairs[q, 0], pairs[q, 1]
            dd = _capsule_d(A, t, a, B, t, b) - ((ra[a] + ia[t, a]) + (rb[b] + ib[t, b]))
            if dd < best:
                best = dd
                bk = q
        d[t] = best
        k[t] = bk
    return d, k


@numba.njit(cache=True, nogil=True, parallel=True)
def boxes_min(A: np.ndarray, ra: np.ndarray, ia: np.ndarray, C: np.ndarray, R: np.ndarray,
              H: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the least surface distance between capsules of a body and static boxes.

    Parameters
    ----------
    A : (T, La, 2, 3)
        Capsule endpoints (m) at each of T samples.
    ra : (La,)
        Capsule radii (m).
    ia : (T, La)
        Per-sample extra radius (m).
    C, R, H : (M, 3), (M, 3, 3), (M, 3)
        Box centres, rotations (box axes as columns) and half extents (m).
    pairs : (P, 2) int64
        Capsule index, box index.

    Returns
    -------
    d : (T,)
        ``min over pairs of segment_box - ra - ia`` (m); +inf when P is 0.
    k : (T,) int64
        Index into ``pairs`` of a pair attaining it; -1 when P is 0.
    """
    T, La, M, P = A.shape[0], A.shape[1], C.shape[0], pairs.shape[0]
    _check_capsules(A, ra, ia)
    if C.shape[1] != 3 or R.shape[0] != M or R.shape[1] != 3 or R.shape[2] != 3:
        raise ValueError("boxes must have C (M, 3), R (M, 3, 3), H (M, 3)")
    if H.shape[0] != M or H.shape[1] != 3:
        raise ValueError("boxes must have C (M, 3), R (M, 3, 3), H (M, 3)")
    _check_pairs(pairs, La, M)
    d = np.full(T, np.inf)
    k = np.full(T, -1, np.int64)
    if P == 0:
        return d, k
    hn = np.empty(M)
    for m in range(M):
        hn[m] = np.sqrt(H[m, 0] ** 2 + H[m, 1] ** 2 + H[m, 2] ** 2)
    nch = (T + _CHUNK_T - 1) // _CHUNK_T
    for ch in numba.prange(nch):
        t0 = ch * _CHUNK_T
        t1 = min(T, t0 + _CHUNK_T)
        sa = np.empty((t1 - t0, La, 4))
        _spheres(A, t0, t1, sa)
        prev = 0
        for t in range(t0, t1):
            u = t - t0
            best = np.inf
            bk = -1
            for n in range(P):
                q = _nth(n, prev)
                a, m = pairs[q, 0], pairs[q, 1]
                rad = ra[a] + ia[t, a]
                thr = best + rad + sa[u, a, 3]
                if thr <= 0.0:
                    continue
                # bounding sphere of the box first, then the box itself
                dx = sa[u, a, 0] - C[m, 0]
                dy = sa[u, a, 1] - C[m, 1]
                dz = sa[u, a, 2] - C[m, 2]
                thb = thr + hn[m]
                if dx * dx + dy * dy + dz * dz >= thb * thb:
                    continue
                mx, my, mz = _to_box(sa[u, a, 0], sa[u, a, 1], sa[u, a, 2], C, R, m)
                if _point_box2(mx, my, mz, H[m, 0], H[m, 1], H[m, 2]) >= thr * thr:
                    continue
                x0, y0, z0 = _to_box(A[t, a, 0, 0], A[t, a, 0, 1], A[t, a, 0, 2], C, R, m)
                # the other endpoint mirrors the first about the midpoint (no second transform)
                x1, y1, z1 = 2.0 * mx - x0, 2.0 * my - y0, 2.0 * mz - z0
                dd = np.sqrt(_segbox2(x0, y0, z0, x1, y1, z1, H[m, 0], H[m, 1], H[m, 2])) - rad
                if dd < best:
                    best = dd
                    bk = q
            d[t] = best
            k[t] = bk
            if bk >= 0:
                prev = bk
    return d, k


# ------------------------------------------------------------------------------------- swept sets


@numba.njit(cache=True, nogil=True)
def _chunk_boxes(A, r, infl, used, size):
    """Per chunk of ``size`` samples: capsule segment AABBs and radii, and their union over used.

    Returns box (nc * L, 6) (lo xyz, hi xyz; row ch * L + a), rad (nc, L) (radius plus the chunk's
    largest inflation), body (nc, 6) and brad (nc,) over the capsules flagged in ``used``.
    """
    N, L = A.shape[0], A.shape[1]
    nc = (N + size - 1) // size
    box = np.empty((nc * L, 6))
    rad = np.empty((nc, L))
    body = np.empty((nc, 6))
    brad = np.zeros(nc)
    for ch in range(nc):
        for c in range(3):
            body[ch, c] = np.inf
            body[ch, 3 + c] = -np.inf
        for a in range(L):
            w = ch * L + a
            for c in range(3):
                box[w, c] = np.inf
                box[w, 3 + c] = -np.inf
            rmax = 0.0
            for i in range(ch * size, min(N, (ch + 1) * size)):
                rmax = max(rmax, infl[i, a])
                for e in range(2):
                    for c in range(3):
                        box[w, c] = min(box[w, c], A[i, a, e, c])
                        box[w, 3 + c] = max(box[w, 3 + c], A[i, a, e, c])
            rad[ch, a] = r[a] + rmax
            if used[a]:
                brad[ch] = max(brad[ch], rad[ch, a])
                for c in range(3):
                    body[ch, c] = min(body[ch, c], box[w, c])
                    body[ch, 3 + c] = max(body[ch, 3 + c], box[w, 3 + c])
    return box, rad, body, brad


@numba.njit(cache=True, nogil=True)
def sets_min(A: np.ndarray, ra: np.ndarray, ia: np.ndarray, B: np.ndarray, rb: np.ndarray,
             ib: np.ndarray, pairs: np.ndarray, stop: float) -> tuple[float, int, int, int]:
    """Least surface distance between two swept bodies: over all sample pairs and capsule pairs.

    Parameters
    ----------
    A, B : (Na, La, 2, 3), (Nb, Lb, 2, 3)
        Capsule endpoints (m) of each body at its samples.
    ra, rb : (La,), (Lb,)
        Capsule radii (m).
    ia, ib : (Na, La), (Nb, Lb)
        Per-sample extra radius (m).
    pairs : (P, 2) int64
        Capsule index in A, capsule index in B.
    stop : float
        Return as soon as a distance below ``stop`` is found (m); ``-inf`` for the exact minimum.

    Returns
    -------
    d : float
        The least ``segdist - ra - ia - rb - ib`` (m) when it is at least ``stop``; otherwise some
        value below ``stop``. +inf when Na, Nb or P is 0.
    i, j, k : int
        Sample of A, sample of B and index into ``pairs`` attaining ``d``; -1 when there are none.

    Notes
    -----
    Samples are grouped in chunks of 16 with per-chunk capsule boxes; chunk pairs are visited in
    increasing order of a lower bound, so the work and memory grow with (Na / 16) (Nb / 16).
    """
    Na, La, Nb, Lb, P = A.shape[0], A.shape[1], B.shape[0], B.shape[1], pairs.shape[0]
    _check_capsules(A, ra, ia)
    _check_capsules(B, rb, ib)
    _check_pairs(pairs, La, Lb)
    if Na == 0 or Nb == 0 or P == 0:
        return np.inf, -1, -1, -1
    usea = np.zeros(La, np.bool_)
    useb = np.zeros(Lb, np.bool_)
    for q in range(P):
        usea[pairs[q, 0]] = True
        useb[pairs[q, 1]] = True
    sa = np.empty((Na, La, 6))
    sb = np.empty((Nb, Lb, 6))
    _aabbs(A, 0, Na, sa)
    _aabbs(B, 0, Nb, sb)
    boxa, rada, bodya, brada = _chunk_boxes(A, ra, ia, usea, _CHUNK_S)
    boxb, radb, bodyb, bradb = _chunk_boxes(B, rb, ib, useb, _CHUNK_S)
    nca, ncb = bodya.shape[0], bodyb.shape[0]
    # Lower bounds are of segment distance minus radii (not gaps of inflated boxes), so that they
    # stay lower bounds when capsules overlap and the best distance is negative.
    lbs = np.empty(nca * ncb)
    for u in range(nca):
        for v in range(ncb):
            g2 = _gap2(bodya[u, 0], bodya[u, 1], bodya[u, 2], bodya[u, 3], bodya[u, 4],
                       bodya[u, 5], bodyb[v, 0], bodyb[v, 1], bodyb[v, 2], bodyb[v, 3],
                       bodyb[v, 4], bodyb[v, 5])
            lbs[u * ncb + v] = np.sqrt(g2) - brada[u] - bradb[v]
    order = np.argsort(lbs)
    best = np.inf
    bi = bj = bk = -1
    for o in order:
        if lbs[o] >= best:
            break
        u, v = o // ncb, o % ncb
        for q in range(P):
            a, b = pairs[q, 0], pairs[q, 1]
            thr = best + rada[u, a] + radb[v, b]
            if thr <= 0.0:
                continue
            wa, wb = u * La + a, v * Lb + b
            if _gap2(boxa[wa, 0], boxa[wa, 1], boxa[wa, 2], boxa[wa, 3], boxa[wa, 4],
                     boxa[wa, 5], boxb[wb, 0], boxb[wb, 1], boxb[wb, 2], boxb[wb, 3],
                     boxb[wb, 4], boxb[wb, 5]) >= thr * thr:
                continue
            for i in range(u * _CHUNK_S, min(Na, (u + 1) * _CHUNK_S)):
                ri = ra[a] + ia[i, a]
                thr = best + ri + radb[v, b]
                if thr <= 0.0:
                    continue
                lo0, lo1, lo2 = sa[i, a, 0], sa[i, a, 1], sa[i, a, 2]
                hi0, hi1, hi2 = sa[i, a, 3], sa[i, a, 4], sa[i, a, 5]
                if _gap2(lo0, lo1, lo2, hi0, hi1, hi2, boxb[wb, 0], boxb[wb, 1], boxb[wb, 2],
                         boxb[wb, 3], boxb[wb, 4], boxb[wb, 5]) >= thr * thr:
                    continue
                for j in range(v * _CHUNK_S, min(Nb, (v + 1) * _CHUNK_S)):
                    rad = ri + (rb[b] + ib[j, b])
                    thr = best + rad
                    if thr <= 0.0 or _gap2(lo0, lo1, lo2, hi0, hi1, hi2, sb[j, b, 0], sb[j, b, 1],
                                           sb[j, b, 2], sb[j, b, 3], sb[j, b, 4],
                                           sb[j, b, 5]) >= thr * thr:
                        continue
                    dd = _capsule_d(A, i, a, B, j, b) - rad
                    if dd < best:
                        best = dd
                        bi, bj, bk = i, j, q
                        if best < stop:
                            return best, bi, bj, bk
    return best, bi, bj, bk


# ------------------------------------------------------------------------------------- references


def _proj_ref(x: np.ndarray, a: np.ndarray, u: np.ndarray) -> float:
    """Parameter in [0, 1] of the point of segment a + t u nearest to x."""
    uu = float(u @ u)
    return 0.0 if uu == 0.0 else float(np.clip((x - a) @ u / uu, 0.0, 1.0))


def segment_segment_ref(p0, p1, q0, q1) -> tuple[float, float, float]:
    """Reference for :func:`segment_segment`: the least of the square's stationary points.

    The squared distance is a convex quadratic in (s, t) on the unit square, so its minimum is the
    interior stationary point when that lies in the square, else the best of the four edge minima.
    """
    p0, p1, q0, q1 = (np.asarray(x, dtype=float) for x in (p0, p1, q0, q1))
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    cands = [(0.0, _proj_ref(p0, q0, v)), (1.0, _proj_ref(p1, q0, v)),
             (_proj_ref(q0, p0, u), 0.0), (_proj_ref(q1, p0, u), 1.0)]
    M = np.array([[u @ u, -(u @ v)], [-(u @ v), v @ v]])
    st = np.linalg.lstsq(M, np.array([-(u @ w), v @ w]), rcond=None)[0]
    if np.all((st >= 0.0) & (st <= 1.0)):
        cands.append((float(st[0]), float(st[1])))
    dists = [float(np.linalg.norm(w + s * u - t * v)) for s, t in cands]
    n = int(np.argmin(dists))
    return dists[n], cands[n][0], cands[n][1]


def _point_box_ref(x: np.ndarray, c: np.ndarray, R: np.ndarray, h: np.ndarray) -> float:
    local = R.T @ (x - c)
    return float(np.linalg.norm(np.maximum(np.abs(local) - h, 0.0)))


def segment_box_ref(p0, p1, c, R, h) -> float:
    """Reference for :func:`segment_box`: golden-section search along the segment.

    The distance to a convex set is convex along a line: a grid brackets the minimum, then the
    search narrows the bracket to rounding.
    """
    p0, p1, c, R, h = (np.asarray(x, dtype=float) for x in (p0, p1, c, R, h))

    def f(s: float) -> float:
        return _point_box_ref(p0 + s * (p1 - p0), c, R, h)

    grid = np.linspace(0.0, 1.0, 65)
    vals = np.array([f(s) for s in grid])
    n = int(np.argmin(vals))
    lo, hi = grid[max(n - 1, 0)], grid[min(n + 1, len(grid) - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(90):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = f(x2)
    return float(min(vals.min(), f1, f2))


def pairs_min_ref(A, ra, ia, B, rb, ib, pairs) -> tuple[np.ndarray, np.ndarray]:
    """Reference for :func:`pairs_min`: plain loops over :func:`segment_segment_ref`."""
    T = len(A)
    d = np.full(T, np.inf)
    k = np.full(T, -1, np.int64)
    for t in range(T):
        for q, (a, b) in enumerate(pairs):
            dd = segment_segment_ref(A[t, a, 0], A[t, a, 1], B[t, b, 0], B[t, b, 1])[0]
            dd = dd - ra[a] - ia[t, a] - rb[b] - ib[t, b]
            if dd < d[t]:
                d[t], k[t] = dd, q
    return d, k


def boxes_min_ref(A, ra, ia, C, R, H, pairs) -> tuple[np.ndarray, np.ndarray]:
    """Reference for :func:`boxes_min`: plain loops over :func:`segment_box_ref`."""
    T = len(A)
    d = np.full(T, np.inf)
    k = np.full(T, -1, np.int64)
    for t in range(T):
        for q, (a, m) in enumerate(pairs):
            dd = segment_box_ref(A[t, a, 0], A[t, a, 1], C[m], R[m], H[m]) - ra[a] - ia[t, a]
            if dd < d[t]:
                d[t], k[t] = dd, q
    return d, k


def sets_min_ref(A, ra, ia, B, rb, ib, pairs, stop=-np.inf) -> tuple[float, int, int, int]:
    """Reference for :func:`sets_min`: plain loops; always the exact minimum (``stop`` unused)."""
    best, bi, bj, bk = np.inf, -1, -1, -1
    for i in range(len(A)):
        for j in range(len(B)):
            for q, (a, b) in enumerate(pairs):
                dd = segment_segment_ref(A[i, a, 0], A[i, a, 1], B[j, b, 0], B[j, b, 1])[0]
                dd = dd - ra[a] - ia[i, a] - rb[b] - ib[j, b]
                if dd < best:
                    best, bi, bj, bk = dd, i, j, q
    return float(best), bi, bj, bk
