"""Compiled kinematics kernels (numba): DH forward kinematics, UR5e closed-form IK, iiwa arm-angle IK.

All kernels work in the robot's DH frame 0 on the *flange* (DH frame ``dof``); the public model
(:class:`tspbot.robot.RobotModel`, in ``_model.py``) converts to the URDF base frame and the pen tip.
Plain numpy references of the same maths live in ``_reference.py`` and the tests check these kernels
against them.

Branch conventions
------------------
UR5e, ``branch = 4 * b1 + 2 * b5 + b3`` (b = 0 or 1):
    ``b1`` shoulder (q1 = phi + asin(d4/r) or phi + pi - asin(d4/r)), ``b5`` wrist (q5 = +-acos),
    ``b3`` elbow (q3 = +-acos).
iiwa 7, ``branch = 4 * g2 + 2 * g4 + g6``: signs of q2, q4 and q6 (0 -> positive, 1 -> negative).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_EPS_SING = 1e-10  # |sin| below this counts as exactly singular (a free angle is then taken from the seed)
_NEAR_SING = 1e-6  # |sin q2|, |sin q6| below this: rebuild the coupled angles from their exact sum


# --------------------------------------------------------------------------------------------------
# Forward kinematics
# --------------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _dh_chain(q, a, d, alpha, out):
    """Flange pose in DH frame 0 of one configuration ``q (dof,)`` into ``out (4, 4)``."""
    for i in range(4):
        for j in range(4):
            out[i, j] = 1.0 if i == j else 0.0
    tmp = np.empty((4, 4))
    for k in range(q.shape[0]):
        ct = math.cos(q[k])
        st = math.sin(q[k])
        ca = math.cos(alpha[k])
        sa = math.sin(alpha[k])
        # A = [[ct, -st ca, st sa, a ct], [st, ct ca, -ct sa, a st], [0, sa, ca, d], [0, 0, 0, 1]]
        for i in range(3):
            r0 = out[i, 0]
            r1 = out[i, 1]
            r2 = out[i, 2]
            tmp[i, 0] = r0 * ct + r1 * st
            tmp[i, 1] = -r0 * st * ca + r1 * ct * ca + r2 * sa
            tmp[i, 2] = r0 * st * sa - r1 * ct * sa + r2 * ca
            tmp[i, 3] = r0 * a[k] * ct + r1 * a[k] * st + r2 * d[k] + out[i, 3]
        for i in range(3):
            for j in range(4):
                out[i, j] = tmp[i, j]


@njit(cache=True, nogil=True)
def dh_fk_batch(q, a, d, alpha):
    """Flange poses ``(N, 4, 4)`` in DH frame 0 for ``q (N, dof)``."""
    n = q.shape[0]
    out = np.empty((n, 4, 4))
    for i in range(n):
        _dh_chain(q[i], a, d, alpha, out[i])
    return out


@njit(cache=True, nogil=True)
def dh_fk_framed(q, a, d, alpha, pre, post):
    """``pre @ flange(q_i) @ post`` (N, 4, 4) for ``q (N, dof)``: the base-to-DH and flange-to-tool
    transforms applied per sample in one pass (numpy's stacked 4 x 4 products of a mural's millions
    of samples cost more than the chain itself, and two full-size temporaries)."""
    out = np.empty((q.shape[0], 4, 4))
    dh_fk_framed_into(q, a, d, alpha, pre, post, out)
    return out


@njit(cache=True, nogil=True)
def dh_fk_framed_into(q, a, d, alpha, pre, post, out):
    """:func:`dh_fk_framed` written into ``out (N, 4, 4)`` (a block of a larger output)."""
    n = q.shape[0]
    T = np.empty((4, 4))
    M = np.empty((4, 4))
    for s in range(n):
        _dh_chain(q[s], a, d, alpha, T)
        for i in range(4):
            for j in range(4):
                M[i, j] = pre[i, 0] * T[0, j] + pre[i, 1] * T[1, j] + pre[i, 2] * T[2, j] + pre[i, 3] * T[3, j]
        for i in range(4):
            for j in range(4):
                out[s, i, j] = (M[i, 0] * post[0, j] + M[i, 1] * post[1, j] + M[i, 2] * post[2, j]
                                + M[i, 3] * post[3, j])


@njit(cache=True, nogil=True)
def _dh_jacobian(q, a, d, alpha, T, J):
    """Flange pose ``T (4, 4)`` and geometric Jacobian ``J (6, dof)`` (linear rows first)."""
    n = q.shape[0]
    frames = np.empty((n + 1, 4, 4))
    for i in range(4):
        for j in range(4):
            frames[0, i, j] = 1.0 if i == j else 0.0
    for k in range(n):
        ct = math.cos(q[k])
        st = math.sin(q[k])
        ca = math.cos(alpha[k])
        sa = math.sin(alpha[k])
        P = frames[k]
        C = frames[k + 1]
        for i in range(3):
            r0 = P[i, 0]
            r1 = P[i, 1]
            r2 = P[i, 2]
            C[i, 0] = r0 * ct + r1 * st
            C[i, 1] = -r0 * st * ca + r1 * ct * ca + r2 * sa
            C[i, 2] = r0 * st * sa - r1 * ct * sa + r2 * ca
            C[i, 3] = r0 * a[k] * ct + r1 * a[k] * st + r2 * d[k] + P[i, 3]
        C[3, 0] = 0.0
        C[3, 1] = 0.0
        C[3, 2] = 0.0
        C[3, 3] = 1.0
    for i in range(4):
        for j in range(4):
            T[i, j] = frames[n, i, j]
    for k in range(n):
        zx = frames[k, 0, 2]
        zy = frames[k, 1, 2]
        zz = frames[k, 2, 2]
        dx = T[0, 3] - frames[k, 0, 3]
        dy = T[1, 3] - frames[k, 1, 3]
        dz = T[2, 3] - frames[k, 2, 3]
        J[0, k] = zy * dz - zz * dy
        J[1, k] = zz * dx - zx * dz
        J[2, k] = zx * dy - zy * dx
        J[3, k] = zx
        J[4, k] = zy
        J[5, k] = zz


@njit(cache=True, nogil=True)
def _pose_error(T, target, e):
    """Twist ``e (6,)`` taking ``T`` to ``target`` to first order (position, then rotation vector)."""
    for i in range(3):
        e[i] = target[i, 3] - T[i, 3]
    # 0.5 * sum_i R[:, i] x Rt[:, i]: exact to first order for small rotations
    wx = 0.0
    wy = 0.0
    wz = 0.0
    for c in range(3):
        ax = T[0, c]
        ay = T[1, c]
        az = T[2, c]
        bx = target[0, c]
        by = target[1, c]
        bz = target[2, c]
        wx += ay * bz - az * by
        wy += az * bx - ax * bz
        wz += ax * by - ay * bx
    e[3] = 0.5 * wx
    e[4] = 0.5 * wy
    e[5] = 0.5 * wz


@njit(cache=True, nogil=True)
def _polish(q, target, a, d, alpha, iters):
    """Gauss-Newton refinement of ``q`` in place (damped normal equations); returns the residual."""
    n = q.shape[0]
    T = np.empty((4, 4))
    J = np.empty((6, n))
    e = np.empty(6)
    A = np.empty((n, n))
    b = np.empty(n)
    res = 0.0
    for _ in range(iters):
        _dh_jacobian(q, a, d, alpha, T, J)
        _pose_error(T, target, e)
        res = 0.0
        for i in range(6):
            res = max(res, abs(e[i]))
        if res < 1e-15:
            return res
        # (J^T J + lam I) dq = J^T e, solved by Cholesky (SPD)
        for i in range(n):
            s = 0.0
            for k in range(6):
                s += J[k, i] * e[k]
            b[i] = s
            for j in range(n):
                s = 0.0
                for k in range(6):
                    s += J[k, i] * J[k, j]
                A[i, j] = s
            A[i, i] += 1e-12
        for j in range(n):
            s = A[j, j]
            for k in range(j):
                s -= A[j, k] * A[j, k]
            if s <= 0.0:
                return res
            A[j, j] = math.sqrt(s)
            for i in range(j + 1, n):
                s = A[i, j]
                for k in range(j):
                    s -= A[i, k] * A[j, k]
                A[i, j] = s / A[j, j]
        for i in range(n):
            s = b[i]
            for k in range(i):
                s -= A[i, k] * b[k]
            b[i] = s / A[i, i]
        for i in range(n - 1, -1, -1):
            s = b[i]
            for k in range(i + 1, n):
                s -= A[k, i] * b[k]
            b[i] = s / A[i, i]
        for i in range(n):
            q[i] += b[i]
    _dh_jacobian(q, a, d, alpha, T, J)
    _pose_error(T, target, e)
    res = 0.0
    for i in range(6):
        res = max(res, abs(e[i]))
    return res


# --------------------------------------------------------------------------------------------------
# UR5e closed form (Hawkins-style derivation, written out in DH frame 1)
# --------------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _wrap(x):
    """Angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(x), math.cos(x))


