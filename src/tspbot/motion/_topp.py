"""Time-optimal path parameterisation on a path-parameter grid (compiled kernel + numpy reference).

The problem, in the discretisation TOPP-RA uses (Pham & Pham, IEEE T-RO 34(3), 2018): on grid points
``s_0 < ... < s_{n-1}`` the state is ``x_i = sdot_i**2`` and the control on interval ``i`` is the constant
path acceleration ``u_i``, so ``x_{i+1} = x_i + 2 ds_i u_i``. Box joint limits give, at every grid point,

    x_i <= (v_j / |q'_j|)**2            (velocity)
    -a_j <= q'_j u_i + q''_j x_i <= a_j (acceleration)

A backward pass computes the largest controllable ``x`` at each grid point (from which the path end can
still be reached at rest), a forward pass takes the largest admissible ``u`` that stays controllable. For
box constraints the feasible ``u`` at a given ``x`` is an interval between a max of lines and a min of lines
in ``x``, so the largest controllable ``x`` is an exact pairwise minimum: no LP solver is needed, which is
what makes 10^5-10^6 grid points cost milliseconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["solve_topp", "solve_topp_reference"]

_EPS_DQ = 1e-12
_X_CAP = 1e12  # squared path speed cap where no joint moves (never binding on real paths)


@njit(cache=True, nogil=True)
def _lines(dq, ddq, alim, dq1, ddq1, alim1, ds, kmax_next, lo_a, lo_b, up_a, up_b):
    """Fill the lower (u >= a x + b) and upper (u <= a x + b) lines; return (n_lo, n_up, x_direct).

    Each joint contributes its acceleration limit at this grid point with this interval's ``u`` and,
    when there is a next point (``ds > 0``), at the next point with the same ``u`` (where
    ``x_next = x + 2 ds u``): the limits then hold at both ends of every interval.
    """
    dof = dq.shape[0]
    n_lo = 0
    n_up = 0
    x_direct = np.inf
    for side in range(2 if ds > 0.0 else 1):
        for j in range(dof):
            if side == 0:
                c = dq[j]
                d = ddq[j]
                a = alim[j]
            else:
                c = dq1[j] + 2.0 * ds * ddq1[j]
                d = ddq1[j]
                a = alim1[j]
            if abs(c) > _EPS_DQ:
                slope = -d / c
                off = a / abs(c)
                lo_a[n_lo] = slope
                lo_b[n_lo] = -off
                n_lo += 1
                up_a[n_up] = slope
                up_b[n_up] = off
                n_up += 1
            elif abs(d) > 0.0:
                x_direct = min(x_direct, a / abs(d))
    if ds > 0.0:
        # x_{i+1} >= 0 and x_{i+1} <= kmax_next
        lo_a[n_lo] = -1.0 / (2.0 * ds)
        lo_b[n_lo] = 0.0
        n_lo += 1
        up_a[n_up] = -1.0 / (2.0 * ds)
        up_b[n_up] = kmax_next / (2.0 * ds)
        n_up += 1
    return n_lo, n_up, x_direct


@njit(cache=True, nogil=True)
def _xvel(dq, vlim):
    x = np.inf
    for j in range(dq.shape[0]):
        c = abs(dq[j])
        if c > _EPS_DQ:
            x = min(x, (vlim[j] / c) ** 2)
    return x


@njit(cache=True, nogil=True)
def solve_topp(dq, ddq, ds, vlim, alim, x_start, x_end):
    """Compiled TOPP on a grid.

    Parameters
    ----------
    dq, ddq : ndarray, shape (n, dof)
        First and second derivatives of the joint path w.r.t. the path parameter at the grid points.
    ds : ndarray, shape (n - 1,)
        Grid steps (> 0).
    vlim, alim : ndarray, shape (n, dof)
        Joint velocity (rad/s) and acceleration (rad/s^2) limits at every grid point.
    x_start, x_end : float
        Squared path speed at the ends (0 for rest).

    Returns
    -------
    x : ndarray, shape (n,)
        Squared path speed at the grid points.
    u : ndarray, shape (n - 1,)
        Path acceleration on each interval.
    ok : bool
        False when ``x_start`` is not controllable.
    """
    n, dof = dq.shape
    m = 2 * dof + 1
    lo_a = np.empty(m)
    lo_b = np.empty(m)
    up_a = np.empty(m)
    up_b = np.empty(m)
    kmax = np.empty(n)
    kmax[n - 1] = min(x_end, _xvel(dq[n - 1], vlim[n - 1]))
    for j in range(dof):
        if abs(dq[n - 1, j]) <= _EPS_DQ and abs(ddq[n - 1, j]) > 0.0:
            kmax[n - 1] = min(kmax[n - 1], alim[n - 1, j] / abs(ddq[n - 1, j]))
    for i in range(n - 2, -1, -1):
        n_lo, n_up, xd = _lines(dq[i], ddq[i], alim[i], dq[i + 1], ddq[i + 1], alim[i + 1], ds[i], kmax[i + 1],
                                lo_a, lo_b, up_a, up_b)
        x = min(_xvel(dq[i], vlim[i]), xd)
        for k in range(n_lo):
            for mm in range(n_up):
                den = lo_a[k] - up_a[mm]
                if den > 0.0:
                    x = min(x, (up_b[mm] - lo_b[k]) / den)
        kmax[i] = min(max(x, 0.0), _X_CAP)
    xs = np.empty(n)
    us = np.empty(n - 1)
    ok = x_start <= kmax[0] * (1.0 + 1e-9) + 1e-15
    xs[0] = min(x_start, kmax[0])
    for i in range(n - 1):
        n_lo, n_up, xd = _lines(dq[i], ddq[i], alim[i], dq[i + 1], ddq[i + 1], alim[i + 1], ds[i], kmax[i + 1],
                                lo_a, lo_b, up_a, up_b)
        xi = xs[i]
        ub = np.inf
        for mm in range(n_up):
            ub = min(ub, up_a[mm] * xi + up_b[mm])
        lb = -np.inf
        for k in range(n_lo):
            lb = max(lb, lo_a[k] * xi + lo_b[k])
        u = max(ub, lb)  # lb > ub only by round-off: the state is controllable by construction
        xn = xi + 2.0 * ds[i] * u
        xn = min(max(xn, 0.0), kmax[i + 1])
        us[i] = (xn - xi) / (2.0 * ds[i])
        xs[i + 1] = xn
    return xs, us, ok


def solve_topp_reference(dq, ddq, ds, vlim, alim, x_start, x_end):
    """Plain numpy/Python version of :func:`solve_topp` (same signature), for tests.

    The backward step finds the largest controllable ``x`` by bisection on the feasibility of the
    ``u``-interval instead of the pairwise formula, so it checks the kernel by a different route.
    """
    dq = np.asarray(dq, float)
    ddq = np.asarray(ddq, float)
    n, dof = dq.shape

    def u_bounds(i, x, knext):
        lo, hi = -np.inf, np.inf
        # this point's limits with (x, u), and the next point's with (x + 2 ds u, u)
        rows = [(dq[i], ddq[i], alim[i], 0.0)]
        if i < n - 1:
            rows.append((dq[i + 1], ddq[i + 1], alim[i + 1], ds[i]))
        for c0, d, a, h in rows:
            c = c0 + 2.0 * h * d
            for j in range(dof):
                if abs(c[j]) > _EPS_DQ:
                    b1 = (a[j] - d[j] * x) / c[j]
                    b2 = (-a[j] - d[j] * x) / c[j]
                    lo, hi = max(lo, min(b1, b2)), min(hi, max(b1, b2))
                elif abs(d[j] * x) > a[j]:
                    return 1.0, -1.0
        if i < n - 1:
            lo = max(lo, -x / (2 * ds[i]))
            hi = min(hi, (knext - x) / (2 * ds[i]))
        return lo, hi

    def xvel(i):
        c = np.abs(dq[i])
        with np.errstate(divide="ignore"):
            r = np.where(c > _EPS_DQ, (vlim[i] / np.maximum(c, 1e-300)) ** 2, np.inf)
        return float(r.min())

    kmax = np.empty(n)
    top = xvel(n - 1)
    lo, hi = u_bounds(n - 1, min(top, x_end), 0.0)
    kmax[n - 1] = min(top, x_end)
    for i in range(n - 2, -1, -1):
        top = xvel(i)
        top = min(top, _X_CAP)
        lo, hi = u_bounds(i, top, kmax[i + 1])
        if lo <= hi:
            kmax[i] = top
            continue
        a, b = 0.0, top
        for _ in range(200):
            mid = 0.5 * (a + b)
            lo, hi = u_bounds(i, mid, kmax[i + 1])
            if lo <= hi:
                a = mid
            else:
                b = mid
        kmax[i] = a
    xs = np.empty(n)
    us = np.empty(n - 1)
    ok = x_start <= kmax[0] * (1 + 1e-9) + 1e-15
    xs[0] = min(x_start, kmax[0])
    for i in range(n - 1):
        lo, hi = u_bounds(i, xs[i], kmax[i + 1])
        u = max(hi, lo)
        xn = min(max(xs[i] + 2 * ds[i] * u, 0.0), kmax[i + 1])
        us[i] = (xn - xs[i]) / (2 * ds[i])
        xs[i + 1] = xn
    return xs, us, ok


@njit(cache=True, nogil=True)
def interval_ratios(dq, ddq, dqm, ddqm, x, u, vlim, alim):
    """Worst velocity and acceleration ratio to the limits inside each grid interval.

    Parameters
    ----------
    dq, ddq : ndarray, shape (n, dof)
        Path derivatives at the grid points.
    dqm, ddqm : ndarray, shape (n - 1, dof)
        Path derivatives at the interval midpoints.
    x : ndarray, shape (n,)
        Squared path speed; ``u`` (n - 1,) the path acceleration of each interval.
    vlim, alim : ndarray, shape (dof,)
        Nominal limits.

    Returns
    -------
    rv, ra : ndarray, shape (n - 1,)

    Notes
    -----
    Within one interval of a cubic spline, q'' is linear and q' quadratic in s and x is linear, so the
    joint acceleration is an exact quadratic: its extreme comes from the end values, the midpoint value
    and the vertex. The squared velocity q'^2 x is a quartic whose interior extremes solve a quadratic.
    """
    n, dof = dq.shape
    rv = np.zeros(n - 1)
    ra = np.zeros(n - 1)
    for i in range(n - 1):
        x0 = max(x[i], 0.0)
        x1 = max(x[i + 1], 0.0)
        xm = 0.5 * (x0 + x1)
        ui = u[i]
        bv = 0.0
        ba = 0.0
        for j in range(dof):
            y0 = dq[i, j] * ui + ddq[i, j] * x0
            y1 = dq[i + 1, j] * ui + ddq[i + 1, j] * x1
            ym = dqm[i, j] * ui + ddqm[i, j] * xm
            c = 2.0 * (y1 - 2.0 * ym + y0)
            b = y1 - y0 - c
            m = max(abs(y0), abs(y1), abs(ym))
            if abs(c) > 1e-300:
                f = -b / (2.0 * c)
                if 0.0 < f < 1.0:
                    m = max(m, abs(y0 + b * f + c * f * f))
            ba = max(ba, m / alim[j])
            # velocity^2 = p(f)^2 x(f) with p the exact quadratic q'(f) and x linear: its interior
            # extremes are the roots of 2 p' x + p x' (a quadratic in f)
            p0, pm, p1 = dq[i, j], dqm[i, j], dq[i + 1, j]
            pc = 2.0 * (p1 - 2.0 * pm + p0)
            pb = p1 - p0 - pc
            dx = x1 - x0
            v2 = max(p0 * p0 * x0, p1 * p1 * x1, pm * pm * xm)
            qa = 5.0 * pc * dx
            qb = 3.0 * pb * dx + 4.0 * pc * x0
            qc = 2.0 * pb * x0 + p0 * dx
            # roots by the cancellation-free formula (qa is often nearly 0: p almost linear)
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                qq = -0.5 * (qb + np.sqrt(disc)) if qb >= 0.0 else -0.5 * (qb - np.sqrt(disc))
                for k in range(2):
                    if k == 0:
                        if qa == 0.0:
                            continue
                        f = qq / qa
                    else:
                        if qq == 0.0:
                            continue
                        f = qc / qq
                    if 0.0 < f < 1.0:
                        pv = p0 + pb * f + pc * f * f
                        v2 = max(v2, pv * pv * max(x0 + dx * f, 0.0))
            bv = max(bv, np.sqrt(v2) / vlim[j])
        rv[i] = bv
        ra[i] = ba
    return rv, ra
