"""Compiled forward kinematics of capsule end points and their inter-sample motion bound."""

from __future__ import annotations

import numba
import numpy as np

_CHUNK = 2048  # samples per parallel task: the frame buffers are allocated once per task


@numba.njit(cache=True, nogil=True, inline="always")
def _mul_rot(F, k, pre, axes, q):
    """F[k + 1] = F[k] @ pre[k] @ Rot(axes[k], q) for (4, 4) rigid transforms, written out (indices,
    not views: a view costs reference counting in the innermost loop)."""
    x, y, z = axes[k, 0], axes[k, 1], axes[k, 2]
    c, s = np.cos(q), np.sin(q)
    C = 1.0 - c
    if x == 0.0 and y == 0.0 and z == 1.0:
        # the usual URDF axis: the general formula below with x = y = 0, z = 1, term for term (the
        # dropped terms are exact zeros), at a third of the cost
        r22 = c + C
        for r in range(3):
            m0 = F[k, r, 0] * pre[k, 0, 0] + F[k, r, 1] * pre[k, 1, 0] + F[k, r, 2] * pre[k, 2, 0]
            m1 = F[k, r, 0] * pre[k, 0, 1] + F[k, r, 1] * pre[k, 1, 1] + F[k, r, 2] * pre[k, 2, 1]
            m2 = F[k, r, 0] * pre[k, 0, 2] + F[k, r, 1] * pre[k, 1, 2] + F[k, r, 2] * pre[k, 2, 2]
            F[k + 1, r, 0] = m0 * c + m1 * s
            F[k + 1, r, 1] = m0 * -s + m1 * c
            F[k + 1, r, 2] = m2 * r22
            F[k + 1, r, 3] = (F[k, r, 0] * pre[k, 0, 3] + F[k, r, 1] * pre[k, 1, 3]
                              + F[k, r, 2] * pre[k, 2, 3] + F[k, r, 3])
        return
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
        m0 = F[k, r, 0] * pre[k, 0, 0] + F[k, r, 1] * pre[k, 1, 0] + F[k, r, 2] * pre[k, 2, 0]
        m1 = F[k, r, 0] * pre[k, 0, 1] + F[k, r, 1] * pre[k, 1, 1] + F[k, r, 2] * pre[k, 2, 1]
        m2 = F[k, r, 0] * pre[k, 0, 2] + F[k, r, 1] * pre[k, 1, 2] + F[k, r, 2] * pre[k, 2, 2]
        m3 = (F[k, r, 0] * pre[k, 0, 3] + F[k, r, 1] * pre[k, 1, 3] + F[k, r, 2] * pre[k, 2, 3]
              + F[k, r, 3])
        F[k + 1, r, 0] = m0 * r00 + m1 * r10 + m2 * r20
        F[k + 1, r, 1] = m0 * r01 + m1 * r11 + m2 * r21
        F[k + 1, r, 2] = m0 * r02 + m1 * r12 + m2 * r22
        F[k + 1, r, 3] = m3


@numba.njit(cache=True, nogil=True)
def fk_sample(q, t, dof, pre, axes, tip, base, b, frames, local, nl, F, out, i, u):
    """World end points ``out[i, u, :nl]`` of the first ``nl`` capsules at joints ``q[t, :dof]`` on
    base pose ``base[b]``; ``F (>= dof + 2, 4, 4)`` is scratch for the link frames. The other
    arguments are those of :func:`capsule_points`."""
    for r in range(4):
        for c in range(4):
            F[0, r, c] = base[b, r, c]
    for k in range(dof):
        _mul_rot(F, k, pre, axes, q[t, k])
    for r in range(3):
        for c in range(4):
            F[dof + 1, r, c] = (
                F[dof, r, 0] * tip[0, c]
                + F[dof, r, 1] * tip[1, c]
                + F[dof, r, 2] * tip[2, c]
                + (F[dof, r, 3] if c == 3 else 0.0)
            )
    for li in range(nl):
        f = frames[li]
        if f < 0:
            f = dof + 1
        for e in range(2):
            for r in range(3):
                out[i, u, li, e, r] = (
                    F[f, r, 0] * local[li, e, 0]
                    + F[f, r, 1] * local[li, e, 1]
                    + F[f, r, 2] * local[li, e, 2]
                    + F[f, r, 3]
                )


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
    out = np.empty((1, n, nl, 2, 3))
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for ch in numba.prange(n_chunks):
        F = np.zeros((dof + 2, 4, 4))
        for i in range(ch * _CHUNK, min(n, (ch + 1) * _CHUNK)):
            fk_sample(q, i, dof, pre, axes, tip, base, base_idx[i], frames, local, nl, F, out, 0, i)
    return out[0]


@numba.njit(cache=True, nogil=True)
def bound_sample(P, i, u0, u1, q, t0, t1, radius, n_joints, lever_max, cushion, nl, out, v):
    """:func:`motion_bound` of one step, from end points ``P[i, u0]`` and joints ``q[t0]`` at this
    sample to ``P[i, u1]``, ``q[t1]`` at the next; writes ``out[i, v, :nl]``."""
    for li in range(nl):
        turn = 0.0
        for j in range(n_joints[li]):
            turn += abs(q[t1, j] - q[t0, j])
        d_max = 0.0
        for e in range(2):
            acc = 0.0
            for r in range(3):
                dd = P[i, u1, li, e, r] - P[i, u0, li, e, r]
                acc += dd * dd
            d_max = max(d_max, np.sqrt(acc))
        out[i, v, li] = d_max + radius[li] * turn + lever_max[li] * turn * turn / 8.0 + cushion[li]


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
    n = q.shape[0]
    nl = radius.shape[0]
    out = np.zeros((1, n, nl))
    P = points.reshape((1, *points.shape))
    for i in range(n - 1):
        bound_sample(P, 0, i, i + 1, q, i, i + 1, radius, n_joints, lever_max, cushion, nl, out, i)
    if n > 1:
        out[0, n - 1] = out[0, n - 2]
    elif n == 1:
        for li in range(nl):
            out[0, 0, li] = cushion[li]
    return out[0]
