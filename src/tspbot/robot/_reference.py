"""Plain numpy references of the compiled kernels in ``_kin.py`` (used by the tests to check them).

Vectorised over poses, written from the same derivation but with matrices instead of scalar
expansions, so that an algebra slip in either shows up as a disagreement.
"""

from __future__ import annotations

import numpy as np


def _rz(t: np.ndarray) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    R = np.zeros((*np.shape(t), 3, 3))
    R[..., 0, 0] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 1, 1] = c
    R[..., 2, 2] = 1.0
    return R


def _rx(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def dh_fk(q: np.ndarray, a: np.ndarray, d: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Flange poses ``(..., 4, 4)`` in DH frame 0 for ``q (..., dof)`` (standard DH)."""
    q = np.asarray(q, dtype=float)
    T = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4)).copy()
    for k in range(q.shape[-1]):
        A = np.zeros((*q.shape[:-1], 4, 4))
        A[..., :3, :3] = _rz(q[..., k]) @ _rx(alpha[k])
        A[..., 0, 3] = a[k] * np.cos(q[..., k])
        A[..., 1, 3] = a[k] * np.sin(q[..., k])
        A[..., 2, 3] = d[k]
        A[..., 3, 3] = 1.0
        T = T @ A
    return T


def ur_branch(T: np.ndarray, branch: int, a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """UR5e IK branch for flange poses ``T (N, 4, 4)`` (DH frame 0, exact pi/2 twists assumed).

    Returns ``q (N, 6)`` (NaN where unreachable) and ``ok (N,)``. Same branch numbering as ``_kin``.
    """
    b1, b5, b3 = (branch >> 2) & 1, (branch >> 1) & 1, branch & 1
    d1, a2, a3, d4, d5, d6 = d[0], a[1], a[2], d[3], d[4], d[5]
    p = T[:, :3, 3]
    w = p - d6 * T[:, :3, 2]
    r = np.hypot(w[:, 0], w[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.arcsin(d4 / r)
        q1 = np.arctan2(w[:, 1], w[:, 0]) + (s if b1 == 0 else np.pi - s)
        A1 = np.zeros((len(T), 4, 4))
        A1[:, :3, :3] = _rz(q1) @ _rx(np.pi / 2)
        A1[:, 2, 3] = d1
        A1[:, 3, 3] = 1.0
        T16 = np.linalg.inv(A1) @ T
        c5 = (T16[:, 2, 3] - d4) / d6
        q5 = np.arccos(np.clip(c5, -1.0, 1.0)) * (1.0 if b5 == 0 else -1.0)
        s5 = np.sin(q5)
        q6 = np.arctan2(-T16[:, 2, 1] / s5, T16[:, 2, 0] / s5)
        # T46 = A5 A6 with exact twists; T14 = T16 T46^-1
        A5 = np.zeros((len(T), 4, 4))
        A5[:, :3, :3] = _rz(q5) @ _rx(-np.pi / 2)
        A5[:, 2, 3] = d5
        A5[:, 3, 3] = 1.0
        A6 = np.zeros((len(T), 4, 4))
        A6[:, :3, :3] = _rz(q6)
        A6[:, 2, 3] = d6
        A6[:, 3, 3] = 1.0
        T14 = T16 @ np.linalg.inv(A5 @ A6)
        q234 = np.arctan2(T14[:, 1, 0], T14[:, 0, 0])
        x, y = T14[:, 0, 3], T14[:, 1, 3]
        c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2 * a2 * a3)
        q3 = np.arccos(np.clip(c3, -1.0, 1.0)) * (1.0 if b3 == 0 else -1.0)
        q2 = np.arctan2(y, x) - np.arctan2(a3 * np.sin(q3), a2 + a3 * np.cos(q3))
    q4 = q234 - q2 - q3
    ok = (r >= d4) & (np.abs(c5) <= 1.0 + 1e-9) & (np.abs(c3) <= 1.0 + 1e-9)
    q = np.stack([q1, q2, q3, q4, q5, q6], axis=1)
    q[:, [0, 1, 3, 5]] = np.arctan2(np.sin(q[:, [0, 1, 3, 5]]), np.cos(q[:, [0, 1, 3, 5]]))
    q[~ok] = np.nan
    return q, ok


def iiwa_at_arm_angle(T: np.ndarray, psi: float, branch: int, d: np.ndarray) -> np.ndarray | None:
    """iiwa joint angles ``(7,)`` for flange pose ``T (4, 4)`` at arm angle ``psi`` on ``branch``.

    Rodrigues rotation of the reference shoulder frame (q3 = 0) about the shoulder->wrist axis, then
    Z-Y-Z Euler angles of the shoulder (R03) and the wrist (R47). None when out of reach.
    """
    g2 = 1.0 - 2.0 * ((branch >> 2) & 1)
    g4 = 1.0 - 2.0 * ((branch >> 1) & 1)
    g6 = 1.0 - 2.0 * (branch & 1)
    sw = T[:3, 3] - d[6] * T[:3, 2] - np.array([0.0, 0.0, d[0]])
    L = np.linalg.norm(sw)
    c4 = (L * L - d[2] ** 2 - d[4] ** 2) / (2 * d[2] * d[4])
    if abs(c4) > 1.0 + 1e-9:
        return None
    q4 = g4 * np.arccos(np.clip(c4, -1.0, 1.0))
    # reference: q3 = 0; W - S = R02 (-d5 s4, 0, d3 + d5 c4); pick q1r, q2r to point it along sw
    v = np.array([-d[4] * np.sin(q4), 0.0, d[2] + d[4] * np.cos(q4)])
    q1r = np.arctan2(sw[1], sw[0])
    rho = np.hypot(sw[0], sw[1])
    # R02 = Rz(q1) Ry(q2) (Rx(-pi/2) Rz Rx(pi/2) = Ry); Ry(q2) v must equal (rho, 0, sw_z)
    q2r = np.arctan2(v[2], v[0]) - np.arctan2(sw[2], rho)
    R02 = _rz(q1r) @ np.array([[np.cos(q2r), 0, np.sin(q2r)], [0, 1, 0], [-np.sin(q2r), 0, np.cos(q2r)]])
    R03r = R02 @ _rx(np.pi / 2)
    u = sw / L
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    Rot = np.eye(3) + np.sin(psi) * K + (1 - np.cos(psi)) * (K @ K)
    R03 = Rot @ R03r
    Z = R03 @ _rx(-np.pi / 2)  # = Rz(q1) Ry(q2) Rz(q3)
    q2 = g2 * np.arccos(np.clip(Z[2, 2], -1, 1))
    q1 = np.arctan2(g2 * Z[1, 2], g2 * Z[0, 2])
    q3 = np.arctan2(g2 * Z[2, 1], -g2 * Z[2, 0])
    R47 = (R03 @ _rz(q4) @ _rx(-np.pi / 2)).T @ T[:3, :3]
    q6 = g6 * np.arccos(np.clip(R47[2, 2], -1, 1))
    q5 = np.arctan2(g6 * R47[1, 2], g6 * R47[0, 2])
    q7 = np.arctan2(g6 * R47[2, 1], -g6 * R47[2, 0])
    return np.array([q1, q2, q3, q4, q5, q6, q7])


def iiwa_track(
    T: np.ndarray,
    d: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    branch: int,
    psi0: float,
    q7_fixed: float,
    *,
    comfort: float,
    sing_comfort: float,
    hard_sing: float,
    window: float,
    w_psi: float,
    golden_iters: int = 24,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arm-angle tracking with free pen yaw (reference of ``_kin.iiwa_follow``; no failure handling).

    Per pose: keep the previous arm angle while its penalty is zero, else minimise penalty +
    ``w_psi`` * (psi - psi_prev)^2 by golden section over ``psi_prev +- window``.
    Returns q (N, 7), psi (N,), yaw (N,).
    """

    def penalty(q: np.ndarray) -> float:
        m = np.minimum(q[:6] - lower[:6], upper[:6] - q[:6])
        if np.any(m < 0) or abs(q[1]) < hard_sing or abs(q[5]) < hard_sing:
            return np.inf
        lim = np.clip(1.0 - m / comfort, 0.0, None)
        sing = np.clip(1.0 - np.abs(q[[1, 5]]) / sing_comfort, 0.0, None)
        return float(np.sum(lim**2) + np.sum(sing**2))

    n = len(T)
    Q = np.empty((n, 7))
    psis = np.empty(n)
    yaw = np.empty(n)
    prev = psi0
    gr = (np.sqrt(5.0) - 1.0) / 2.0
    for i in range(n):
        q = iiwa_at_arm_angle(T[i], prev, branch, d)
        assert q is not None
        psi = prev
        c0 = penalty(q)
        if c0 > 0.0:
            def f(x: float, Ti: np.ndarray = T[i], p0: float = prev) -> float:
                qq = iiwa_at_arm_angle(Ti, x, branch, d)
                return penalty(qq) + w_psi * (x - p0) ** 2

            lo, hi = prev - window, prev + window
            x1, x2 = hi - gr * (hi - lo), lo + gr * (hi - lo)
            f1, f2 = f(x1), f(x2)
            for _ in range(golden_iters):
                if f1 < f2:
                    hi, x2, f2 = x2, x1, f1
                    x1 = hi - gr * (hi - lo)
                    f1 = f(x1)
                else:
                    lo, x1, f1 = x1, x2, f2
                    x2 = lo + gr * (hi - lo)
                    f2 = f(x2)
            cand = 0.5 * (lo + hi)
            if f(cand) < c0:
                psi = cand
            q = iiwa_at_arm_angle(T[i], psi, branch, d)
        y = q7_fixed - q[6]
        if i > 0:
            y += 2 * np.pi * np.round((yaw[i - 1] - y) / (2 * np.pi))
        yaw[i] = y
        q[6] = q7_fixed
        Q[i] = q
        psis[i] = psi
        prev = psi
    return Q, psis, yaw
