"""Natural cubic spline through joint waypoints (compiled), with derivatives.

The same curve as ``scipy.interpolate.CubicSpline(s, y, bc_type="natural")`` (the tests check it), built
and evaluated without scipy's per-call overhead, which dominates for the many short pieces a drawing
splits into. Natural ends (zero second derivative) suit rest-to-rest pieces.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tspbot._threads import for_row_blocks

__all__ = ["NaturalSpline"]


@njit(cache=True, nogil=True)
def _second_derivatives(s, y):
    n, dof = y.shape
    M = np.zeros((n, dof))
    if n < 3:
        return M
    m = n - 2
    c = np.empty(m)  # Thomas algorithm on the interior rows
    d = np.empty((m, dof))
    for k in range(m):
        i = k + 1
        h0 = s[i] - s[i - 1]
        h1 = s[i + 1] - s[i]
        diag = 2.0 * (h0 + h1)
        sub = h0 if k > 0 else 0.0
        sup = h1 if k < m - 1 else 0.0
        denom = diag - (sub * c[k - 1] if k > 0 else 0.0)
        c[k] = sup / denom
        for j in range(dof):
            rhs = 6.0 * ((y[i + 1, j] - y[i, j]) / h1 - (y[i, j] - y[i - 1, j]) / h0)
            d[k, j] = (rhs - (sub * d[k - 1, j] if k > 0 else 0.0)) / denom
    for j in range(dof):
        M[m, j] = d[m - 1, j]
    for k in range(m - 2, -1, -1):
        for j in range(dof):
            M[k + 1, j] = d[k, j] - c[k] * M[k + 2, j]
    return M


@njit(cache=True, nogil=True)
def _evaluate(s, y, M, x, nu):
    out = np.empty((x.shape[0], y.shape[1]))
    _evaluate_into(s, y, M, x, nu, out)
    return out


@njit(cache=True, nogil=True)
def _evaluate_into(s, y, M, x, nu, out):
    n, dof = y.shape
    for k in range(x.shape[0]):
        i = np.searchsorted(s, x[k], side="right") - 1
        i = min(max(i, 0), n - 2)
        h = s[i + 1] - s[i]
        a = s[i + 1] - x[k]
        b = x[k] - s[i]
        for j in range(dof):
            m0 = M[i, j]
            m1 = M[i + 1, j]
            c0 = y[i, j] / h - m0 * h / 6.0
            c1 = y[i + 1, j] / h - m1 * h / 6.0
            if nu == 0:
                out[k, j] = m0 * a * a * a / (6.0 * h) + m1 * b * b * b / (6.0 * h) + c0 * a + c1 * b
            elif nu == 1:
                out[k, j] = -m0 * a * a / (2.0 * h) + m1 * b * b / (2.0 * h) - c0 + c1
            else:
                out[k, j] = m0 * a / h + m1 * b / h


class NaturalSpline:
    """``spline(x, nu)``: value (nu=0), first or second derivative at ``x`` (K,), shape (K, dof).

    Parameters
    ----------
    s : ndarray, shape (n,)
        Strictly increasing knots (n >= 2).
    y : ndarray, shape (n, dof)
        Values at the knots.
    """

    def __init__(self, s: np.ndarray, y: np.ndarray) -> None:
        self.s = np.ascontiguousarray(s, dtype=np.float64)
        self.y = np.ascontiguousarray(y, dtype=np.float64)
        self.M = _second_derivatives(self.s, self.y)

    def __call__(self, x: np.ndarray, nu: int = 0) -> np.ndarray:
        x = np.ascontiguousarray(np.atleast_1d(x), dtype=np.float64)
        out = np.empty((x.shape[0], self.y.shape[1]))
        nu = int(nu)
        for_row_blocks(lambda lo, hi: _evaluate_into(self.s, self.y, self.M, x[lo:hi], nu, out[lo:hi]), len(x))
        return out
