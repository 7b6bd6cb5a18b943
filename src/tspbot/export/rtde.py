"""Live streaming of UR arms' joint trajectories over RTDE (the optional ``ur_rtde`` extra).

The sequence is the one ``ur_rtde`` documents for servo control: ``moveJ`` to the first sample, then
for every sample ``initPeriod`` / ``servoJ`` / ``waitPeriod`` at the trajectory's step, and finally
``servoStop`` and ``stopScript``.

:func:`stream_trajectory` streams one arm (at a gripper event the servo stream stops, the
``on_event`` callback does the gripper stage, and streaming resumes). :func:`run_plan` streams a
written plan directory (``trajectories/<arm>.csv`` with their sidecars) to one or two arms in one
loop: one servo period per tick for every arm, the dual-arm sync points kept (an arm holds at a
sync point until the other arm has passed the sync points it waits for), progress and ETA reported,
pause and stop taking effect at the next tick where every arm stands still (so nothing stops in
the middle of a stroke). With ``dry_run`` the same loop drives :class:`SimController`, an
in-process stand-in that checks every target and records when it was sent, on a simulated clock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot.errors import InputError, ParameterError, TspBotError, ValidationError
from tspbot.export._traj import (
    Track,
    family,
    uniform_dt,
    ur_servo_stream,
)

__all__ = [
    "RunControl",
    "RunResult",
    "SimClock",
    "SimController",
    "connect",
    "run_plan",
    "stream_trajectory",
]

_MISSING = (
    'live streaming needs the ur_rtde package: pip install "tspbot[rtde]" (or pip install ur_rtde)'
)


def connect(host: str, frequency: float | None = None) -> Any:
    """An ``rtde_control.RTDEControlInterface`` connected to the robot at ``host``.

    ``frequency`` (Hz) sets its control period, which ``waitPeriod`` waits for: ur_rtde defaults to
    500 Hz on e-Series controllers, so a stream at another period must give ``1 / dt``.
    """
    try:
        import rtde_control  # type: ignore[import-not-found]
    except ImportError:
        raise TspBotError(_MISSING) from None
    try:
        if frequency is None:
            return rtde_control.RTDEControlInterface(host)
        return rtde_control.RTDEControlInterface(host, float(frequency))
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
        Servo period, s, in [0.002, 0.2]; default the trajectory's step if uniform and in that range,
        else 0.008 (the stream is that of URScript's ``servoj``: :func:`tspbot.export._traj.ur_servo_stream`;
        :class:`~tspbot.errors.InputError` for a trajectory that is not a 6-joint UR arm's).
    lookahead_time, gain
        ``servoJ`` parameters (0.03–0.2 s, 100–2000).
    move_speed, move_accel
        ``moveJ`` to the start, rad/s, rad/s².
    on_event : callable, optional
        Called with each gripper event (dict with ``t``, ``action``, ...); required when there are events.
    check : bool
        Check the stream's positions, speeds and accelerations against the plan's limits before
        moving (:class:`~tspbot.errors.ValidationError`).

    Returns
    -------
    dict
        ``samples`` streamed, ``events`` handled, ``dt``.
    """
    if not 0.03 <= lookahead_time <= 0.2:
        raise ParameterError(f"lookahead_time must be in [0.03, 0.2] s, got {lookahead_time!r}")
    if not 100 <= gain <= 2000:
        raise ParameterError(f"gain must be in [100, 2000], got {gain!r}")
    tr, step = ur_servo_stream(traj, dt, what="RTDE stream", check=check)
    if tr.events and on_event is None:
        raise ParameterError(
            f"arm {tr.arm}: the trajectory has {len(tr.events)} gripper event(s); "
            "pass on_event to carry them out"
        )
    if interface is None:
        if host is None:
            raise ParameterError("give the controller host (or an RTDE interface)")
        interface = connect(host, 1.0 / step)  # waitPeriod then waits one servo period
    ev_idx = [
        int(np.clip(np.searchsorted(tr.t, e["t"] - 1e-9), 0, len(tr.t) - 1)) for e in tr.events
    ]
    pending = sorted(zip(ev_idx, range(len(ev_idx)), strict=True))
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


# ------------------------------------------------------------------------------ simulated controller
class SimClock:
    """A clock for :class:`SimController`: simulated (``sleep`` returns at once, time jumps) or,
    with ``realtime``, the monotonic wall clock."""

    def __init__(self, realtime: bool = False) -> None:
        self.realtime = realtime
        self._t = 0.0
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0 if self.realtime else self._t

    def sleep_until(self, t: float) -> None:
        if self.realtime:
            d = t - self.now()
            if d > 0:
                time.sleep(d)
        else:
            self._t = max(self._t, t)