@njit(cache=True, nogil=True)
def ur_branch(T, branch, q6_free, a, d, q):
    """One UR5e IK branch for flange pose ``T`` (DH frame 0) into ``q (6,)``, angles in (-pi, pi].

    Returns 0 on success, 1 when the branch has no solution (out of reach). ``q6_free`` is used for
    q6 when the wrist is exactly singular (q5 = 0 or pi). Assumes alpha = (pi/2, 0, 0, pi/2, -pi/2, 0)
    exactly; ``_polish`` removes the 1e-10 rounding of the official alpha values.
    """
    b1 = (branch >> 2) & 1
    b5 = (branch >> 1) & 1
    b3 = branch & 1
    d1 = d[0]
    a2 = a[1]
    a3 = a[2]
    d4 = d[3]
    d5 = d[4]
    d6 = d[5]
    px = T[0, 3]
    py = T[1, 3]
    pz = T[2, 3]
    # wrist centre (origin of frame 5) -> q1
    wx = px - d6 * T[0, 2]
    wy = py - d6 * T[1, 2]
    r = math.hypot(wx, wy)
    if r < d4:
        return 1
    phi = math.atan2(wy, wx)
    s = math.asin(d4 / r)
    q1 = phi + s if b1 == 0 else phi + math.pi - s
    c1 = math.cos(q1)
    s1 = math.sin(q1)
    # frame-1 axes in frame 0: x1 = (c1, s1, 0), y1 = (0, 0, 1), z1 = (s1, -c1, 0)
    c5 = (px * s1 - py * c1 - d4) / d6
    if c5 > 1.0:
        if c5 > 1.0 + 1e-9:
            return 1
        c5 = 1.0
    elif c5 < -1.0:
        if c5 < -1.0 - 1e-9:
            return 1
        c5 = -1.0
    q5 = math.acos(c5)
    if b5 == 1:
        q5 = -q5
    s5 = math.sin(q5)
    # R16 = R01^T R06, p16 = R01^T (p - o1)
    R = np.empty((3, 3))
    for j in range(3):
        R[0, j] = c1 * T[0, j] + s1 * T[1, j]
        R[1, j] = T[2, j]
        R[2, j] = s1 * T[0, j] - c1 * T[1, j]
    p16x = c1 * px + s1 * py
    p16y = pz - d1
    # third row of R16 = (s5 c6, -s5 s6, c5); at a wrist singularity q6 is free
    q6 = q6_free if abs(s5) < _EPS_SING else math.atan2(-R[2, 1] / s5, R[2, 0] / s5)
    c6 = math.cos(q6)
    s6 = math.sin(q6)
    # R46 = Rz5 Rx(-pi/2) Rz6, whose first row is (c5 c6, -c5 s6, -s5); R14 = R16 R46^T and only
    # its first column is needed: R14[i, 0] = R16[i, :] . R46[0, :]
    r14_00 = R[0, 0] * c5 * c6 - R[0, 1] * c5 * s6 - R[0, 2] * s5
    r14_10 = R[1, 0] * c5 * c6 - R[1, 1] * c5 * s6 - R[1, 2] * s5
    q234 = math.atan2(r14_10, r14_00)
    # p14 = p16 - R14 p46; with p46 = (-d6 s5, d6 c5, d5); R14 = Rz(q234) Rx(pi/2)
    c234 = math.cos(q234)
    s234 = math.sin(q234)
    p46x = -d6 * s5
    p46z = d5
    # Rz(q234) Rx(pi/2) = [[c, 0, s], [s, 0, -c], [0, 1, 0]]
    x = p16x - (c234 * p46x + s234 * p46z)
    y = p16y - (s234 * p46x - c234 * p46z)
    c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    if c3 > 1.0:
        if c3 > 1.0 + 1e-9:
            return 1
        c3 = 1.0
    elif c3 < -1.0:
        if c3 < -1.0 - 1e-9:
            return 1
        c3 = -1.0
    q3 = math.acos(c3)
    if b3 == 1:
        q3 = -q3
    s3 = math.sin(q3)
    q2 = math.atan2(y, x) - math.atan2(a3 * s3, a2 + a3 * c3)
    q4 = q234 - q2 - q3
    q[0] = _wrap(q1)
    q[1] = _wrap(q2)
    q[2] = q3
    q[3] = _wrap(q4)
    q[4] = q5
    q[5] = _wrap(q6)
    return 0


