"""Compiled kernel of the priced separation (:func:`tspbot.colour.tone.priced_coverages`).

The numpy solver (``tone._priced_solve_reference``) steps every colour at once: each Gauss-Newton
step and each halving of the backtracking evaluates the coverage model, the light of the layers, its
cube root and the objective over all rows, through (N, K, 3) temporaries and ~1000 small-array calls
per solve, and every halving re-evaluates all rows until the last one is done. Here every row is
stepped by itself in one pass (coverage, slope, product over the pens, cube root, opponent axes,
objective, the K x K normal equations and its own halvings), so a row that takes its full step
evaluates the objective once. The iterations stay global as in the reference: every row steps until *all* rows have converged (or ``iterations`` steps), so the result
is the reference's up to rounding (the order of a few sums and the linear solve differ; see
tests/colour/test_tone_kernels.py).

The coverage model's formulas are :meth:`tspbot.colour.tone.CoverageModel.coverage` and
:meth:`~tspbot.colour.tone.CoverageModel.slope` written per scalar, with the same operations in the
same order (a test holds them equal to the methods).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["coverage_and_slope", "priced_solve"]

_DAMPING = 1e-3   # Levenberg-Marquardt damping of the normal matrix (on top of the price)
_F_MIN = 1e-9     # smallest light a layer lets through (keeps R / f finite)
_HALVINGS = 10    # backtracking: the step halved at most this many times


@njit(cache=True, nogil=True, inline="always")
def _cover(x, gw, ell, q, p, inv_p):
    """Coverage of one pen at root density ``x`` (``CoverageModel.coverage(x ** 2)``), with the
    intermediate ``u = (s ell) ** q`` and ``x_line ** p`` that the slope reuses."""
    sc = np.sqrt(x * x)
    u = (sc * ell) ** q
    eta = 1.0 / (1.0 + u)
    xl = gw * sc * eta
    xp = xl ** p
    return xl / (1.0 + xp) ** inv_p, u, xp


@njit(cache=True, nogil=True, inline="always")
def _slope(x, u, xp, gw, ell, q, p, slope_exp):
    """``CoverageModel.slope(x)`` from :func:`_cover`'s ``u`` and ``xp`` at the same ``x`` (computed
    afresh where ``sqrt(x * x)`` is not ``x``: subnormal roots)."""
    s = x if (x >= 0.0 or np.isnan(x)) else 0.0
    if np.sqrt(x * x) != s:
        u = (s * ell) ** q
        xp = (gw * s * (1.0 / (1.0 + u))) ** p
    eta = 1.0 / (1.0 + u)
    return (1.0 + xp) ** slope_exp * gw * eta * (1.0 - q * u * eta)


@njit(cache=True, nogil=True)
def coverage_and_slope(x, gw, ell, q, p):
    """Coverage and slope of one pen at root densities ``x`` (any shape), for tests.

    ``gw`` is ``gain * width_mm * tour_constant``, ``ell`` the unresolved spacing (mm), ``q`` and ``p``
    the retention and overlap exponents (see :class:`tspbot.colour.tone.CoverageModel`).
    """
    flat = x.ravel()
    cov = np.empty(flat.size)
    slope = np.empty(flat.size)
    inv_p = 1.0 / p
    slope_exp = -1.0 - 1.0 / p
    for i in range(flat.size):
        a, u, xp = _cover(flat[i], gw, ell, q, p, inv_p)
        cov[i] = a
        slope[i] = _slope(flat[i], u, xp, gw, ell, q, p, slope_exp)
    return cov.reshape(x.shape), slope.reshape(x.shape)


@njit(cache=True, nogil=True, inline="always")
def _objective(x, t0, t1, t2, B, hue, gw, ell, q, p, inv_p, opp, price, floor, a, u, xp, R, e, x0, a0,
               u0, xp0):
    """The priced objective of one row at root densities ``x`` (K,); fills the pens' coverages
    ``a``, ``u``, ``xp`` (K,), the layers' light ``R`` and the error ``e`` on the opponent axes (3,).
    A pen whose ``x`` is its ``x0`` takes its values from ``a0``, ``u0``, ``xp0`` (the same numbers,
    not computed again: the backtracking's trials leave the pens at a bound where they are)."""
    K = x.shape[0]
    ssq = 0.0
    ah = 0.0
    for k in range(K):
        if x[k] == x0[k]:
            a[k] = a0[k]
            u[k] = u0[k]
            xp[k] = xp0[k]
        else:
            a[k], u[k], xp[k] = _cover(x[k], gw[k], ell, q, p, inv_p)
        ssq += x[k] * x[k]
        ah += a[k] * hue[k]
    cr0 = 0.0
    cr1 = 0.0
    cr2 = 0.0
    for c in range(3):
        r = 1.0
        for k in range(K):
            f = 1.0 - a[k] * B[k, c]
            if f < _F_MIN:
                f = _F_MIN
            r = f if k == 0 else r * f
        if r < floor:
            r = floor
        R[c] = r
        cr = np.cbrt(r)
        if c == 0:
            cr0 = cr
        elif c == 1:
            cr1 = cr
        else:
            cr2 = cr
    err = 0.0
    for c in range(3):
        e[c] = cr0 * opp[c, 0] + cr1 * opp[c, 1] + cr2 * opp[c, 2] - (t0 if c == 0 else t1 if c == 1 else t2)
        err += e[c] * e[c]
    return err + price * ssq + ah


@njit(cache=True, nogil=True, inline="always")
def _gn_step(s, A, U, XP, RR, E, n, B, hue, smax, gw, ell, q, p, slope_exp, opp, price, damp,
             J, g, H, L, y, free, w3, step):
    """Row ``n``'s projected Gauss-Newton step into ``step[n]``: pens at a bound the gradient pushes
    against stay; the free ones solve the damped normal equations (by Cholesky: ``J J^T`` plus the
    damping is positive definite)."""
    K = s.shape[1]
    # Jacobian of e (opponent axes) over s: d e_c / d s_k = opp . (1/3) R^(-2/3) dR/da_k da_k/ds_k,
    # with dR_c/da_k = -B_kc R_c / f_kc
    for c in range(3):
        w3[c] = RR[n, c] ** (-2.0 / 3.0) / 3.0
    for k in range(K):
        da = _slope(s[n, k], U[n, k], XP[n, k], gw[k], ell, q, p, slope_exp)
        raw0 = 0.0
        raw1 = 0.0
        raw2 = 0.0
        for c in range(3):
            f = 1.0 - A[n, k] * B[k, c]
            if f < _F_MIN:
                f = _F_MIN
            v = (-B[k, c]) * (RR[n, c] / f) * w3[c] * da
            if c == 0:
                raw0 = v
            elif c == 1:
                raw1 = v
            else:
                raw2 = v
        gk = 0.0
        for c in range(3):
            J[k, c] = raw0 * opp[c, 0] + raw1 * opp[c, 1] + raw2 * opp[c, 2]
            gk += J[k, c] * E[n, c]
        g[k] = gk + price * s[n, k] + 0.5 * hue[k] * da
    nf = 0
    for k in range(K):
        step[n, k] = 0.0
        if not ((s[n, k] <= 0.0 and g[k] > 0.0) or (s[n, k] >= smax[k] and g[k] < 0.0)):
            free[nf] = k
            nf += 1
    for i in range(nf):
        ki = free[i]
        for j in range(i + 1):
            kj = free[j]
            h = J[ki, 0] * J[kj, 0] + J[ki, 1] * J[kj, 1] + J[ki, 2] * J[kj, 2]
            H[i, j] = h + damp if i == j else h
    for i in range(nf):
        for j in range(i + 1):
            v = H[i, j]
            for m in range(j):
                v -= L[i, m] * L[j, m]
            if i == j:
                L[i, i] = np.sqrt(v)
            else:
                L[i, j] = v / L[j, j]
    for i in range(nf):
        v = -g[free[i]]
        for m in range(i):
            v -= L[i, m] * y[m]
        y[i] = v / L[i, i]
    for i in range(nf - 1, -1, -1):
        v = y[i]
        for m in range(i + 1, nf):
            v -= L[m, i] * step[n, free[m]]
        step[n, free[i]] = v / L[i, i]


@njit(cache=True, nogil=True)
def priced_solve(s, t, B, hue, smax, gw, ell, q, p, opp, price, floor, iterations):
    """Projected Gauss-Newton with backtracking for the priced separation, in place on ``s``.

    Parameters
    ----------
    s : ndarray, shape (N, K)
        Square roots of the stipple densities (points per mm²), the start; overwritten with the
        solution. Within ``[0, smax]``.
    t : ndarray, shape (N, 3)
        The targets' cube-root light over the paper's on the opponent axes (``opp``).
    B : ndarray, shape (K, 3)
        Share of the light each pen's ink absorbs, per linear channel.
    hue : ndarray, shape (K,)
        Weight of each pen's coverage (its hue cost).
    smax : ndarray, shape (K,)
        Root density of each pen's knee.
    gw, ell, q, p
        The coverage model per pen: ``gain * width_mm * tour_constant`` (K,), the unresolved spacing
        (mm), the retention and overlap exponents.
    opp : ndarray, shape (3, 3)
        Opponent axes (rows) of cube-root RGB.
    price, floor : float
        Weight of a point per mm², and the light below which the cube root's slope is not followed.
    iterations : int
        Most Gauss-Newton steps; fewer once no row's objective falls by more than 1e-10 (relative).

    Returns
    -------
    int
        The steps taken.
    """
    N, K = s.shape
    inv_p = 1.0 / p
    slope_exp = -1.0 - 1.0 / p
    damp = price + _DAMPING
    # each row's state at its current point, kept between the global iterations
    obj = np.empty(N)
    A = np.empty((N, K))
    U = np.empty((N, K))
    XP = np.empty((N, K))
    RR = np.empty((N, 3))
    E = np.empty((N, 3))
    # the row being stepped, in arrays of its own (no views in the loops: each costs a reference count)
    x = np.empty(K)
    a = np.empty(K)
    u = np.empty(K)
    xp = np.empty(K)
    R = np.empty(3)
    e = np.empty(3)
    nan = np.full(K, np.nan)  # (no pen's values to reuse)
    for n in range(N):
        for k in range(K):
            x[k] = s[n, k]
        obj[n] = _objective(x, t[n, 0], t[n, 1], t[n, 2], B, hue, gw, ell, q, p, inv_p, opp, price,
                            floor, a, u, xp, R, e, nan, nan, nan, nan)
        for k in range(K):
            A[n, k] = a[k]
            U[n, k] = u[k]
            XP[n, k] = xp[k]
        for c in range(3):
            RR[n, c] = R[c]
            E[n, c] = e[c]
    J = np.empty((K, 3))
    g = np.empty(K)
    H = np.empty((K, K))
    L = np.empty((K, K))
    y = np.empty(K)
    step = np.empty((N, K))
    free = np.empty(K, dtype=np.int64)
    trial = np.empty(K)
    ta = np.empty(K)
    tu = np.empty(K)
    txp = np.empty(K)
    tR = np.empty(3)
    te = np.empty(3)
    w3 = np.empty(3)
    # a row whose every halving failed keeps its state, so it would take the same step and fail the
    # same way at every later iteration: it is left where it is (its objective did not fall, so it
    # counts as converged)
    stuck = np.zeros(N, dtype=np.bool_)
    taken = 0
    for _it in range(iterations):
        taken += 1
        converged = True
        for n in range(N):
            if stuck[n]:
                continue
            _gn_step(s, A, U, XP, RR, E, n, B, hue, smax, gw, ell, q, p, slope_exp, opp, price, damp,
                     J, g, H, L, y, free, w3, step)
            for k in range(K):
                x[k] = s[n, k]
                a[k] = A[n, k]
                u[k] = U[n, k]
                xp[k] = XP[n, k]
            alpha = 1.0
            o = obj[n]
            for _half in range(_HALVINGS):
                moved = False
                for k in range(K):
                    v = x[k] + alpha * step[n, k]
                    if v < 0.0:
                        v = 0.0
                    if v > smax[k]:
                        v = smax[k]
                    trial[k] = v
                    moved = moved or v != x[k]
                if not moved:
                    # the step rounds away (or every pen is held at a bound): the trial is the row
                    # itself, and so are those at shorter steps; its objective cannot fall
                    break
                t_obj = _objective(trial, t[n, 0], t[n, 1], t[n, 2], B, hue, gw, ell, q, p, inv_p, opp,
                                   price, floor, ta, tu, txp, tR, te, x, a, u, xp)
                if t_obj < o:
                    for k in range(K):
                        s[n, k] = trial[k]
                        A[n, k] = ta[k]
                        U[n, k] = tu[k]
                        XP[n, k] = txp[k]
                    for c in range(3):
                        RR[n, c] = tR[c]
                        E[n, c] = te[c]
                    obj[n] = t_obj
                    break
                alpha *= 0.5
            if not (o - obj[n] <= 1e-10 * (1.0 + o)):
                converged = False
            elif obj[n] == o:
                stuck[n] = True
        if converged:
            break
    return taken