class SimController:
    """An in-process stand-in for ``rtde_control.RTDEControlInterface`` (nothing is sent).

    It keeps the commanded joint positions, refuses a ``servoJ`` target that jumps more than
    ``vmax * dt`` (with ``tol``) from the last one, as a real arm would fault on it, and records
    ``(clock time, q)`` of every ``servoJ`` in :attr:`sent`.
    """

    def __init__(self, q0: np.ndarray, vmax: np.ndarray | None, clock: SimClock,
                 tol: float = 0.05) -> None:
        self.q = np.asarray(q0, dtype=np.float64).copy()
        self.vmax = vmax
        self.clock = clock
        self.tol = tol
        self.dt = 0.008
        self.sent: list[tuple[float, np.ndarray]] = []
        self.moves: list[np.ndarray] = []
        self.stopped = False

    def moveJ(self, q: list[float], speed: float = 1.05, accel: float = 1.4) -> bool:
        self.moves.append(np.asarray(q, dtype=np.float64))
        self.q = self.moves[-1].copy()
        return True

    def initPeriod(self) -> float:
        return self.clock.now()

    def waitPeriod(self, t_start: float) -> None:
        self.clock.sleep_until(t_start + self.dt)

    def servoJ(self, q: list[float], speed: float, accel: float, dt: float,
               lookahead_time: float, gain: float) -> bool:
        qn = np.asarray(q, dtype=np.float64)
        self.dt = dt
        if self.vmax is not None:
            step = np.abs(qn - self.q)
            bad = step > self.vmax * dt * (1.0 + self.tol) + 1e-9
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise ValidationError(
                    f"simulated controller: joint {j} asked to move {step[j]:.4f} rad in one "
                    f"{dt * 1000:g} ms period (limit {self.vmax[j] * dt:.4f} rad)"
                )
        self.q = qn
        self.sent.append((self.clock.now(), qn))
        return True

    def servoStop(self, a: float = 10.0) -> bool:
        return True

    def stopScript(self) -> None:
        self.stopped = True

    def getActualQ(self) -> list[float]:
        return self.q.tolist()


