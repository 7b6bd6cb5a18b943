"""One interpolant between a trajectory's samples for every resampling (issue 23)."""

from __future__ import annotations

import numpy as np
import pytest
from plan_samples import trajectory
from scipy.interpolate import CubicHermiteSpline

from tspbot.errors import ParameterError
from tspbot.export import _traj
from tspbot.motion.interpolate import interpolate_joints

UR = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
      "wrist_3_joint"]


def ur_traj(n: int, dt: float = 0.008):
    """A UR5e sine that never rests (peaks 0.48 rad/s, 0.38 rad/s^2), sampled every ``dt`` s."""
    t = np.arange(n) * dt
    phase = np.random.default_rng(0).uniform(0, 2 * np.pi, 6)
    q = 0.6 * np.sin(0.8 * t[:, None] + phase)
    return trajectory("left", "ur5e", UR, t, q, qd=0.48 * np.cos(0.8 * t[:, None] + phase))


def test_passes_through_the_samples():
    tr = ur_traj(n=120, dt=0.02)
    q, qd = interpolate_joints(tr.t, tr.q, tr.qd, tr.t)
    np.testing.assert_allclose(q, tr.q, atol=1e-12)
    np.testing.assert_allclose(qd, tr.qd, atol=1e-12)


def test_arm_trajectory_and_the_exporters_resample_alike():
    """``ArmTrajectory.resample`` (grid 0..T) and the exporters' ``_traj.resample`` (grid t0 + k dt)
    are the same interpolant, each on its own grid."""
    tr = ur_traj(n=200, dt=0.02)
    for r in (tr.resample(0.008), _traj.resample(_traj.track(tr), 0.008)):
        q, qd = interpolate_joints(tr.t, tr.q, tr.qd, r.t)
        np.testing.assert_array_equal(r.q, q)
        np.testing.assert_array_equal(r.qd, qd)


def test_close_to_the_cubic_hermite_it_replaced():
    """On smooth motion the two-phase interpolant and a cubic Hermite through the same samples agree
    to O(h^2) of the acceleration: here under 1e-5 rad (0.48 rad/s, 0.38 rad/s^2, 20 ms samples)."""
    tr = ur_traj(n=200, dt=0.02)
    r = tr.resample(0.005)
    h = CubicHermiteSpline(tr.t, tr.q, tr.qd, axis=0)(r.t)
    assert np.abs(r.q - h).max() < 1e-5


def test_keeps_a_bang_bang_acceleration_between_samples():
    """A rest-to-rest move at exactly a = 2 rad/s^2 sampled every 1/21 s, so that the switch from
    accelerating to braking falls between two samples: the interpolant's acceleration stays within a
    (a cubic Hermite through the same samples overshoots it there)."""
    a, T = 2.0, 1.0
    t = np.linspace(0, T, 22)
    half = t <= T / 2
    q = np.where(half, 0.5 * a * t**2, a * T**2 / 8 + a * (T / 2) * (t - T / 2) - 0.5 * a * (t - T / 2) ** 2)
    qd = np.where(half, a * t, a * (T - t))
    tn = np.linspace(0, T, 1001)
    _, qdn = interpolate_joints(t, q[:, None], qd[:, None], tn)
    acc = np.diff(qdn[:, 0]) / np.diff(tn)
    assert np.abs(acc).max() <= a * (1 + 1e-6)
    hermite = CubicHermiteSpline(t, q, qd)(tn, 2)
    assert np.abs(hermite).max() > a * 1.01  # what it replaced does not


def test_without_velocities_straight_lines():
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0], [1.0], [3.0]])
    qn, qdn = interpolate_joints(t, q, None, np.array([0.5, 1.5, 3.0]))
    assert qdn is None
    np.testing.assert_allclose(qn[:, 0], [0.5, 2.0, 3.0])


def test_resample_refuses_a_bad_step():
    with pytest.raises(ParameterError):
        ur_traj(n=20).resample(0.0)