@njit(cache=True, nogil=True)
def ur_branch_batch(T, branch, q6_free, a, d, alpha, polish):
    """Branch ``branch`` for flange poses ``T (N, 4, 4)``; returns ``q (N, 6)`` and ``ok (N,)`` bool."""
    n = T.shape[0]
    q = np.empty((n, 6))
    ok = np.zeros(n, dtype=np.bool_)
    ur_branch_batch_into(T, branch, q6_free, a, d, alpha, polish, q, ok)
    return q, ok


@njit(cache=True, nogil=True)
def ur_branch_batch_into(T, branch, q6_free, a, d, alpha, polish, q, ok):
    """:func:`ur_branch_batch` written into ``q (N, 6)`` and ``ok (N,)`` (blocks of larger outputs)."""
    for i in range(T.shape[0]):
        st = ur_branch(T[i], branch, q6_free, a, d, q[i])
        if st == 0:
            ok[i] = True
            if polish:
                _polish(q[i], T[i], a, d, alpha, 1)
        else:
            ok[i] = False
            for j in range(6):
                q[i, j] = np.nan


@njit(cache=True, nogil=True)
def ur_all_branches(T, q6_free, a, d, alpha, polish_iters):
    """All 8 branches of one flange pose ``T (4, 4)``: ``q (8, 6)`` (NaN rows where none) and ``ok (8,)``."""
    q = np.empty((8, 6))
    ok = np.zeros(8, dtype=np.bool_)
    for br in range(8):
        if ur_branch(T, br, q6_free, a, d, q[br]) == 0:
            ok[br] = True
            if polish_iters > 0:
                _polish(q[br], T, a, d, alpha, polish_iters)
        else:
            for j in range(6):
                q[br, j] = np.nan
    return q, ok