# ------------------------------------------------------------------------------ running a plan
class RunControl:
    """Pause, resume and stop a running :func:`run_plan` from another thread (thread-safe).

    Pause and stop take effect at the next servo period in which every arm stands still.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pause = False
        self._stop = False

    def pause(self) -> None:
        with self._lock:
            self._pause = True

    def resume(self) -> None:
        with self._lock:
            self._pause = False

    def stop(self) -> None:
        with self._lock:
            self._stop = True

    @property
    def paused(self) -> bool:
        with self._lock:
            return self._pause

    @property
    def stopping(self) -> bool:
        with self._lock:
            return self._stop


@dataclass
class RunResult:
    """What :func:`run_plan` did.

    Attributes
    ----------
    state : str
        ``"done"`` or ``"stopped"``.
    dt : float
        Servo period, s.
    samples : dict of str to int
        Targets sent per arm.
    end_s : dict of str to float
        Per arm, when (s after the stream started, on the controller's clock) its last target
        was sent; equals the plan time of that sample unless the arm waited.
    waited_s : dict of str to float
        Per arm, time spent holding at sync points beyond the plan, s.
    paused_s : float
        Time spent paused, s.
    events : list of dict
        Gripper events and pauses passed, with ``arm``.
    sent : dict of str to list
        Dry run only: per arm ``(t, q)`` of every target, from the simulated controller.
    """

    state: str
    dt: float
    samples: dict[str, int]
    end_s: dict[str, float]
    waited_s: dict[str, float]
    paused_s: float
    events: list[dict[str, Any]] = field(default_factory=list)
    sent: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)


def _ur_stream(tr: Track) -> Track:
    """A plan directory's stream as it is streamed: on its own uniform grid (never resampled)."""
    step = uniform_dt(tr.t)
    if step is None:
        raise InputError(f"arm {tr.arm}: the trajectory CSV is not on a uniform grid; plan again "
                         "with the default dt")
    return ur_servo_stream(tr, step, what="RTDE stream")[0]


def run_plan(
    plan_dir: str | Path,
    hosts: dict[str, str] | None = None,
    *,
    dry_run: bool = False,
    realtime: bool = False,
    control: RunControl | None = None,
    on_progress: Callable[[dict[str, Any]], None] | None = None,
    on_event: Callable[[dict[str, Any]], None] | None = None,
    lookahead_time: float = 0.1,
    gain: float = 300.0,
    move_speed: float = 0.5,
    move_accel: float = 0.8,
    progress_every_s: float = 1.0,
    interfaces: dict[str, Any] | None = None,
    checkpoint: bool = True,
) -> RunResult:
    """Stream a plan directory to its UR arms over RTDE (``servoJ`` every period), or simulate it.

    Parameters
    ----------
    plan_dir : path
        The output of ``tspbot plan`` (its ``trajectories/<arm>.csv`` and sidecars are read).
    hosts : dict of str to str, optional
        Controller address per arm name. Every arm the plan's sync points name must be given.
        With ``dry_run`` they may be left out (all UR arms of the plan are simulated).
    dry_run : bool
        Drive a :class:`SimController` per arm instead: the same loop, checks and timing, nothing
        sent; ``realtime`` runs it at wall-clock speed, otherwise on a simulated clock.
    control : RunControl, optional
        Pause / resume / stop from another thread.
    on_progress : callable, optional
        Called about every ``progress_every_s`` of stream time with a dict: ``t`` (s streamed),
        ``total`` (s), ``eta`` (s left), ``state`` (``"running"``, ``"waiting"``, ``"paused"``).
    on_event : callable, optional
        Called (without stopping the stream) with each gripper event or pause the arms pass.
    lookahead_time, gain
        ``servoJ`` parameters (0.03–0.2 s, 100–2000).
    move_speed, move_accel
        ``moveJ`` to the first samples before streaming, rad/s, rad/s².
    interfaces : dict, optional
        Objects with the ``RTDEControlInterface`` methods per arm (instead of connecting).
    checkpoint : bool
        When the run ends (done, stopped, or interrupted by an error or a second Ctrl-C), write
        ``run-checkpoint.json`` into ``plan_dir``: how far on the plan's clock each arm got
        (:mod:`tspbot.export.checkpoint`), for ``tspbot plan ART --from PLAN/run-checkpoint.json``.

    Returns
    -------
    RunResult

    Raises
    ------
    TspBotError
        ``ur_rtde`` missing (with how to install it), a controller out of reach, an arm unknown, an
        interlocked peer not given, or (:class:`ValidationError`) a stream beyond the plan's limits.
    """
    if not 0.03 <= lookahead_time <= 0.2:
        raise ParameterError(f"lookahead_time must be in [0.03, 0.2] s, got {lookahead_time!r}")
    if not 100 <= gain <= 2000:
        raise ParameterError(f"gain must be in [100, 2000], got {gain!r}")
    from tspbot.export.trajectories import read_plan_dir

    plan = read_plan_dir(plan_dir)
    hosts = dict(hosts or {})
    if not hosts and (dry_run or interfaces):
        chosen = [a for a, tr in plan.items() if family(tr.model_name) == "ur"]
        if interfaces:
            chosen = list(interfaces)
    else:
        chosen = list(hosts)
    if not chosen:
        raise ParameterError("give the arms to drive: --arm NAME=HOST (plan arms: "
                             f"{', '.join(plan)})")
    for a in chosen:
        if a not in plan:
            raise ParameterError(f"the plan has no arm {a!r}; its arms: {', '.join(plan)}")
    for a in chosen:
        for sp in plan[a].syncs:
            if sp["other"] not in chosen:
                raise ParameterError(
                    f"arm {a} has interlocks with arm {sp['other']}: drive both "
                    f"(--arm {sp['other']}=HOST), or the interlock would wait forever"
                )
    trs = {a: _ur_stream(plan[a]) for a in chosen}
    dts = {a: uniform_dt(tr.t) for a, tr in trs.items()}
    dt = float(next(iter(dts.values())))
    if any(abs(d - dt) > 1e-9 for d in dts.values()):
        raise InputError(f"the arms' trajectories have different sample periods {dts}")
    t0 = min(float(tr.t[0]) for tr in trs.values())
    t_end = max(float(tr.t[-1]) for tr in trs.values())
    clock = SimClock(realtime=realtime)
    if interfaces is None:
        if dry_run:
            interfaces = {a: SimController(tr.q[0], tr.vmax, clock) for a, tr in trs.items()}
        else:
            interfaces = {a: connect(hosts[a], 1.0 / dt) for a in chosen}
    ifaces = [interfaces[a] for a in chosen]
    control = control or RunControl()
    # per arm: next sample index; sync points by sample index; events by sample index
    n = {a: len(tr.t) for a, tr in trs.items()}
    idx = dict.fromkeys(chosen, 0)
    passed = dict.fromkeys(chosen, 0)
    syncs_at: dict[str, dict[int, list[dict[str, Any]]]] = {}
    events_at: dict[str, dict[int, list[dict[str, Any]]]] = {}
    for a, tr in trs.items():
        for sp in tr.syncs:
            k = int(np.clip(np.searchsorted(tr.t, sp["t"] + 1e-9, side="right") - 1, 0, n[a] - 1))
            syncs_at.setdefault(a, {}).setdefault(k, []).append(sp)
        for e in tr.events:
            k = int(np.clip(np.searchsorted(tr.t, e["t"] - 1e-9), 0, n[a] - 1))
            events_at.setdefault(a, {}).setdefault(k, []).append(e)
    # an arm whose first sample lies after t0 holds its first pose until then
    start_tick = {a: round((float(tr.t[0]) - t0) / dt) for a, tr in trs.items()}
    samples = dict.fromkeys(chosen, 0)
    end_s = dict.fromkeys(chosen, 0.0)
    waited = dict.fromkeys(chosen, 0.0)
    events: list[dict[str, Any]] = []
    paused_ticks = 0
    state = "done"
    speed, accel = 0.5, 0.5  # ignored by servoJ in current controllers, required by the API
    held = dict.fromkeys(chosen, False)  # the arm sent the same target as the tick before
    unsaved: OSError | None = None
    try:
        for a, iface in zip(chosen, ifaces, strict=True):
            iface.moveJ(trs[a].q[0].tolist(), move_speed, move_accel)
        tick = 0
        next_report = 0.0
        wall0 = clock.now() if dry_run else time.monotonic()
        while any(idx[a] < n[a] for a in chosen):
            all_still = all(held[a] or idx[a] >= n[a] for a in chosen)
            if all_still and control.stopping:
                state = "stopped"
                break
            pausing = all_still and control.paused
            t_start = ifaces[0].initPeriod()
            # sync points at the current samples: pass those whose wait is met (in rounds, so
            # two arms at sync points in the same period pass in either order)
            blocked = dict.fromkeys(chosen, False)
            changed = True
            while changed:
                changed = False
                for a in chosen:
                    pend = syncs_at.get(a, {}).get(idx[a] - 1, [])
                    todo = [sp for sp in pend if sp["index"] > passed[a]]
                    if todo and passed[todo[0]["other"]] >= todo[0]["wait_for"]:
                        passed[a] = todo[0]["index"]
                        changed = True
            for a in chosen:
                pend = syncs_at.get(a, {}).get(idx[a] - 1, [])
                blocked[a] = any(sp["index"] > passed[a] for sp in pend)
            for a, iface in zip(chosen, ifaces, strict=True):
                tr = trs[a]
                if idx[a] >= n[a]:  # done: keep commanding the last pose until every arm is
                    k = n[a] - 1
                    held[a] = True
                elif tick < start_tick[a] or pausing or blocked[a]:
                    k = max(idx[a] - 1, 0)
                    if blocked[a] and not pausing:
                        waited[a] += dt
                    held[a] = True
                else:
                    k = idx[a]
                    for e in events_at.get(a, {}).get(k, []):
                        ev = dict(e, arm=a)
                        events.append(ev)
                        if on_event is not None:
                            on_event(ev)
                    held[a] = k > 0 and bool(np.all(tr.q[k] == tr.q[k - 1]))
                    idx[a] += 1
                    samples[a] += 1
                    end_s[a] = tick * dt
                iface.servoJ(tr.q[k].tolist(), speed, accel, dt, lookahead_time, gain)
            if pausing:
                paused_ticks += 1
            ifaces[0].waitPeriod(t_start)
            tick += 1
            if on_progress is not None and tick * dt >= next_report:
                next_report += progress_every_s
                done = min(tick * dt, t_end - t0)
                now = (clock.now() if dry_run else time.monotonic()) - wall0
                rate = now / (tick * dt) if (realtime or not dry_run) and tick else 1.0
                on_progress({
                    "t": done, "total": t_end - t0, "eta": max(t_end - t0 - done, 0.0) * rate,
                    "state": "paused" if pausing else ("waiting" if any(blocked.values())
                                                       else "running"),
                })
    except BaseException:
        state = "interrupted"
        raise
    finally:
        for iface in ifaces:
            iface.servoStop()
            iface.stopScript()
        if checkpoint:
            # the last target each arm was sent; after an interruption the arm may lag its target by
            # up to the servo look-ahead, so the resumed plan starts that much earlier (overlap, no gap)
            lag = lookahead_time if state == "interrupted" else 0.0
            reached = {a: float(trs[a].t[idx[a] - 1]) - lag if idx[a] > 0 else float(trs[a].t[0]) - 1.0
                       for a in chosen}
            from tspbot.export.checkpoint import write_checkpoint

            try:
                write_checkpoint(plan_dir, reached, state=state, dry_run=dry_run)
            except OSError as exc:
                unsaved = exc
    if unsaved is not None:
        raise TspBotError(f"the run ended ({state}) but its checkpoint could not be written into "
                          f"{plan_dir}: {unsaved.strerror or unsaved}") from None
    if on_progress is not None:
        on_progress({"t": tick * dt if state == "stopped" else t_end - t0, "total": t_end - t0,
                     "eta": 0.0, "state": state})
    return RunResult(
        state, dt, samples, end_s, waited, paused_ticks * dt, events,
        {a: list(getattr(interfaces[a], "sent", [])) for a in chosen} if dry_run else {},
    )
