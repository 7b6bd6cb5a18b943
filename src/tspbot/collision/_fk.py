"""Compiled forward kinematics of capsule end points and their inter-sample motion bound."""

from __future__ import annotations

import numba
import numpy as np

_CHUNK = 2048  # samples per parallel task: the frame buffers are allocated once per task


@numba.njit(cache=True, nogil=True, inline="always")
def _mul_rot(A, Bm, axis, q, out):
    """out = A @ Bm @ Rot(axis, q) for (4, 4) rigid transforms, written out (no temporaries)."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = np.cos(q), np.sin(q)
    C = 1.0 - c
    r00 = c + x * x * C
    r01 = x * y * C - z * s
    r02 = x * z * C + y * s
    r10 = y * x * C + z * s
    r11 = c + y * y * C
    r12 = y * z * C - x * s
    r20 = z * x * C - y * s
    r21 = z * y * C + x * s
    r22 = c + z * z * C
    for r in range(3):
        m0 = A[r, 0] * Bm[0, 0] + A[r, 1] * Bm[1, 0] + A[r, 2] * Bm[2, 0]
        m1 = A[r, 0] * Bm[0, 1] + A[r, 1] * Bm[1, 1] + A[r, 2] * Bm[2, 1]
        m2 = A[r, 0] * Bm[0, 2] + A[r, 1] * Bm[1, 2] + A[r, 2] * Bm[2, 2]
        m3 = A[r, 0] * Bm[0, 3] + A[r, 1] * Bm[1, 3] + A[r, 2] * Bm[2, 3] + A[r, 3]
        out[r, 0] = m0 * r00 + m1 * r10 + m2 * r20
        out[r, 1] = m0 * r01 + m1 * r11 + m2 * r21
        out[r, 2] = m0 * r02 + m1 * r12 + m2 * r22
        out[r, 3] = m3


@numba.njit(cache=True, nogil=True, parallel=True)
def capsule_points(q, pre, axes, tip, base, base_idx, frames, local):
    """World end points of every capsule at every sample.

    Parameters
    ----------
    q : (T, dof) joint angles (rad).
    pre : (dof, 4, 4) fixed transform from the previous moving joint's frame to joint k's frame
        (before its rotation); axes : (dof, 3) unit joint axes; tip : (4, 4) last link frame -> flange.
    base : (R, 4, 4) arm base poses in the world; base_idx : (T,) int, which one per sample.
    frames : (L,) int link frame per capsule (0 = base link, k = child of joint k, -1 = flange).
    local : (L, 2, 3) capsule end points in their frame (m).

    Returns
    -------
    (T, L, 2, 3) end points in the world (m).
    """
    n, dof = q.shape
    nl = frames.shape[0]
    out = np.empty((n, nl, 2, 3))
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for ch in numba.prange(n_chunks):
        F = np.zeros((dof + 2, 4, 4))
        for i in range(ch * _CHUNK, min(n, (ch + 1) * _CHUNK)):
            B = base[base_idx[i]]
            for r in range(4):
                for c in range(4):
                    F[0, r, c] = B[r, c]
            for k in range(dof):
                _mul_rot(F[k], pre[k], axes[k], q[i, k], F[k + 1])
            P = F[dof]
            for r in range(3):
                for c in range(4):
                    F[dof + 1, r, c] = (
                        P[r, 0] * tip[0, c]
                        + P[r, 1] * tip[1, c]
                        + P[r, 2] * tip[2, c]
                        + (P[r, 3] if c == 3 else 0.0)
                    )
            for li in range(nl):
                f = frames[li]
                if f < 0:
                    f = dof + 1
                for e in range(2):
                    for r in range(3):
                        out[i, li, e, r] = (
                            F[f, r, 0] * local[li, e, 0]
                            + F[f, r, 1] * local[li, e, 1]
                            + F[f, r, 2] * local[li, e, 2]
                            + F[f, r, 3]
                        )
    return out


@numba.njit(cache=True, nogil=True)
def motion_bound(points, q, radius, n_joints, lever_max, cushion):
    """Per sample and capsule, how far (m) any point of the capsule can get from where it is at this
    sample before the next one, the joints moving linearly in between.

    A point of the segment moves by at most the larger end-point displacement (the displacement of a
    rigidly moved segment is affine along it); a point on the capsule's surface also turns with the
    link, by at most ``radius * sum |dq|`` over the joints that move it; and no point strays from its
    chord by more than ``lever_max * (sum |dq|)^2 / 8`` (a second derivative with respect to two joint
    angles is at most the lever arm). ``cushion (L,)`` covers the trajectory's own curve between grid
    samples. The last sample gets the bound of the step before it.

    Parameters
    ----------
    points : (T, L, 2, 3) capsule end points (m); q : (T, dof) joints (rad); radius : (L,) m;
    n_joints : (L,) int, joints that move each capsule; lever_max : (L,) m; cushion : (L,) m.
    """
    n, dof = q.shape
    nl = radius.shape[0]
    out = np.zeros((n, nl))
    for i in range(n - 1):
        for li in range(nl):
            turn = 0.0
            for j in range(n_joints[li]):
                turn += abs(q[i + 1, j] - q[i, j])
            d_max = 0.0
            for e in range(2):
                acc = 0.0
                for r in range(3):
                    dd = points[i + 1, li, e, r] - points[i, li, e, r]
                    acc += dd * dd
                d_max = max(d_max, np.sqrt(acc))
            out[i, li] = d_max + radius[li] * turn + lever_max[li] * turn * turn / 8.0 + cushion[li]
    if n > 1:
        out[n - 1] = out[n - 2]
    elif n == 1:
        for li in range(nl):
            out[0, li] = cushion[li]
    return out


@numba.njit(cache=True, nogil=True, parallel=True)
def chunk_aabb(points, radius, inflation, chunk):
    """Per chunk of ``chunk`` samples and per capsule, the box around it: (nc, L, 2, 3) (lo, hi).

    Samples where a capsule is switched off (inflation below -1) are left out (an empty box is
    +inf / -inf).
    """
    n, nl = points.shape[0], points.shape[1]
    nc = (n + chunk - 1) // chunk
    out = np.empty((nc, nl, 2, 3))
    for c in numba.prange(nc):
        for li in range(nl):
            for r in range(3):
                out[c, li, 0, r] = np.inf
                out[c, li, 1, r] = -np.inf
            for i in range(c * chunk, min(n, (c + 1) * chunk)):
                f = inflation[i, li]
                if f < -1.0:
                    continue
                g = radius[li] + max(f, 0.0)
                for e in range(2):
                    for r in range(3):
                        v = points[i, li, e, r]
                        if v - g < out[c, li, 0, r]:
                            out[c, li, 0, r] = v - g
                        if v + g > out[c, li, 1, r]:
                            out[c, li, 1, r] = v + g
    return out
