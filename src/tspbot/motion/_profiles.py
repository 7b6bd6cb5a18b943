"""The timed profiles behind :mod:`tspbot.motion.timing`: a joint path's spline, grid, TOPP solve and
limit verification (:class:`SplinePathTiming`), the trapezoidal joint-space line of ``ptp``
(:class:`LinearProfile`), and the input checks they share."""

from __future__ import annotations

import numpy as np

from tspbot.errors import ParameterError

from ._spline import NaturalSpline
from ._topp import interval_ratios, solve_topp

# Grid points whose interval overshoots by more than this get tightened limits and are re-solved.
_REFINE_TOL = 0.02
_MAX_REFINE = 12
_MIN_STEP = 1e-12  # rad; consecutive waypoints closer than this are merged


def joint_limits(robot, speed_scale: float, accel_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration limits (rad/s, rad/s^2), shape (dof,) each, after scaling."""
    if not (np.isfinite(speed_scale) and 0.0 < speed_scale <= 1.0):
        raise ParameterError(f"speed_scale must be in (0, 1], got {speed_scale!r}")
    if not (np.isfinite(accel_scale) and 0.0 < accel_scale <= 1.0):
        raise ParameterError(f"accel_scale must be in (0, 1], got {accel_scale!r}")
    vmax = np.asarray(robot.vmax, float).reshape(-1)
    amax = np.asarray(robot.amax, float).reshape(-1)
    if np.any(~np.isfinite(vmax)) or np.any(vmax <= 0) or np.any(~np.isfinite(amax)) or np.any(amax <= 0):
        raise ParameterError(f"robot {getattr(robot, 'name', '?')}: vmax and amax must be positive")
    return vmax * speed_scale, amax * accel_scale


def check_q(q: np.ndarray, dof: int) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != dof:
        raise ParameterError(f"joint path must have shape (N, {dof}), got {q.shape}")
    if len(q) == 0:
        raise ParameterError("joint path is empty")
    if not np.all(np.isfinite(q)):
        raise ParameterError("joint path contains NaN or infinite values")
    return q


def dedupe(q: np.ndarray) -> np.ndarray:
    """Drop waypoints that repeat the previous kept one (the spline needs increasing s)."""
    if len(q) < 2:
        return q
    step = np.linalg.norm(np.diff(q, axis=0), axis=1)
    keep = np.ones(len(q), bool)
    keep[1:] = step > _MIN_STEP
    return q[keep]


def spline_grid(q: np.ndarray, grid_factor: int) -> tuple[np.ndarray, NaturalSpline, np.ndarray]:
    """Knots (chord length), natural cubic spline and grid of a joint path through distinct
    waypoints ``q``: ``grid_factor`` grid points per waypoint interval, and the last knot."""
    step = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s_knots = np.concatenate([[0.0], np.cumsum(step)])
    spline = NaturalSpline(s_knots, q)
    k = np.arange(grid_factor) / grid_factor
    s0, h = s_knots[:-1], np.diff(s_knots)
    s = np.concatenate([(s0[:, None] + h[:, None] * k[None, :]).ravel(), s_knots[-1:]])
    return s_knots, spline, s


def grid_samples(q: np.ndarray, grid_factor: int) -> np.ndarray:
    """The joint samples of :meth:`SplinePathTiming.samples` (the path's spline at its grid, ends
    exact) for distinct waypoints ``q``: where the samples lie depends on the waypoints alone, not on
    the timing, so a path can be checked before it is timed."""
    _knots, spline, s = spline_grid(q, grid_factor)
    out = spline(s)
    out[0], out[-1] = q[0], q[-1]
    return out


class SplinePathTiming:
    """A joint path through waypoints (natural cubic spline in chord length) with its time-optimal timing."""

    def __init__(self, q: np.ndarray, vlim: np.ndarray, alim: np.ndarray, grid_factor: int):
        self.q_way = q
        self.dof = q.shape[1]
        self.s_knots, self.spline, self.s = spline_grid(q, grid_factor)
        self.vlim, self.alim = vlim, alim
        self.refinements = 0
        self._solve()

    def _solve(self) -> None:
        s = self.s
        n = len(s)
        dq = self.spline(s, 1)
        ddq = self.spline(s, 2)
        ds = np.diff(s)
        V = np.broadcast_to(self.vlim, (n, self.dof)).copy()
        A = np.broadcast_to(self.alim, (n, self.dof)).copy()
        for it in range(_MAX_REFINE + 1):
            x, u, _ = solve_topp(dq, ddq, ds, V, A, 0.0, 0.0)
            rv, ra = self._interval_ratios(dq, ddq, ds, x, u)
            bad_v = rv > 1.0 + _REFINE_TOL
            bad_a = ra > 1.0 + _REFINE_TOL
            if it == _MAX_REFINE or not (bad_v.any() or bad_a.any()):
                break
            self.refinements += 1
            # Tighten both ends of each offending interval. Scaling by 1/r alone stalls where the
            # interval bulges between ends that are far from their limits, so the new limit is the
            # ends' current use divided by r (at least 5 % of nominal, so the path never stalls).
            idx = np.nonzero(bad_v)[0]
            if len(idx):
                use = np.maximum(np.abs(dq[idx]) * np.sqrt(np.maximum(x[idx], 0))[:, None],
                                 np.abs(dq[idx + 1]) * np.sqrt(np.maximum(x[idx + 1], 0))[:, None]) / self.vlim
                f = (np.maximum(use.max(axis=1), 0.05) / rv[idx])[:, None] * self.vlim
                V[idx] = np.minimum(V[idx], f)
                V[idx + 1] = np.minimum(V[idx + 1], f)
            idx = np.nonzero(bad_a)[0]
            if len(idx):
                uu = u[idx][:, None]
                use = np.maximum(np.abs(dq[idx] * uu + ddq[idx] * x[idx, None]),
                                 np.abs(dq[idx + 1] * uu + ddq[idx + 1] * x[idx + 1, None])) / self.alim
                f = (np.maximum(use.max(axis=1), 0.05) / ra[idx])[:, None] * self.alim
                A[idx] = np.minimum(A[idx], f)
                A[idx + 1] = np.minimum(A[idx + 1], f)
        self.dq, self.ddq, self.x, self.u = dq, ddq, np.maximum(x, 0.0), u
        sd = np.sqrt(self.x)
        den = sd[:-1] + sd[1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(den > 0, 2.0 * ds / np.where(den > 0, den, 1.0), np.sqrt(4.0 * ds / np.maximum(np.abs(u), 1e-300)))
        self.t = np.concatenate([[0.0], np.cumsum(dt)])
        self.sd = sd
        self.max_ratio_v = float(rv.max(initial=0.0))
        self.max_ratio_a = float(ra.max(initial=0.0))

    def _interval_ratios(self, dq, ddq, ds, x, u):
        """Worst velocity / acceleration ratio to the nominal limit inside each grid interval (compiled)."""
        sm = self.s[:-1] + 0.5 * ds
        return interval_ratios(dq, ddq, self.spline(sm, 1), self.spline(sm, 2), x, u, self.vlim, self.alim)

    def interval_ratios_reference(self, dq, ddq, ds, x, u):
        """Numpy version of :meth:`_interval_ratios`, for tests.

        Within one interval q'' is linear and q' quadratic in s and x is linear, so the joint acceleration
        is an exact quadratic in s: its maximum comes from the end values, the midpoint and the vertex.
        """
        s = self.s
        x = np.maximum(x, 0.0)
        sm = s[:-1] + 0.5 * ds
        xm = np.maximum(0.5 * (x[:-1] + x[1:]), 0.0)
        dqm = self.spline(sm, 1)
        ddqm = self.spline(sm, 2)
        uu = u[:, None]
        y0 = dq[:-1] * uu + ddq[:-1] * x[:-1, None]
        y1 = dq[1:] * uu + ddq[1:] * x[1:, None]
        ym = dqm * uu + ddqm * xm[:, None]
        c = 2.0 * (y1 - 2.0 * ym + y0)
        b = y1 - y0 - c
        with np.errstate(divide="ignore", invalid="ignore"):
            fs = np.where(np.abs(c) > 1e-300, -b / (2.0 * c), -1.0)
            yv = np.where((fs > 0) & (fs < 1), y0 + b * fs + c * fs * fs, 0.0)
        amax = np.maximum.reduce([np.abs(y0), np.abs(y1), np.abs(ym), np.abs(yv)])
        ra = (amax / self.alim).max(axis=1)
        # velocity: the quartic p(f)^2 x(f) sampled finely (the kernel solves for its extremes exactly)
        f = np.linspace(0.0, 1.0, 65)[:, None, None]
        p0, pm, p1 = dq[:-1], dqm, dq[1:]
        pc = 2.0 * (p1 - 2.0 * pm + p0)
        pb = p1 - p0 - pc
        pv = p0 + pb * f + pc * f * f
        xv = np.maximum(x[:-1, None] + (x[1:] - x[:-1])[:, None] * f, 0.0)
        rv = ((np.abs(pv) * np.sqrt(xv)).max(axis=0) / self.vlim).max(axis=1)
        return rv, ra

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, qd, qdd) at the grid points; qdd uses the control of the interval that starts there."""
        q = self.spline(self.s)
        q[0], q[-1] = self.q_way[0], self.q_way[-1]  # as grid_samples
        qd = self.dq * self.sd[:, None]
        uu = np.concatenate([self.u, self.u[-1:]]) if len(self.u) else np.zeros(1)
        qdd = self.dq * uu[:, None] + self.ddq * self.x[:, None]
        return self.t, q, qd, qdd

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact (q, qd, qdd) at times ``t`` (s), shape (K, dof) each; clamped to [0, duration]."""
        t = np.clip(np.asarray(t, float), 0.0, self.t[-1])
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        tau = t - self.t[i]
        sd0 = self.sd[i]
        u = self.u[i]
        s = np.minimum(self.s[i] + sd0 * tau + 0.5 * u * tau * tau, self.s[i + 1])
        sd = np.maximum(sd0 + u * tau, 0.0)
        d1 = self.spline(s, 1)
        return self.spline(s), d1 * sd[:, None], d1 * u[:, None] + self.spline(s, 2) * (sd * sd)[:, None]


class LinearProfile:
    """Rest-to-rest straight line in joint space with a trapezoidal profile of the line parameter."""

    def __init__(self, q0: np.ndarray, q1: np.ndarray, vlim: np.ndarray, alim: np.ndarray):
        self.q0, self.dqv = q0, q1 - q0
        d = np.abs(self.dqv)
        moving = d > 0
        if not moving.any():
            self.V = self.A = 1.0
            self.ta = self.tc = self.T = 0.0
            return
        # line parameter sigma in [0, 1]: sigma' <= V, sigma'' <= A keep every joint within its limits
        self.V = float(np.min(vlim[moving] / d[moving]))
        self.A = float(np.min(alim[moving] / d[moving]))
        if self.V * self.V / self.A >= 1.0:  # triangle: never reaches V
            self.ta = float(np.sqrt(1.0 / self.A))
            self.V = self.A * self.ta
            self.tc = 0.0
        else:
            self.ta = self.V / self.A
            self.tc = 1.0 / self.V - self.ta
        self.T = 2.0 * self.ta + self.tc

    def sigma(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.asarray(t, float), 0.0, self.T)
        A, V, ta, tc, T = self.A, self.V, self.ta, self.tc, self.T
        s = np.empty_like(t)
        sd = np.empty_like(t)
        sdd = np.empty_like(t)
        m1 = t < ta
        m3 = t > ta + tc
        m2 = ~(m1 | m3)
        s[m1] = 0.5 * A * t[m1] ** 2
        sd[m1] = A * t[m1]
        sdd[m1] = A
        s[m2] = 0.5 * A * ta * ta + V * (t[m2] - ta)
        sd[m2] = V
        sdd[m2] = 0.0
        r = T - t[m3]
        s[m3] = 1.0 - 0.5 * A * r * r
        sd[m3] = A * r
        sdd[m3] = -A
        if T == 0.0:
            s[:] = 1.0
            sd[:] = 0.0
            sdd[:] = 0.0
        return s, sd, sdd

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd = self.sigma(t)
        return (self.q0 + s[:, None] * self.dqv, sd[:, None] * self.dqv, sdd[:, None] * self.dqv)