@njit(cache=True, nogil=True)
def ur_reach_batch(T, a, d, min_sin_wrist, min_sin_elbow, min_shoulder):
    """Any UR branch with wrist/elbow |sin| and shoulder clearance (r - d4, m) above the margins."""
    n = T.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    q = np.empty(6)
    d4 = d[3]
    d6 = d[5]
    for i in range(n):
        wx = T[i, 0, 3] - d6 * T[i, 0, 2]
        wy = T[i, 1, 3] - d6 * T[i, 1, 2]
        if math.hypot(wx, wy) - d4 < min_shoulder:
            continue
        for br in range(8):
            if ur_branch(T[i], br, 0.0, a, d, q) != 0:
                continue
            if abs(math.sin(q[4])) < min_sin_wrist or abs(math.sin(q[2])) < min_sin_elbow:
                continue
            out[i] = True
            break
    return out


# --------------------------------------------------------------------------------------------------
# iiwa 7 (SRS) closed form per arm angle psi
# --------------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def iiwa_setup_sign(T, d, sign4, M):
    """Per-pose terms of the arm-angle solution into ``M (7, 3, 3)``; returns (ok, q4).

    ``sign4`` (+1 or -1) selects the elbow branch (sign of q4). With R03(psi) = Rot(u_sw, psi) R03ref
    (reference plane: q3 = 0), ``M[0:3]`` = As, Bs, Cs such that R03(psi) = As sin psi + Bs cos psi + Cs
    and ``M[3:6]`` = Aw, Bw, Cw with R47(psi) = Aw sin psi + Bw cos psi + Cw; ``M[6]`` = R07.
    """
    d1 = d[0]
    d3 = d[2]
    d5 = d[4]
    d7 = d[6]
    sx = T[0, 3] - d7 * T[0, 2]
    sy = T[1, 3] - d7 * T[1, 2]
    sz = T[2, 3] - d7 * T[2, 2] - d1
    L2 = sx * sx + sy * sy + sz * sz
    c4 = (L2 - d3 * d3 - d5 * d5) / (2.0 * d3 * d5)
    if c4 > 1.0 + 1e-9 or c4 < -1.0 - 1e-9:
        return False, 0.0
    c4 = min(1.0, max(-1.0, c4))
    q4 = sign4 * math.acos(c4)
    s4 = math.sin(q4)
    L = math.sqrt(L2)
    if L < 1e-12:
        return False, 0.0
    # reference plane (q3 = 0): W - S = R02 (-d5 s4, 0, d3 + d5 c4) -> q1r, q2r
    rho = math.hypot(sx, sy)
    q1r = math.atan2(sy, sx) if rho > 1e-12 else 0.0
    wx = -d5 * s4
    wz = d3 + d5 * c4
    q2r = math.atan2(-sz, rho) - math.atan2(-wz, wx)
    c1 = math.cos(q1r)
    s1 = math.sin(q1r)
    c2 = math.cos(q2r)
    s2 = math.sin(q2r)
    # R03 reference = Rz(q1r) Ry(q2r) Rx(pi/2)   (Rz1 Rx(-pi/2) Rz2 Rx(pi/2) Rz3 Rx(pi/2), q3 = 0)
    # Rz Ry = [[c1 c2, -s1, c1 s2], [s1 c2, c1, s1 s2], [-s2, 0, c2]]; times Rx(pi/2): (col0, col2, -col1)
    R0 = np.empty((3, 3))
    R0[0, 0] = c1 * c2
    R0[1, 0] = s1 * c2
    R0[2, 0] = -s2
    R0[0, 1] = c1 * s2
    R0[1, 1] = s1 * s2
    R0[2, 1] = c2
    R0[0, 2] = s1
    R0[1, 2] = -c1
    R0[2, 2] = 0.0
    ux = sx / L
    uy = sy / L
    uz = sz / L
    # Rodrigues: Rot(u, psi) = uu^T + sin(psi) [u]x - cos(psi) [u]x^2  (since I + [u]x^2 = uu^T)
    U = np.empty((3, 3))  # skew(u)
    U[0, 0] = 0.0
    U[0, 1] = -uz
    U[0, 2] = uy
    U[1, 0] = uz
    U[1, 1] = 0.0
    U[1, 2] = -ux
    U[2, 0] = -uy
    U[2, 1] = ux
    U[2, 2] = 0.0
    uvec = (ux, uy, uz)
    U2 = np.empty((3, 3))
    uu = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            uu[i, j] = uvec[i] * uvec[j]
            U2[i, j] = uu[i, j] - (1.0 if i == j else 0.0)  # [u]x^2 = uu^T - I for unit u
    for i in range(3):
        for j in range(3):
            a0 = 0.0
            b0 = 0.0
            c0 = 0.0
            for k in range(3):
                a0 += U[i, k] * R0[k, j]
                b0 += U2[i, k] * R0[k, j]
                c0 += uu[i, k] * R0[k, j]
            M[0, i, j] = a0
            M[1, i, j] = -b0
            M[2, i, j] = c0
    # R34 = Rz(q4) Rx(-pi/2) = [[c4, 0, -s4], [s4, 0, c4], [0, -1, 0]]
    R34 = np.empty((3, 3))
    R34[0, 0] = c4
    R34[0, 1] = 0.0
    R34[0, 2] = -s4
    R34[1, 0] = s4
    R34[1, 1] = 0.0
    R34[1, 2] = c4
    R34[2, 0] = 0.0
    R34[2, 1] = -1.0
    R34[2, 2] = 0.0
    # R47 = R34^T R03^T R07, term by term: (R34^T X^T R07)[i, j] = sum_k sum_r R34[k, i] X[r, k] R07[r, j]
    tmp = np.empty((3, 3))
    for t in range(3):
        for k in range(3):
            for j in range(3):
                acc = 0.0
                for r in range(3):
                    acc += M[t, r, k] * T[r, j]
                tmp[k, j] = acc  # (X^T R07)[k, j]
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += R34[k, i] * tmp[k, j]
                M[3 + t, i, j] = acc
    for i in range(3):
        for j in range(3):
            M[6, i, j] = T[i, j]
    return True, q4


