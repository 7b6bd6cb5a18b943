"""Time parameterisation of joint paths under joint velocity and acceleration limits.

:func:`time_path` times a joint path through waypoints (a drawing stroke, a Cartesian approach) rest to
rest, time-optimally for box joint limits (TOPP in the TOPP-RA discretisation, solved by a compiled
forward/backward pass, see :mod:`tspbot.motion._topp`). The joint path is the C2 cubic spline through the
waypoints in joint-space chord length; the grid is ``grid_factor`` points per waypoint interval, and any
interval whose exact in-between velocity or acceleration exceeds the limit by more than 2 % gets tightened
limits at its ends and is solved again, so limits hold *between* grid points, not only on them.

:func:`ptp` is a synchronised trapezoidal point-to-point move (straight line in joint space).

Units: radians, seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tspbot.errors import ParameterError

from ._profiles import LinearProfile, SplinePathTiming, check_q, dedupe, grid_samples, joint_limits

__all__ = ["TimedPath", "path_samples", "ptp", "time_path"]


@dataclass(frozen=True, eq=False)
class TimedPath:
    """A timed joint trajectory.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times in s, starting at 0, non-decreasing.
    q, qd, qdd : ndarray, shape (T, dof)
        Joint positions (rad), velocities (rad/s) and accelerations (rad/s^2) at the samples.
    stats : dict
        ``seconds`` (wall time to compute), ``grid_points``, ``refinements``, ``max_ratio_v`` /
        ``max_ratio_a`` (worst exact velocity / acceleration over the nominal limits, between samples
        included).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)
    _evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = field(
        default=None, repr=False
    )

    @property
    def duration(self) -> float:
        """Duration in s."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The exact trajectory at times ``t`` (s, shape (K,)), clamped to [0, duration].

        Returns
        -------
        q, qd, qdd : ndarray, shape (K, dof)
        """
        t = np.atleast_1d(np.asarray(t, float))
        if self._evaluate is None:
            n = len(t)
            return (np.repeat(self.q[:1], n, 0), np.zeros((n, self.dof)), np.zeros((n, self.dof)))
        return self._evaluate(t)

    def sample(self, dt: float) -> TimedPath:
        """Resample at a uniform step ``dt`` (s); both ends are included."""
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError(f"dt must be a positive number of seconds, got {dt!r}")
        n = max(int(np.ceil(self.duration / dt)), 1)
        t = np.linspace(0.0, self.duration, n + 1) if self.duration > 0 else np.zeros(1)
        q, qd, qdd = self.evaluate(t)
        return TimedPath(t, q, qd, qdd, dict(self.stats), self._evaluate)


def _single(q0: np.ndarray, stats: dict[str, Any]) -> TimedPath:
    z = np.zeros((1, len(q0)))
    return TimedPath(np.zeros(1), q0[None, :].copy(), z, z.copy(), stats, None)


