"""Time parameterisation: the compiled TOPP against its reference and toppra; limits between samples."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.errors import ParameterError
from tspbot.motion import ptp, time_path
from tspbot.motion._profiles import SplinePathTiming
from tspbot.motion._topp import solve_topp, solve_topp_reference

ROBOT = SimpleNamespace(name="limits", dof=3, vmax=np.array([3.0, 2.0, 3.0]), amax=np.array([5.0, 8.0, 5.0]))


def wavy(n, seed, dof=3, amp=0.6):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)[:, None]
    f = rng.uniform(0.5, 3.0, dof)
    ph = rng.uniform(0, 2 * np.pi, dof)
    return amp * np.sin(2 * np.pi * f * s + ph) + rng.normal(0, 0.002, (n, dof)).cumsum(axis=0)


def dense_ratios(tp, robot, speed_scale, per_interval=6):
    tt = np.unique(np.concatenate([np.linspace(a, b, per_interval + 1) for a, b in itertools.pairwise(tp.t)]))
    _, qd, qdd = tp.evaluate(tt)
    return (np.abs(qd) / (speed_scale * robot.vmax)).max(), (np.abs(qdd) / robot.amax).max()


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 40), gf=st.integers(1, 4))
def test_kernel_matches_reference(seed, n, gf):
    q = wavy(n, seed)
    sp = SplinePathTiming(q, ROBOT.vmax * 0.3, ROBOT.amax, gf)
    dq, ddq, ds = sp.spline(sp.s, 1), sp.spline(sp.s, 2), np.diff(sp.s)
    V = np.broadcast_to(ROBOT.vmax * 0.3, dq.shape).copy()
    A = np.broadcast_to(ROBOT.amax, dq.shape).copy()
    x1, _u1, ok1 = solve_topp(dq, ddq, ds, V, A, 0.0, 0.0)
    x2, _u2, ok2 = solve_topp_reference(dq, ddq, ds, V, A, 0.0, 0.0)
    assert ok1
    assert ok2
    np.testing.assert_allclose(x1, x2, rtol=1e-6, atol=1e-9 * max(1.0, x2.max()))
    assert x1[0] == 0.0
    assert x1[-1] == 0.0


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 300), speed=st.sampled_from([0.1, 0.2, 1.0]),
       gf=st.sampled_from([1, 2, 4]))
def test_limits_hold_between_samples(seed, n, speed, gf):
    q = wavy(n, seed)
    tp = time_path(ROBOT, q, speed_scale=speed, grid_factor=gf)
    rv, ra = dense_ratios(tp, ROBOT, speed)
    assert rv <= 1.05
    assert ra <= 1.05
    assert np.all(np.diff(tp.t) >= 0)
    np.testing.assert_array_equal(tp.q[0], q[0])
    np.testing.assert_array_equal(tp.q[-1], q[-1])
    assert np.abs(tp.qd[0]).max() == 0.0
    assert np.abs(tp.qd[-1]).max() == 0.0


def test_sharp_path_limits_and_refinement():
    # a zig-zag in joint space: the spline swings between waypoints, the grid alone would overshoot
    q = np.zeros((40, 3))
    q[:, 0] = np.arange(40) * 0.05
    q[::2, 1] = 0.05
    tp = time_path(ROBOT, q, speed_scale=1.0, grid_factor=1)
    rv, ra = dense_ratios(tp, ROBOT, 1.0, per_interval=20)
    assert rv <= 1.05
    assert ra <= 1.05
    assert tp.stats["max_ratio_a"] <= 1.05


def test_straight_line_is_time_optimal_trapezoid():
    robot = SimpleNamespace(dof=1, vmax=np.array([1.0]), amax=np.array([2.0]))
    q = np.linspace(0.0, 2.0, 50)[:, None]
    tp = time_path(robot, q, speed_scale=0.5, grid_factor=4)
    v, a, d = 0.5, 2.0, 2.0
    assert tp.duration == pytest.approx(d / v + v / a, rel=0.01)
    p = ptp(np.zeros(1), np.array([2.0]), robot, 0.5)
    assert p.duration == pytest.approx(d / v + v / a, rel=1e-9)


def test_agrees_with_toppra():
    toppra = pytest.importorskip("toppra")
    import toppra.algorithm as algo
    from toppra import constraint

    toppra.setup_logging("WARNING")
    for seed in (0, 1):
        q = wavy(80, seed)
        tp = time_path(ROBOT, q, speed_scale=0.2, grid_factor=4)
        ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        path = toppra.SplineInterpolator(ss, q)
        grid = np.interp(np.arange(4 * (len(ss) - 1) + 1) / 4, np.arange(len(ss)), ss)
        inst = algo.TOPPRA([constraint.JointVelocityConstraint(0.2 * ROBOT.vmax),
                            constraint.JointAccelerationConstraint(ROBOT.amax)], path, gridpoints=grid,
                           parametrizer="ParametrizeConstAccel")
        ref = inst.compute_trajectory(0, 0)
        assert tp.duration == pytest.approx(ref.duration, rel=0.03)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), speed=st.sampled_from([0.05, 0.2, 1.0]))
def test_ptp_limits_and_synchronisation(seed, speed):
    rng = np.random.default_rng(seed)
    q0, q1 = rng.uniform(-2, 2, 3), rng.uniform(-2, 2, 3)
    p = ptp(q0, q1, ROBOT, speed)
    tt = np.linspace(0, p.duration, 2001)
    q, qd, qdd = p.evaluate(tt)
    assert (np.abs(qd) / (speed * ROBOT.vmax)).max() <= 1 + 1e-9
    assert (np.abs(qdd) / ROBOT.amax).max() <= 1 + 1e-9
    # straight line in joint space: every joint at the same fraction of its way at every time
    frac = (q - q0) / (q1 - q0)
    assert np.ptp(frac, axis=1).max() < 1e-9
    np.testing.assert_array_equal(p.q[-1], q1)
    # one joint is at its velocity or acceleration limit (the profile is as fast as the limits allow)
    assert max((np.abs(qd) / (speed * ROBOT.vmax)).max(), (np.abs(qdd) / ROBOT.amax).max()) > 0.999


def test_degenerate_and_deterministic():
    q = wavy(100, 3)
    a, b = time_path(ROBOT, q), time_path(ROBOT, q)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.q, b.q)
    still = time_path(ROBOT, np.repeat(q[:1], 5, axis=0))
    assert still.duration == 0.0
    assert len(still.t) == 1
    assert ptp(q[0], q[0], ROBOT).duration == 0.0
    s = a.sample(0.05)
    assert s.t[-1] == pytest.approx(a.duration)
    assert np.allclose(np.diff(s.t), s.t[1] - s.t[0])


@pytest.mark.parametrize("kw", [{"speed_scale": 0.0}, {"speed_scale": 1.5}, {"accel_scale": -1.0},
                                {"grid_factor": 0}])
def test_bad_parameters(kw):
    with pytest.raises(ParameterError):
        time_path(ROBOT, wavy(10, 0), **kw)


def test_bad_shapes():
    with pytest.raises(ParameterError):
        time_path(ROBOT, np.zeros((10, 2)))
    with pytest.raises(ParameterError):
        time_path(ROBOT, np.full((10, 3), np.nan))
    with pytest.raises(ParameterError):
        ptp(np.zeros(3), np.ones(3), ROBOT, 0.2, dt=0.0)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 60))
def test_interval_check_kernel_matches_reference(seed, n):
    q = wavy(n, seed)
    sp = SplinePathTiming(q, ROBOT.vmax * 0.2, ROBOT.amax, 2)
    dq, ddq, ds = sp.dq, sp.ddq, np.diff(sp.s)
    a = sp._interval_ratios(dq, ddq, ds, sp.x, sp.u)
    b = sp.interval_ratios_reference(dq, ddq, ds, sp.x, sp.u)
    # velocity: the kernel solves for the interior extreme, the reference samples 65 points per interval
    assert np.all(b[0] <= a[0] * (1 + 1e-9) + 1e-12)
    assert np.all(a[0] <= b[0] * (1 + 1e-3) + 1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-9, atol=1e-12)
    # and the exact in-between maximum is what dense sampling sees
    tp = time_path(ROBOT, q, speed_scale=0.2, grid_factor=2)
    rv, ra = dense_ratios(tp, ROBOT, 0.2, per_interval=40)
    assert ra <= tp.stats["max_ratio_a"] * (1 + 1e-6) + 1e-12
    assert rv <= tp.stats["max_ratio_v"] * (1 + 1e-6) + 1e-12


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 50))
def test_natural_spline_matches_scipy(seed, n):
    from scipy.interpolate import CubicSpline

    from tspbot.motion._spline import NaturalSpline

    rng = np.random.default_rng(seed)
    s = np.cumsum(rng.uniform(0.1, 1.0, n))
    y = rng.normal(size=(n, 3))
    x = np.linspace(s[0], s[-1], 97)
    ours = NaturalSpline(s, y)
    ref = CubicSpline(s, y, axis=0, bc_type="natural")
    for nu in (0, 1, 2):
        np.testing.assert_allclose(ours(x, nu), ref(x, nu), rtol=1e-9, atol=1e-9)