@njit(cache=True, nogil=True)
def iiwa_psi(M, q4, psi, g2, g6, q):
    """Joint angles ``q (7,)`` at arm angle ``psi`` for signs g2, g6 (+-1); q4 is given by the setup."""
    sp = math.sin(psi)
    cp = math.cos(psi)
    # needed entries of R03 (R03 Rx(-pi/2) = Rz1 Ry2 Rz3: its col 2 = R03 col 1, row 2 = (R20, -R22, R21))
    r01 = M[0, 0, 1] * sp + M[1, 0, 1] * cp + M[2, 0, 1]
    r11 = M[0, 1, 1] * sp + M[1, 1, 1] * cp + M[2, 1, 1]
    r21 = M[0, 2, 1] * sp + M[1, 2, 1] * cp + M[2, 2, 1]
    r20 = M[0, 2, 0] * sp + M[1, 2, 0] * cp + M[2, 2, 0]
    r22 = M[0, 2, 2] * sp + M[1, 2, 2] * cp + M[2, 2, 2]
    s2 = math.hypot(r01, r11)  # |sin q2|, precise near 0 where acos is not
    q[1] = g2 * math.atan2(s2, r21)
    q[0] = math.atan2(g2 * r11, g2 * r01)
    q[2] = math.atan2(-g2 * r22, -g2 * r20)
    if s2 < _NEAR_SING and r21 > 0.0:
        # A2 ~ 0: only q1 + q3 is well defined (= atan2(-Z01, Z11), Z = R03 Rx(-pi/2)); the split
        # from the atan2s above loses digits, so rebuild q3 from the exact sum
        r02 = M[0, 0, 2] * sp + M[1, 0, 2] * cp + M[2, 0, 2]
        r12 = M[0, 1, 2] * sp + M[1, 1, 2] * cp + M[2, 1, 2]
        phi = math.atan2(r02, -r12)
        if s2 < 1e-15:
            q[0] = 0.5 * phi
        q[2] = _wrap(phi - q[0])
    q[3] = q4
    # R47 = Rz5 Ry6 Rz7
    n02 = M[3, 0, 2] * sp + M[4, 0, 2] * cp + M[5, 0, 2]
    n12 = M[3, 1, 2] * sp + M[4, 1, 2] * cp + M[5, 1, 2]
    n22 = M[3, 2, 2] * sp + M[4, 2, 2] * cp + M[5, 2, 2]
    n20 = M[3, 2, 0] * sp + M[4, 2, 0] * cp + M[5, 2, 0]
    n21 = M[3, 2, 1] * sp + M[4, 2, 1] * cp + M[5, 2, 1]
    s6 = math.hypot(n02, n12)
    q[5] = g6 * math.atan2(s6, n22)
    q[4] = math.atan2(g6 * n12, g6 * n02)
    q[6] = math.atan2(g6 * n21, -g6 * n20)
    if s6 < _NEAR_SING and n22 > 0.0:
        # A6 ~ 0 (wrist singularity): q5 + q7 = atan2(-N01, N11)
        n01 = M[3, 0, 1] * sp + M[4, 0, 1] * cp + M[5, 0, 1]
        n11 = M[3, 1, 1] * sp + M[4, 1, 1] * cp + M[5, 1, 1]
        phi = math.atan2(-n01, n11)
        if s6 < 1e-15:
            q[4] = 0.5 * phi
        q[6] = _wrap(phi - q[4])