def time_path(
    robot,
    q: np.ndarray,
    *,
    speed_scale: float = 0.2,
    accel_scale: float = 1.0,
    grid_factor: int = 4,
) -> TimedPath:
    """Time a joint path through waypoints, rest to rest, time-optimally under joint limits.

    Parameters
    ----------
    robot : RobotModel
        Anything with ``dof``, ``vmax`` (rad/s, shape (dof,)) and ``amax`` (rad/s^2, shape (dof,)).
    q : ndarray, shape (N, dof)
        Joint waypoints in rad. Repeated waypoints are merged.
    speed_scale : float
        Velocity limit as a fraction of ``robot.vmax`` (0.2, as the paper).
    accel_scale : float
        Acceleration limit as a fraction of ``robot.amax``.
    grid_factor : int
        Grid points per waypoint interval (>= 1). The in-between check makes the limits hold for any value;
        a finer grid gives a slightly shorter duration at proportional cost.

    Returns
    -------
    TimedPath
        Samples at the grid points (``grid_factor * (N' - 1) + 1`` of them for ``N'`` distinct waypoints),
        with exact in-between evaluation via :meth:`TimedPath.evaluate`.

    Raises
    ------
    ParameterError
        On a bad shape, non-finite values or scales outside (0, 1].
    """
    start = time.perf_counter()
    dof = int(robot.dof)
    q = check_q(q, dof)
    if not isinstance(grid_factor, (int, np.integer)) or grid_factor < 1:
        raise ParameterError(f"grid_factor must be an integer >= 1, got {grid_factor!r}")
    vlim, alim = joint_limits(robot, speed_scale, accel_scale)
    qq = dedupe(q)
    if len(qq) < 2:
        return _single(q[0], {"seconds": time.perf_counter() - start, "grid_points": 1, "refinements": 0,
                              "max_ratio_v": 0.0, "max_ratio_a": 0.0})
    sp = SplinePathTiming(qq, vlim, alim, int(grid_factor))
    t, qs, qd, qdd = sp.samples()
    stats = {
        "seconds": time.perf_counter() - start,
        "grid_points": len(t),
        "waypoints": len(qq),
        "refinements": sp.refinements,
        "max_ratio_v": sp.max_ratio_v,
        "max_ratio_a": sp.max_ratio_a,
    }
    return TimedPath(t, qs, qd, qdd, stats, sp.evaluate)


def path_samples(q: np.ndarray, *, grid_factor: int = 4) -> np.ndarray:
    """The joint samples :func:`time_path` returns for waypoints ``q`` (its ``TimedPath.q``), without
    timing them.

    The samples lie on the path's spline at fixed path parameters; only their times come from the
    time-optimal solve. So where the pen tip goes between waypoints can be checked, and a path cut,
    before the (much costlier) timing. Same shapes and rules as :func:`time_path`: repeated
    waypoints are merged, and a path with one distinct waypoint gives that single sample.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2:
        raise ParameterError(f"joint path must have shape (N, dof), got {q.shape}")
    q = check_q(q, q.shape[1])
    if not isinstance(grid_factor, (int, np.integer)) or grid_factor < 1:
        raise ParameterError(f"grid_factor must be an integer >= 1, got {grid_factor!r}")
    qq = dedupe(q)
    if len(qq) < 2:
        return q[:1].copy()
    return grid_samples(qq, int(grid_factor))


def ptp(
    q0: np.ndarray,
    q1: np.ndarray,
    robot,
    speed_scale: float = 0.2,
    *,
    accel_scale: float = 1.0,
    dt: float = 0.01,
) -> TimedPath:
    """Synchronised trapezoidal point-to-point move from ``q0`` to ``q1`` (rad), rest to rest.

    All joints move along the straight joint-space line and start and stop together; the line parameter
    has the fastest trapezoidal (or triangular) profile that keeps every joint within
    ``speed_scale * vmax`` and ``accel_scale * amax``.

    Parameters
    ----------
    q0, q1 : ndarray, shape (dof,)
        Start and goal in rad.
    robot : RobotModel
        Anything with ``dof``, ``vmax``, ``amax``.
    speed_scale, accel_scale : float
        Fractions of the robot's limits, in (0, 1].
    dt : float
        Sample step in s (the last step is shortened so that the goal is a sample).

    Returns
    -------
    TimedPath
    """
    start = time.perf_counter()
    dof = int(robot.dof)
    q0 = check_q(np.reshape(q0, (1, -1)), dof)[0]
    q1 = check_q(np.reshape(q1, (1, -1)), dof)[0]
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive number of seconds, got {dt!r}")
    vlim, alim = joint_limits(robot, speed_scale, accel_scale)
    prof = LinearProfile(q0, q1, vlim, alim)
    if prof.T == 0.0:
        return _single(q0, {"seconds": time.perf_counter() - start})
    n = max(int(np.ceil(prof.T / dt)), 2)
    t = np.linspace(0.0, prof.T, n + 1)
    q, qd, qdd = prof.evaluate(t)
    q[-1] = q1
    return TimedPath(t, q, qd, qdd, {"seconds": time.perf_counter() - start}, prof.evaluate)
