"""Joint trajectories between their samples: one interpolant for every resampling.

The planner's joint motions are bang-coast-bang moves and time-optimal paths with piecewise-constant
path acceleration; between two samples (positions and velocities at both ends) the interpolant is the
two-phase constant-acceleration curve of :func:`two_phase`, which keeps the plan's acceleration limit
where a cubic Hermite through the same samples overshoots it. :meth:`ArmTrajectory.resample
<tspbot.motion.ArmTrajectory.resample>` and the robot exporters' streams both use
:func:`interpolate_joints`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["interpolate_joints", "two_phase"]

#: Grid points per block of :func:`interpolate_joints` (bounds its temporaries: about 30 arrays of
#: ``_BLOCK x dof`` float64, 25 MB for 7 joints).
_BLOCK = 1 << 14


def two_phase(t: np.ndarray, q: np.ndarray, qd: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per interval and joint, the two constant accelerations ``a1``, ``a2`` (rad/s^2) and the
    switch time ``c`` (s from the interval's start) of a C1 interpolant through the samples'
    positions and velocities at both ends.

    Where the samples allow a velocity between the two end velocities, the interpolant is the one
    of least peak acceleration among those: accelerate, then coast (or coast, then accelerate).
    Elsewhere it is the least-peak bang-bang (``a``, then ``-a``). The planner's joint motions are
    bang-coast-bang moves and time-optimal paths with piecewise-constant path acceleration, so this
    keeps the plan's acceleration limit between samples, where a cubic through the same samples
    overshoots it (by 5.6 % at 5 ms on the iiwa's 10 ms travel samples).
    """
    h = np.diff(t)[:, None]
    v0 = qd[:-1]
    dv = qd[1:] - v0
    p = (q[1:] - q[:-1]) / h - v0  # mean velocity over the interval, above v0
    # bang-bang: x = a h solves x^2 + (2 dv - 4 p) x - dv^2 = 0; its root with |x| >= |dv| puts
    # the switch inside the interval (written without the cancellation of the textbook form)
    w = 2 * p - dv
    x = w + np.where(w >= 0, 1.0, -1.0) * np.sqrt(w * w + dv * dv)
    with np.errstate(divide="ignore", invalid="ignore"):
        switch = np.where(x != 0, (dv / x + 1) / 2, 0.5)
        r = np.where(dv != 0, p / dv, np.inf)  # where the mean lies between v0 and v1
        mono = (r > 0) & (r < 1)
        front = r >= 0.5
        frac = 2 * np.where(front, 1 - r, r)  # share of the interval spent accelerating
        a_m = np.where(mono, dv / (frac * h), 0.0)
    a_b = x / h
    a1 = np.where(mono, np.where(front, a_m, 0.0), a_b)
    a2 = np.where(mono, np.where(front, 0.0, a_m), -a_b)
    c = np.where(mono, np.where(front, frac, 1 - frac), switch) * h
    return a1, a2, c


def interpolate_joints(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None, tn: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray | None]:
    """Joint positions (and velocities) of a sampled trajectory at the times ``tn``.

    Parameters
    ----------
    t : ndarray, shape (T,)
        Sample times (s), non-decreasing; of samples at one time the last is used.
    q : ndarray, shape (T, dof)
        Positions (rad).
    qd : ndarray, shape (T, dof), optional
        Velocities (rad/s). With them (and two distinct times), positions follow the
        :func:`two_phase` interpolant; without, straight lines between the samples.
    tn : ndarray, shape (K,)
        Query times (s), non-decreasing. Times after the last sample hold its pose (velocity 0).

    Returns
    -------
    q : ndarray, shape (K, dof)
    qd : ndarray, shape (K, dof) or None
        None when no velocities were given (or fewer than two distinct sample times).
    """
    t = np.asarray(t, dtype=np.float64)
    tn = np.asarray(tn, dtype=np.float64)
    n = len(tn)
    te = np.minimum(tn, t[-1])
    keep = np.concatenate([np.diff(t) > 0, [True]])  # the last of samples at one time
    if qd is None or keep.sum() < 2 or n == 0:
        return np.column_stack([np.interp(te, t, q[:, j]) for j in range(q.shape[1])]), None
    rows = np.flatnonzero(keep)  # the samples used; q and qd are gathered per block
    tk = t[rows]
    qn = np.empty((n, q.shape[1]))
    qdn = np.empty((n, q.shape[1]))
    k_all = np.clip(np.searchsorted(tk, te, side="right") - 1, 0, len(tk) - 2)
    # in blocks of grid points: the interpolant is per interval, so each block needs only the
    # intervals under it, and the temporaries stay small however long the trajectory is
    for g0 in range(0, n, _BLOCK):
        g1 = min(g0 + _BLOCK, n)
        k = k_all[g0:g1]
        k0, k1 = int(k[0]), int(k[-1]) + 2
        qk, vk = q[rows[k0:k1]], qd[rows[k0:k1]]
        a1, a2, c = two_phase(tk[k0:k1], qk, vk)
        kl = k - k0
        tau = np.clip(te[g0:g1] - tk[k], 0.0, tk[k + 1] - tk[k])[:, None]
        v0, ck, a1k, a2k = vk[kl], c[kl], a1[kl], a2[kl]
        first = tau <= ck
        u = tau - ck
        vc = v0 + a1k * ck
        qc = qk[kl] + v0 * ck + a1k * ck**2 / 2
        qn[g0:g1] = np.where(first, qk[kl] + v0 * tau + a1k * tau**2 / 2,
                             qc + vc * u + a2k * u**2 / 2)
        qdn[g0:g1] = np.where(first, v0 + a1k * tau, vc + a2k * u)
    qdn[tn > t[-1]] = 0.0
    return qn, qdn