@njit(cache=True, nogil=True)
def iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last):
    """Penalty of a configuration: inf when outside the limits or within ``hard_sing`` of A2/A6 = 0.

    Zero when every joint keeps ``comfort`` (rad) from its limits and |q2|, |q6| keep ``sing_comfort``;
    grows quadratically inside those bands. ``skip_last`` ignores A7 (free pen yaw sets it).
    """
    n = q.shape[0] - 1 if skip_last else q.shape[0]
    c = 0.0
    for j in range(n):
        m = min(q[j] - lower[j], upper[j] - q[j])
        if m < 0.0:
            return np.inf
        if m < comfort:
            t = 1.0 - m / comfort
            c += t * t
    for j in (1, 5):
        m = abs(q[j])
        if m < hard_sing:
            return np.inf
        if m < sing_comfort:
            t = 1.0 - m / sing_comfort
            c += t * t
    return c


@njit(cache=True, nogil=True)
def iiwa_best_psi(M, q4, g2, g6, lower, upper, comfort, sing_comfort, hard_sing, skip_last, n_grid):
    """Arm angle with the lowest penalty on a grid of ``n_grid`` values, refined by golden section."""
    q = np.empty(7)
    best = np.inf
    best_psi = 0.0
    for k in range(n_grid):
        psi = -math.pi + 2.0 * math.pi * k / n_grid
        iiwa_psi(M, q4, psi, g2, g6, q)
        c = iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last)
        # ties (several zero-cost angles): prefer the middle of the free interval via a small term
        c += 1e-6 * _mid_term(q, lower, upper, skip_last)
        if c < best:
            best = c
            best_psi = psi
    if not np.isfinite(best):
        return best_psi, best
    h = 2.0 * math.pi / n_grid
    lo = best_psi - h
    hi = best_psi + h
    gr = 0.6180339887498949
    x1 = hi - gr * (hi - lo)
    x2 = lo + gr * (hi - lo)
    iiwa_psi(M, q4, x1, g2, g6, q)
    f1 = iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last) + 1e-6 * _mid_term(
        q, lower, upper, skip_last
    )
    iiwa_psi(M, q4, x2, g2, g6, q)
    f2 = iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last) + 1e-6 * _mid_term(
        q, lower, upper, skip_last
    )
    for _ in range(30):
        if f1 < f2:
            hi = x2
            x2 = x1
            f2 = f1
            x1 = hi - gr * (hi - lo)
            iiwa_psi(M, q4, x1, g2, g6, q)
            f1 = iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last)
            f1 += 1e-6 * _mid_term(q, lower, upper, skip_last)
        else:
            lo = x1
            x1 = x2
            f1 = f2
            x2 = lo + gr * (hi - lo)
            iiwa_psi(M, q4, x2, g2, g6, q)
            f2 = iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last)
            f2 += 1e-6 * _mid_term(q, lower, upper, skip_last)
    psi = 0.5 * (lo + hi)
    iiwa_psi(M, q4, psi, g2, g6, q)
    c = iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last)
    c += 1e-6 * _mid_term(q, lower, upper, skip_last)
    if c <= best:
        return psi, c
    return best_psi, best


