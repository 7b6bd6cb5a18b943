"""Live streaming of a UR arm's joint trajectory over RTDE (the optional ``ur_rtde`` extra).

The sequence is the one ``ur_rtde`` documents for servo control: ``moveJ`` to the first sample, then
for every sample ``initPeriod`` / ``servoJ`` / ``waitPeriod`` at the trajectory's step, and finally
``servoStop`` and ``stopScript``. At a gripper event the servo stream stops, the ``on_event`` callback
does the gripper stage (or asks the operator), and streaming resumes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from tspbot.errors import ParameterError, TspBotError
from tspbot.export._traj import check_limits, prepare, reorder_ur, track, uniform_dt

__all__ = ["connect", "stream_trajectory"]

_MISSING = (
    "live streaming needs the ur_rtde package: pip install 'tspbot[rtde]' (or pip install ur_rtde)"
)


def connect(host: str) -> Any:
    """An ``rtde_control.RTDEControlInterface`` connected to the robot at ``host``."""
    try:
        import rtde_control  # type: ignore[import-not-found]
    except ImportError:
        raise TspBotError(_MISSING) from None
    try:
        return rtde_control.RTDEControlInterface(host)
    except RuntimeError as exc:  # ur_rtde raises RuntimeError when the controller is unreachable
        raise TspBotError(f"cannot connect to the UR controller at {host}: {exc}") from None


def stream_trajectory(
    traj: Any,
    *,
    host: str | None = None,
    interface: Any = None,
    dt: float | None = None,
    lookahead_time: float = 0.1,
    gain: float = 300.0,
    move_speed: float = 0.5,
    move_accel: float = 0.8,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    check: bool = True,
) -> dict[str, Any]:
    """Stream one UR arm's trajectory with ``servoJ``.

    Parameters
    ----------
    traj : ArmTrajectory
        ``t`` s, ``q (T, 6)`` rad, gripper events.
    host : str, optional
        Controller address (used when no ``interface`` is given).
    interface : object, optional
        An ``RTDEControlInterface`` (or anything with its ``moveJ``, ``servoJ``, ``initPeriod``,
        ``waitPeriod``, ``servoStop``, ``stopScript`` methods).
    dt : float, optional
        Servo period, s; default the trajectory's step if uniform, else 0.008.
    lookahead_time, gain
        ``servoJ`` parameters (0.03–0.2 s, 100–2000).
    move_speed, move_accel
        ``moveJ`` to the start, rad/s, rad/s².
    on_event : callable, optional
        Called with each gripper event (dict with ``t``, ``action``, ...); required when there are events.
    check : bool
        Check joint limits and speeds before moving.

    Returns
    -------
    dict
        ``samples`` streamed, ``events`` handled, ``dt``.
    """
    if not 0.03 <= lookahead_time <= 0.2:
        raise ParameterError(f"lookahead_time must be in [0.03, 0.2] s, got {lookahead_time!r}")
    if not 100 <= gain <= 2000:
        raise ParameterError(f"gain must be in [100, 2000], got {gain!r}")
    tr = track(traj)
    if tr.q.shape[1] != 6:
        raise ParameterError(f"arm {tr.arm}: RTDE streaming needs a 6-joint UR trajectory")
    step = dt if dt is not None else (uniform_dt(tr.t) or 0.008)
    if not 0.002 <= step <= 0.2:
        raise ParameterError(f"servo period dt must be in [0.002, 0.2] s, got {step!r}")
    tr = reorder_ur(prepare(traj, step))
    if check:
        check_limits(tr)
    if tr.events and on_event is None:
        raise ParameterError(
            f"arm {tr.arm}: the trajectory has {len(tr.events)} gripper event(s); "
            "pass on_event to carry them out"
        )
    if interface is None:
        if host is None:
            raise ParameterError("give the controller host (or an RTDE interface)")
        interface = connect(host)
    ev_idx = [
        int(np.clip(np.searchsorted(tr.t, e["t"] - 1e-9), 0, len(tr.t) - 1)) for e in tr.events
    ]
    pending = sorted(zip(ev_idx, range(len(ev_idx))))
    k = 0
    handled = 0
    speed, accel = 0.5, 0.5  # ignored by servoJ in current controllers, required by the API
    try:
        interface.moveJ(tr.q[0].tolist(), move_speed, move_accel)
        for i, q in enumerate(tr.q):
            while k < len(pending) and pending[k][0] == i:
                interface.servoStop()
                assert on_event is not None
                on_event(tr.events[pending[k][1]])
                handled += 1
                k += 1
            t_start = interface.initPeriod()
            interface.servoJ(q.tolist(), speed, accel, step, lookahead_time, gain)
            interface.waitPeriod(t_start)
        while k < len(pending):  # events after the last sample
            interface.servoStop()
            assert on_event is not None
            on_event(tr.events[pending[k][1]])
            handled += 1
            k += 1
    finally:
        interface.servoStop()
        interface.stopScript()
    return {"samples": len(tr.q), "events": handled, "dt": float(step)}