@njit(cache=True, nogil=True)
def _mid_term(q, lower, upper, skip_last):
    n = q.shape[0] - 1 if skip_last else q.shape[0]
    s = 0.0
    for j in range(n):
        mid = 0.5 * (lower[j] + upper[j])
        half = 0.5 * (upper[j] - lower[j])
        t = (q[j] - mid) / half
        s += t * t
    return s


@njit(cache=True, nogil=True)
def iiwa_arm_angle(q, d):
    """Arm angle psi of configuration ``q (7,)`` (angle of the elbow about shoulder->wrist from the
    reference plane q3 = 0 of the same elbow sign)."""
    T = np.empty((4, 4))
    a = np.zeros(7)
    h = 0.5 * math.pi
    alpha = np.array([-h, h, h, -h, -h, h, 0.0])
    _dh_chain(q, a, d, alpha, T)
    M = np.empty((7, 3, 3))
    sign4 = 1.0 if q[3] >= 0.0 else -1.0
    ok, _ = iiwa_setup_sign(T, d, sign4, M)
    if not ok:
        return np.nan
    # actual R03 vs reference: R03 = Rot(u, psi) R03r -> compare column 1 of R03 (elbow-plane normal
    # direction is what psi turns); use sin/cos from the As/Bs decomposition on the full matrix.
    c1 = math.cos(q[0])
    s1 = math.sin(q[0])
    c2 = math.cos(q[1])
    s2 = math.sin(q[1])
    c3 = math.cos(q[2])
    s3 = math.sin(q[2])
    # R03 = Rz1 Ry2 Rz3 Rx(pi/2)
    Rzyz = np.empty((3, 3))
    Rzyz[0, 0] = c1 * c2 * c3 - s1 * s3
    Rzyz[0, 1] = -c1 * c2 * s3 - s1 * c3
    Rzyz[0, 2] = c1 * s2
    Rzyz[1, 0] = s1 * c2 * c3 + c1 * s3
    Rzyz[1, 1] = -s1 * c2 * s3 + c1 * c3
    Rzyz[1, 2] = s1 * s2
    Rzyz[2, 0] = -s2 * c3
    Rzyz[2, 1] = s2 * s3
    Rzyz[2, 2] = c2
    R03 = np.empty((3, 3))
    for i in range(3):
        R03[i, 0] = Rzyz[i, 0]
        R03[i, 1] = Rzyz[i, 2]
        R03[i, 2] = -Rzyz[i, 1]
    # <R03, As> = sin psi * |As|^2 ... As, Bs are orthogonal with equal norms (both = 2 for unit u)
    ss = 0.0
    cc = 0.0
    for i in range(3):
        for j in range(3):
            ss += R03[i, j] * M[0, i, j]
            cc += R03[i, j] * M[1, i, j]
    return math.atan2(ss, cc)


@njit(cache=True, nogil=True)
def iiwa_reach_batch(T, d, lower, upper, margin, hard_sing, skip_last, n_grid):
    """Any iiwa branch and arm angle (grid of ``n_grid``) within limits shrunk by ``margin``."""
    n = T.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    M = np.empty((7, 3, 3))
    q = np.empty(7)
    lo = lower + margin
    hi = upper - margin
    for i in range(n):
        done = False
        for s4 in range(2):
            ok, q4 = iiwa_setup_sign(T[i], d, 1.0 - 2.0 * s4, M)
            if not ok or q4 < lo[3] or q4 > hi[3]:
                continue
            for g in range(4):
                g2 = 1.0 - 2.0 * (g >> 1)
                g6 = 1.0 - 2.0 * (g & 1)
                for k in range(n_grid):
                    psi = -math.pi + 2.0 * math.pi * k / n_grid
                    iiwa_psi(M, q4, psi, g2, g6, q)
                    if np.isfinite(iiwa_cost(q, lo, hi, 1e-9, 1e-9, hard_sing, skip_last)):
                        done = True
                        break
                if done:
                    break
            if done:
                break
        out[i] = done
    return out


@njit(cache=True, nogil=True)
def _track_cost(M, q4, psi, g2, g6, lower, upper, comfort, sing_comfort, hard_sing, skip_last,
                psi_prev, w_psi, q):
    iiwa_psi(M, q4, psi, g2, g6, q)
    dp = psi - psi_prev
    return iiwa_cost(q, lower, upper, comfort, sing_comfort, hard_sing, skip_last) + w_psi * dp * dp


@njit(cache=True, nogil=True)
def iiwa_follow(T, d, lower, upper, branch, psi0, q7_fixed, free_yaw, comfort, sing_comfort,
                hard_sing, window, w_psi, max_step, hold_first):
    """Track the arm angle along flange poses ``T (N, 4, 4)`` (DH frame 0) with a fixed branch.

    Per pose the arm angle minimises penalty + ``w_psi`` (psi - psi_prev)^2 over ``psi_prev +-
    window`` (golden section; kept unchanged while the penalty is zero, so the arm only moves its elbow
    when a limit or singularity band comes near: a discrete gradient flow, smooth along the path).
    With ``free_yaw`` A7 is held at ``q7_fixed`` and the pen yaw that absorbs it is returned.
    ``hold_first`` keeps ``psi0`` itself at the first pose (a path that must start at a given
    configuration).

    Returns q (N, 7), psi (N,), yaw (N,), the index of the first failing pose (-1 when none) and a code:
    0 ok, 1 out of reach, 2 no arm angle within the limits and singularity margin, 3 joint step larger
    than ``max_step`` (rad).
    """
    n = T.shape[0]
    q = np.empty((n, 7))
    psis = np.empty(n)
    yaw = np.zeros(n)
    M = np.empty((7, 3, 3))
    qc = np.empty(7)
    g2 = 1.0 - 2.0 * ((branch >> 2) & 1)
    sign4 = 1.0 - 2.0 * ((branch >> 1) & 1)
    g6 = 1.0 - 2.0 * (branch & 1)
    psi_prev = psi0
    gr = 0.6180339887498949
    for i in range(n):
        ok, q4 = iiwa_setup_sign(T[i], d, sign4, M)
        if not ok:
            return q, psis, yaw, i, 1
        iiwa_psi(M, q4, psi_prev, g2, g6, qc)
        c0 = iiwa_cost(qc, lower, upper, comfort, sing_comfort, hard_sing, free_yaw)
        psi = psi_prev
        if not np.isfinite(c0) and hold_first and i == 0:
            return q, psis, yaw, i, 2
        if c0 > 0.0 and not (hold_first and i == 0):
            lo = psi_prev - window
            hi = psi_prev + window
            x1 = hi - gr * (hi - lo)
            x2 = lo + gr * (hi - lo)
            f1 = _track_cost(M, q4, x1, g2, g6, lower, upper, comfort, sing_comfort, hard_sing,
                             free_yaw, psi_prev, w_psi, qc)
            f2 = _track_cost(M, q4, x2, g2, g6, lower, upper, comfort, sing_comfort, hard_sing,
                             free_yaw, psi_prev, w_psi, qc)
            for _ in range(24):
                if f1 < f2:
                    hi = x2
                    x2 = x1
                    f2 = f1
                    x1 = hi - gr * (hi - lo)
                    f1 = _track_cost(M, q4, x1, g2, g6, lower, upper, comfort, sing_comfort,
                                     hard_sing, free_yaw, psi_prev, w_psi, qc)
                else:
                    lo = x1
                    x1 = x2
                    f1 = f2
                    x2 = lo + gr * (hi - lo)
                    f2 = _track_cost(M, q4, x2, g2, g6, lower, upper, comfort, sing_comfort,
                                     hard_sing, free_yaw, psi_prev, w_psi, qc)
            cand = 0.5 * (lo + hi)
            fc = _track_cost(M, q4, cand, g2, g6, lower, upper, comfort, sing_comfort, hard_sing,
                             free_yaw, psi_prev, w_psi, qc)
            if fc < c0:
                psi = cand
            iiwa_psi(M, q4, psi, g2, g6, qc)
            if not np.isfinite(iiwa_cost(qc, lower, upper, comfort, sing_comfort, hard_sing, free_yaw)):
                return q, psis, yaw, i, 2
        if free_yaw:
            y = q7_fixed - qc[6]
            if i > 0:
                # keep the yaw continuous (atan2 wraps q7 at +-pi)
                y += 2.0 * math.pi * round((yaw[i - 1] - y) / (2.0 * math.pi))
            yaw[i] = y
            qc[6] = q7_fixed
        elif qc[6] < lower[6] or qc[6] > upper[6]:
            return q, psis, yaw, i, 2
        if i > 0:
            for j in range(7):
                if abs(qc[j] - q[i - 1, j]) > max_step:
                    return q, psis, yaw, i, 3
        for j in range(7):
            q[i, j] = qc[j]
        psis[i] = psi
        psi_prev = psi
    return q, psis, yaw, -1, 0
