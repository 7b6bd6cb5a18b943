"""URScript programs for UR e-Series arms (UR5e), split into parts the controller accepts.

Each part is one definition ``def tspbot_<arm>_pNNN(): ... end`` (load it as a program, or send it
to the controller's secondary interface, port 30002), which first moves to its first sample with
``movej``, then streams the joint trajectory with ``servoj`` (through two small helpers, one target
per period and a run of equal targets held) at a fixed step ``dt`` (the trajectory is resampled onto
that grid), split into sub-functions of ``chunk`` commands so that no function body grows huge.
A part holds at most :data:`MAX_COMMANDS` servo commands and ends where the arm stands still; the
next part starts at that pose and first checks that the arm is there. ``write_urscript`` writes
``RUN.txt`` with the order. A motion longer than one part without a rest cannot be split without
stopping on the canvas: such a plan is streamed over RTDE instead (``tspbot run``,
:mod:`tspbot.export.rtde`). The stream, rounded as the program writes it, is checked against the
plan's joint, speed and acceleration limits first. Gripper events (the Robotiq 3F pen-change stages)
are inserted at their time, as a blocking ``popup`` for the operator, a line sent over a socket to a
gripper bridge, or a comment only. Names in comments and strings go through
:func:`tspbot.names.comment_text` / :func:`tspbot.names.script_string`.

Dual-arm plans synchronise on events, not on time: at each sync point of its trajectory an arm
stops, waits until the other arm has passed a given number of its own sync points, then counts this
one as passed. The count goes from controller to controller over digital I/O wired between them
(this arm's DO0..DO7 to the other's DI0..DI7), mod 256 in Gray code so that a reader never sees a
half-changed number; every part shows its count again when it starts. ``write_urscript`` also
writes ``interlocks.txt`` with the table and wiring.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil, names
from tspbot.errors import InputError, ParameterError
from tspbot.export._numfmt import compact
from tspbot.export._traj import (
    Track,
    plan_arms,
    track,
    ur_servo_stream,
)

__all__ = [
    "MAX_COMMANDS",
    "count_reached",
    "gray",
    "gray_decode",
    "program_name",
    "trajectory_to_urscript",
    "urscript_parts",
    "write_urscript",
]

GRIPPER_MODES = ("popup", "socket", "comment")
INTERLOCK_MODES = ("io", "none")


def gray(n: int) -> int:
    """The 8-bit Gray code of ``n mod 256``: what ``tspbot_signal(n)`` puts on DO0..DO7 (bit b: DOb).

    Consecutive counts differ in one bit, so while the outputs change one at a time a reader sees
    the old count or the new one, never a third.
    """
    m = int(n) % 256
    return m ^ (m >> 1)


def gray_decode(g: int) -> int:
    """The count 0..255 whose 8-bit Gray code is ``g`` (what ``tspbot_count()`` reads on DI0..DI7)."""
    g, c = int(g) & 0xFF, 0
    while g:
        c ^= g
        g >>= 1
    return c


def count_reached(c: int, k: int) -> bool:
    """Whether a count ``c`` read mod 256 is at or past ``k``, given that leads stay below 128.

    This is ``tspbot_wait_for(k)``'s test: it goes on when ``(c - k) mod 256 < 128``.
    """
    return (int(c) - int(k)) % 256 < 128


def program_name(arm: str) -> str:
    """URScript function name of an arm's program: ``tspbot_<arm>`` with only [A-Za-z0-9_]."""
    return "tspbot_" + (re.sub(r"[^A-Za-z0-9_]", "_", arm) or "arm")


def _list(q: np.ndarray, decimals: int = 6) -> str:
    return compact("[" + ", ".join(f"{v:.{decimals}f}" for v in q) + "]")


def _rows(q: np.ndarray, decimals: int) -> list[str]:
    """``"[q1, ..., q6]"`` per row (rad), compact; formatted in one go (files hold ~10^5 rows)."""
    if len(q) == 0:
        return []
    f = "[" + ", ".join([f"%.{decimals}f"] * q.shape[1]) + "]"
    qq = np.round(q, decimals) + 0.0
    return compact("\n".join([f] * len(qq)) % tuple(qq.ravel())).split("\n")


def _clean(s: Any, n: int) -> str:
    """A name or message safe in a comment and inside a string literal, at most ``n`` characters."""
    return names.comment_text(" ".join(str(s).split()))[:n]


def _event_lines(ev: dict[str, Any], mode: str, indent: str) -> list[str]:
    action = _clean(ev["action"], 40)
    manual = ev.get("source") == "events"  # a pause or base move of the plan, not a gripper command
    detail = ", ".join(
        x
        for x in (
            f"pen {_clean(ev['pen'], 40)}" if ev.get("pen") is not None else "",
            f"stage {_clean(ev['stage'], 40)}" if ev.get("stage") else "",
        )
        if x
    )
    message = _clean(ev.get("message", ""), 120)
    if manual:
        text = f"{action}: {message}" if message else action
    else:
        text = f"Gripper {action}" + (f" ({detail})" if detail else "")
    lines = [f"{indent}# {'event' if manual else 'gripper'} at t = {ev['t']:.3f} s: {text}"]
    if mode == "comment":
        return lines
    if manual or mode == "popup":  # the operator does it, then continues
        lines.append(f"{indent}popup({names.script_string(text + ', then Continue.')}, "
                     'title="tspbot", blocking=True)')
    else:
        lines.append(f"{indent}tspbot_gripper({names.script_string(action)})")
    return lines


#: Default most ``servoj`` commands in one program part (a hold of equal targets counts once).
#: UR users report programs of more than about 2,500 targets failing to run when streamed to the
#: controller (visose/Robots issue 55: a UR5 "only works if I have less than ~2500 targets"; below
#: 1,000 in ros-industrial/universal_robot issue 411), and an 18 MB, 200,000-line script crashing
#: it (zhangty019/S3_DeformFDM issue 19); the controller compiles a whole program before it runs.
MAX_COMMANDS = 2500


def _stream(traj: Any, dt: float | None, decimals: int, check: bool,
            interlock: str) -> tuple[Track, float]:
    """The servo stream of one arm: resampled, in controller joint order, rounded, checked."""
    if not isinstance(decimals, int) or not 3 <= decimals <= 9:
        raise ParameterError(f"decimals must be an integer in 3..9, got {decimals!r}")
    if interlock not in INTERLOCK_MODES:
        raise ParameterError(
            f"interlock must be one of {', '.join(INTERLOCK_MODES)}, got {interlock!r}"
        )
    tr = track(traj)
    if tr.syncs and interlock == "none":
        raise ParameterError(
            f"arm {tr.arm}: the trajectory has {len(tr.syncs)} sync points (a dual-arm plan with "
            'interlocks): it needs interlock="io"; interlock="none" would drop them'
        )
    _check_syncs(tr)
    # the trajectory itself, so that its resampled stream is shared (tspbot.export._traj.shared_streams)
    return ur_servo_stream(traj, dt, what="servoj stream", decimals=decimals, check=check)


def _split(tr: Track, max_commands: int | None) -> list[tuple[int, int]]:
    """Sample ranges ``[a, b]`` (inclusive; part j + 1 starts at part j's last sample) of the
    program parts: each ends where the target stands still, or where the plan stops between two
    samples (a local minimum of speed within one period's deceleration of zero), with at most
    ``max_commands`` commands (a run of equal targets counts once).

    Raises
    ------
    ParameterError
        Where a motion without a rest is longer than one part may be.
    """
    n = len(tr.q)
    if max_commands is None or n <= 1:
        return [(0, n - 1)]
    same = np.zeros(n, bool)  # the same target as before (q is rounded as the program writes it)
    same[1:] = np.all(tr.q[1:] == tr.q[:-1], axis=1)
    rest = same | np.concatenate([same[1:], [True]])
    if tr.qd is not None and tr.amax is not None and len(tr.t) > 1:
        # a stop between two motions (the plan's rest-to-rest moves) that falls between two servo
        # samples: the sample nearest it moves at most one period's worth of deceleration
        step = float(np.median(np.diff(tr.t)))
        v_rest = np.asarray(tr.amax) * float(tr.accel_scale) * step
        slow = np.all(np.abs(tr.qd) <= v_rest, axis=1)
        speed = np.abs(tr.qd).max(axis=1)
        local_min = np.r_[True, speed[1:] <= speed[:-1]] & np.r_[speed[:-1] <= speed[1:], True]
        rest |= slow & local_min
    cum = np.cumsum(~same)  # commands up to sample i
    out = []
    a = 0
    while a < n - 1:
        over = np.flatnonzero(cum > cum[a] + max_commands - 1)
        if not len(over):
            out.append((a, n - 1))
            break
        lim = int(over[0]) - 1
        cand = np.flatnonzero(rest[a + 1 : lim + 1])
        if not len(cand):
            nxt = np.flatnonzero(rest[lim + 1 :])
            b = lim + 1 + int(nxt[0]) if len(nxt) else n - 1
            raise ParameterError(
                f"arm {tr.arm}: a motion of {tr.t[b] - tr.t[a]:.1f} s without rest "
                f"({int(cum[b] - cum[a])} servoj targets from t = {tr.t[a]:.3f} s) is longer than "
                f"one program part may be (max_commands = {max_commands}); stream the plan with "
                "`tspbot run` (RTDE) instead, or plan it again with strokes cut into runs that end "
                "at rest (`tspbot plan --max-run 300mm`)"
            )
        b = a + 1 + int(cand[-1])
        out.append((a, b))
        a = b
    return out or [(0, n - 1)]


def _slice(tr: Track, a: int, b: int, t_lo: float, t_hi: float) -> Track:
    """Samples ``a..b`` of a track with the segments, events and sync points in ``(t_lo, t_hi]``."""
    eps = 1e-9
    segs = []
    for sg in tr.segments:
        i0, i1 = max(sg["i0"], a), min(sg["i1"], b + 1)
        if i0 < i1:
            segs.append(sg | {"i0": i0 - a, "i1": i1 - a})
    return Track(
        tr.arm, tr.model_name, tr.joint_names, tr.t[a : b + 1], tr.q[a : b + 1],
        tr.pen[a : b + 1], tr.lower, tr.upper, tr.vmax,
        None if tr.qd is None else tr.qd[a : b + 1], segs,
        [e for e in tr.events if (t_lo < e["t"] + eps and e["t"] <= t_hi + eps)
         or (t_lo == -np.inf and e["t"] <= t_hi + eps)],
        [sp for sp in tr.syncs if t_lo + eps < sp["t"] <= t_hi + eps
         or (t_lo == -np.inf and sp["t"] <= t_hi + eps)],
        tr.amax, tr.speed_scale, tr.accel_scale,
    )


def urscript_parts(
    traj: Any,
    *,
    dt: float | None = None,
    lookahead_time: float = 0.1,
    gain: float = 300.0,
    chunk: int = 250,
    gripper: str = "popup",
    gripper_host: str = "127.0.0.1",
    gripper_port: int = 63352,
    move_speed: float = 0.5,
    move_accel: float = 0.8,
    decimals: int = 7,
    check: bool = True,
    interlock: str = "io",
    max_commands: int | None = MAX_COMMANDS,
) -> list[str]:
    """The URScript programs of one UR arm's joint trajectory, in the order to run them.

    Parameters
    ----------
    traj : ArmTrajectory
        ``t (T,)`` s, ``q (T, 6)`` rad (UR joint names are put in controller order), ``pen``,
        ``segments``, gripper events, sync points.
    dt : float, optional
        ``servoj`` period, s (0.002–0.2); default the trajectory's own step if uniform, else 0.008.
    lookahead_time : float
        ``servoj`` look-ahead, s, in [0.03, 0.2].
    gain : float
        ``servoj`` proportional gain in [100, 2000].
    chunk : int
        Commands per sub-function (a run of equal targets, sent as one ``tspbot_hold``, counts once).
    gripper : {"popup", "socket", "comment"}
        How gripper events appear in the program.
    gripper_host, gripper_port
        The gripper bridge for ``gripper="socket"`` (sent one line per event, waits for a reply line).
    move_speed, move_accel : float
        ``movej`` to the first sample, rad/s and rad/s².
    decimals : int
        Digits of the joint values (rad). The rounded stream is what is checked: rounding to
        ``10**-d`` rad adds up to ``2 * 10**-d / dt**2`` rad/s² to its accelerations (0.3 rad/s² for
        5 decimals at 8 ms, 0.003 for the default 7).
    check : bool
        Check positions, speeds and accelerations of the rounded stream against the plan's
        limits (raises :class:`~tspbot.errors.ValidationError`).
    interlock : {"io", "none"}
        How the trajectory's sync points (``traj.syncs``, dual-arm interlocks) are kept: ``"io"``
        over digital I/O wired between the two controllers (see the module docstring); ``"none"``
        for trajectories without sync points only (a :class:`~tspbot.errors.ParameterError`
        otherwise, since dropping interlocks would let the arms collide). The streamed samples of
        a ``"wait"`` segment that ends at a sync point with something to wait for are left out but
        for a short settle of ``lookahead_time``: the arm waits for the event instead of the time.
    max_commands : int or None
        Most servo commands per program (:data:`MAX_COMMANDS`); parts end where the arm stands
        still, so that stopping between two programs stops nothing in motion. None: one program.

    Returns
    -------
    list of str
        The programs. Part j + 1 starts at the pose where part j ended: it first checks that the
        arm is there (and stops with a message if not), and at its start it shows again the sync
        count the earlier parts have reached.
    """
    if gripper not in GRIPPER_MODES:
        raise ParameterError(f"gripper must be one of {', '.join(GRIPPER_MODES)}, got {gripper!r}")
    if not 0.03 <= lookahead_time <= 0.2:
        raise ParameterError(f"lookahead_time must be in [0.03, 0.2] s, got {lookahead_time!r}")
    if not 100 <= gain <= 2000:
        raise ParameterError(f"gain must be in [100, 2000], got {gain!r}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ParameterError(f"chunk must be a positive integer, got {chunk!r}")
    if max_commands is not None and (not isinstance(max_commands, int) or max_commands < 10):
        raise ParameterError(f"max_commands must be an integer >= 10 or None, got {max_commands!r}")
    tr, step = _stream(traj, dt, decimals, check, interlock)
    spans = _split(tr, max_commands)
    out = []
    passed = 0
    for j, (a, b) in enumerate(spans):
        t_lo = -np.inf if j == 0 else float(tr.t[a])
        sub = _slice(tr, a, b, t_lo, float(tr.t[b]) if j + 1 < len(spans) else np.inf)
        out.append(_program(sub, step, lookahead_time, gain, chunk, gripper, gripper_host,
                            gripper_port, move_speed, move_accel, decimals,
                            part=(j + 1, len(spans)) if len(spans) > 1 else None,
                            start_count=passed, any_syncs=bool(tr.syncs),
                            peer=tr.syncs[0]["other"] if tr.syncs else ""))
        passed += len(sub.syncs)
    return out


def trajectory_to_urscript(traj: Any, **options: Any) -> str:
    """The URScript program of one UR arm's joint trajectory as one program (no split).

    Options are those of :func:`urscript_parts` (``max_commands`` not among them); see
    :func:`write_urscript` for programs split under the size the controller accepts.
    """
    if "max_commands" in options:
        raise ParameterError("trajectory_to_urscript writes one program; use urscript_parts")
    return urscript_parts(traj, max_commands=None, **options)[0]


def _check_syncs(tr: Track) -> None:
    """Raise :class:`InputError` unless the sync points count 1, 2, ... in time order, one peer."""
    if not tr.syncs:
        return
    others = sorted({sp["other"] for sp in tr.syncs})
    if len(others) != 1 or not others[0] or others[0] == tr.arm:
        raise InputError(
            f"arm {tr.arm}: its sync points name the other arms {others}; the digital I/O "
            "interlock links this arm with exactly one other arm"
        )
    for j, sp in enumerate(tr.syncs, 1):
        if sp["index"] != j:
            raise InputError(
                f"arm {tr.arm}: sync points must count 1, 2, 3, ... in time order; number {j} "
                f"has index {sp['index']}"
            )
        if sp["wait_for"] < 0 or not np.isfinite(sp["t"]):
            raise InputError(f"arm {tr.arm}: sync point {j} has wait_for < 0 or no finite time")
        if j > 1 and sp["t"] < tr.syncs[j - 2]["t"]:
            raise InputError(f"arm {tr.arm}: sync point {j} comes before sync point {j - 1}")


def _sync_samples(
    tr: Track, rows: list[str], dt: float, la: float
) -> tuple[np.ndarray, dict[int, list[dict[str, Any]]]]:
    """Which samples to stream, and after which sample each sync point goes.

    A sync point goes after the last sample at or before its time: the arm is at rest there and
    has started nothing of what must wait. The rest samples of a ``"wait"`` segment ending at a sync
    point that waits are not streamed (the event replaces the nominal wait), except the last
    ``ceil(lookahead_time / dt)``: ``servoj`` lags its targets by about the look-ahead, and the arm
    should have settled on the rest pose before the stream stops.
    """
    n = len(tr.t)
    keep = np.ones(n, bool)
    after: dict[int, list[dict[str, Any]]] = {}
    eps = 1e-6 * dt + 1e-9
    settle = max(1, int(np.ceil(la / dt - 1e-9)))
    prev = -1
    for sp in tr.syncs:
        k = int(np.clip(np.searchsorted(tr.t, sp["t"] + eps, side="right") - 1, 0, n - 1))
        after.setdefault(k, []).append(sp)
        if sp["wait_for"] > 0:
            for s in tr.segments:
                if not (
                    s["kind"] == "wait"
                    and s["t0"] <= sp["t"] + eps
                    and abs(s["t1"] - sp["t"]) <= dt + eps
                ):
                    continue
                lo, p = max(s["i0"], prev + 1), k
                while p > lo and rows[p - 1] == rows[k]:  # only samples at the rest pose itself
                    p -= 1
                stop = k - settle + 1
                if stop > p:
                    keep[p:stop] = False
        prev = k
    return keep, after


def _sync_lines(sp: dict[str, Any], indent: str) -> list[str]:
    reason = _clean(sp["reason"], 80)
    lines = [
        f"{indent}# sync {sp['index']}: wait for {_clean(sp['other'], 40)} >= {sp['wait_for']}"
        + (f" ({reason})" if reason else "")
    ]
    if sp["wait_for"] > 0:
        lines.append(f"{indent}tspbot_wait_for({sp['wait_for']})")
    lines.append(f"{indent}tspbot_signal({sp['index']})")
    return lines


def _interlock_head(tr: Track, name: str, peer: str) -> list[str]:
    """Header comments and helper functions of a program with sync points."""
    other = _clean(peer, 40)
    return [
        f"  # interlock: {len(tr.syncs)} sync points with arm {other}, over digital I/O",
        "  #   (events, no timing between the arms): this arm's DO0-7 -> the other's DI0-7,",
        "  #   the other's DO0-7 -> this arm's DI0-7, 0 V joined. DO0-7 carry the count of",
        "  #   sync points this arm has passed, mod 256 in Gray code (one bit changes per",
        "  #   count). Assumes the planner keeps either arm's lead below 128 sync points.",
        "  # operator: before starting, reset DO0-7 of both controllers to off (each program",
        "  #   also does it when it starts), then start both programs.",
        "  def tspbot_bit(n, d):",
        "    # the bit of value d (a power of 2) of n >= 0; with floor, int and float division",
        "    # give the same",
        "    return floor(n / d) - 2 * floor(n / (2 * d))",
        "  end",
        "  def tspbot_signal(n):",
        "    # the passed count n mod 256 in Gray code on DO0-7: from one count to the next",
        "    # one bit changes, so the other controller never reads a half-written count",
        "    m = n - 256 * floor(n / 256)",
        "    d = 1",
        "    i = 0",
        "    while i < 8:",
        "      set_standard_digital_out(i, tspbot_bit(m, d) != tspbot_bit(m, 2 * d))",
        "      d = 2 * d",
        "      i = i + 1",
        "    end",
        "    sync()",
        "  end",
        "  def tspbot_count():",
        "    # the other arm's passed count mod 256, Gray-decoded from DI7 down to DI0",
        "    c = 0",
        "    b = False",
        "    d = 128",
        "    i = 7",
        "    while i >= 0:",
        "      b = b != get_standard_digital_in(i)",
        "      if b:",
        "        c = c + d",
        "      end",
        "      d = floor(d / 2)",
        "      i = i - 1",
        "    end",
        "    return c",
        "  end",
        "  def tspbot_wait_for(k):",
        "    # go on once the other's count is at or past k mod 256 (leads stay below 128),",
        "    # as read in two control cycles in a row",
        "    m = k - 256 * floor(k / 256)",
        "    ok = 0",
        "    waited = False",
        "    while ok < 2:",
        "      d = tspbot_count() - m",
        "      if d < 0:",
        "        d = d + 256",
        "      end",
        "      if d < 128:",
        "        ok = ok + 1",
        "      else:",
        "        ok = 0",
        "        if not waited:",
        f'          textmsg("tspbot: {name} waits for {other} to pass sync ", k)',
        "          waited = True",
        "        end",
        "      end",
        "      sync()",
        "    end",
        "    if waited:",
        f'      textmsg("tspbot: {name} goes on, {other} passed sync ", k)',
        "    end",
        "  end",
    ]


def _program(
    tr: Track,
    dt: float,
    la: float,
    gain: float,
    chunk: int,
    mode: str,
    host: str,
    port: int,
    v: float,
    a: float,
    decimals: int,
    *,
    part: tuple[int, int] | None = None,
    start_count: int = 0,
    any_syncs: bool = False,
    peer: str = "",
) -> str:
    name = program_name(tr.arm) + (f"_p{part[0]:03d}" if part else "")
    n = len(tr.t)
    head = [
        f"def {name}():",
        (
            f"  # tspbot: arm {_clean(tr.arm, 64)}, model {_clean(tr.model_name or 'ur', 40)}, "
            f"{n} samples every {dt:g} s (t = {tr.t[0]:.3f} to {tr.t[-1]:.3f} s)"
        ),
        f"  # joints (rad): {', '.join(tr.joint_names)}",
        '  textmsg("tspbot: start ' + name + '")',
    ]
    if mode == "socket" and any(e.get("source") != "events" for e in tr.events):
        head += [
            "  def tspbot_gripper(cmd):",
            f'    if not socket_open("{host}", {int(port)}, "tspbot_gripper"):',
            '      popup("tspbot: cannot reach the gripper bridge", error=True, blocking=True)',
            "      halt",
            "    end",
            '    socket_send_line(cmd, "tspbot_gripper")',
            '    reply = socket_read_line("tspbot_gripper", timeout=30.0)',
            '    socket_close("tspbot_gripper")',
            "  end",
        ]
    # where to insert events and segment comments
    ev_at: dict[int, list[dict[str, Any]]] = {}
    for ev in tr.events:
        i = int(np.clip(np.searchsorted(tr.t, ev["t"] - 1e-9), 0, n - 1))
        ev_at.setdefault(i, []).append(ev)
    seg_at: dict[int, list[dict[str, Any]]] = {}
    for s in tr.segments:
        seg_at.setdefault(int(s["i0"]), []).append(s)
    servo = f"servoj(q, t={dt:g}, lookahead_time={la:g}, gain={gain:g})"
    head += [
        "  def tspbot_s(q):",
        f"    {servo}",
        "  end",
        "  def tspbot_hold(q, n):",  # n periods at one target: the arm waits (gripper, dwell)
        "    i = 0",
        "    while i < n:",
        f"      {servo}",
        "      i = i + 1",
        "    end",
        "  end",
    ]
    rows = _rows(tr.q, decimals)
    keep, sync_after = np.ones(n, bool), {}
    if any_syncs or tr.syncs:
        head += _interlock_head(tr, name, peer or tr.syncs[0]["other"])
    if tr.syncs:
        keep, sync_after = _sync_samples(tr, rows, dt, la)
    # the lines that go before sample i (i = n: after the last); a sample left out passes its
    # lines on to the next sample streamed
    pre: dict[int, list[str]] = {}
    for k, sps in sync_after.items():
        for sp in sps:
            pre.setdefault(k + 1, []).extend(_sync_lines(sp, "    "))
    for i in range(n):
        for s in seg_at.get(i, []):
            pen = f" pen {s['pen']}" if "pen" in s else ""
            pre.setdefault(i, []).append(f"    # {s['kind']}{pen} from t = {s['t0']:.3f} s")
        for ev in ev_at.get(i, []):
            pre.setdefault(i, []).extend(_event_lines(ev, mode, "    "))
    kept = np.flatnonzero(keep).tolist()
    marked = np.zeros(n + 2, np.int64)
    marked[[m + 1 for m in pre]] = 1
    marked = np.cumsum(marked)  # marked[m + 1]: lines before some sample <= m
    body: list[str] = []
    calls: list[str] = []
    lines: list[str] = []

    def flush() -> None:
        if lines:
            fn = f"{name}_part{len(calls):05d}"
            calls.append(f"  {fn}()")
            body.extend([f"  def {fn}():", *lines, "  end"])
            lines.clear()

    pos = 0
    prev = -1  # the last sample streamed
    n_cmd = 0
    while pos < len(kept):
        i = kept[pos]
        for m in range(prev + 1, i + 1):
            lines.extend(pre.get(m, ()))
        q = pos + 1
        # a run of equal targets, up to the next sample with lines before it (a sync, an event)
        while (
            q < len(kept)
            and rows[kept[q]] == rows[i]
            and marked[kept[q] + 1] == marked[kept[q - 1] + 1]
        ):
            q += 1
        run = [kept[r] for r in range(pos, q)]
        if len(run) >= 3:
            lines.append(f"    tspbot_hold({rows[i]}, {len(run)})")
        else:
            lines.extend(f"    tspbot_s({rows[r]})" for r in run)
        n_cmd += 1 if len(run) >= 3 else len(run)
        prev, pos = run[-1], q
        if n_cmd >= chunk:
            flush()
            n_cmd = 0
    for m in range(prev + 1, n + 1):
        lines.extend(pre.get(m, ()))
    flush()
    tail = [
        f"  movej({_list(tr.q[0], decimals)}, a={a:g}, v={v:g})",
        *calls,
        "  stopj(2.0)",
        '  textmsg("tspbot: done ' + name + '")',
        "end",
        "",
    ]
    if any_syncs or tr.syncs:
        tail.insert(0, f"  tspbot_signal({start_count})  # the count passed before this "
                    + ("part" if part and part[0] > 1 else "first motion"))
    if part and part[0] > 1:
        # the previous part ended at rest on this part's first sample; anywhere else the stream
        # would start with a jump, so refuse rather than movej across the canvas
        tail[:0] = [
            f"  tspbot_start = {_list(tr.q[0], decimals)}",
            "  tspbot_now = get_actual_joint_positions()",
            "  i = 0",
            "  while i < 6:",
            "    if norm(tspbot_now[i] - tspbot_start[i]) > 0.01:",
            (f"      popup(\"tspbot: {name} starts where part {part[0] - 1} of {part[1]} ended; "
             "run the parts in order\", error=True, blocking=True)"),
            "      halt",
            "    end",
            "    i = i + 1",
            "  end",
        ]
    if part:
        head.insert(1, f"  # part {part[0]} of {part[1]}: run after part {part[0] - 1}"
                    if part[0] > 1 else f"  # part 1 of {part[1]}: run the parts in order")
    return "\n".join(head + body + tail)


def _check_interlocks(syncs: dict[str, list[dict[str, Any]]], arms: list[str]) -> None:
    """Raise :class:`InputError` unless the arms' sync points fit together.

    Each arm's peer must be an arm of the plan that names it back; the waits must not deadlock
    (played out as events, in any timing); and while an arm waits for ``k`` the other's count must
    lie within ``[k - 128, k + 127]``, the range that the 8-bit count tells apart.
    """
    for arm, ss in syncs.items():
        other = ss[0]["other"]
        if other not in arms:
            raise InputError(f"arm {arm} has sync points with {other!r}, an arm not in the plan")
        back = syncs.get(other, [])
        if back and back[0]["other"] != arm:
            raise InputError(
                f"arm {arm} syncs with {other}, but {other} syncs with {back[0]['other']}"
            )
        need = max(sp["wait_for"] for sp in ss)
        if need > len(back):
            raise InputError(
                f"arm {arm} waits for {other} >= {need}, but {other} has {len(back)} sync points"
            )
    for arm, ss in syncs.items():
        other = ss[0]["other"]
        back = syncs.get(other, [])
        if arm < other and back:
            ca = cb = 0
            while ca < len(ss) or cb < len(back):
                a_on = ca < len(ss) and ss[ca]["wait_for"] <= cb
                b_on = cb < len(back) and back[cb]["wait_for"] <= ca
                if not (a_on or b_on):
                    raise InputError(
                        f"the interlocks deadlock: {arm} waits at sync {ca + 1} for {other} >= "
                        f"{ss[ca]['wait_for'] if ca < len(ss) else '-'} while {other} waits at "
                        f"sync {cb + 1} for {arm} >= "
                        f"{back[cb]['wait_for'] if cb < len(back) else '-'}"
                    )
                ca, cb = ca + a_on, cb + b_on
        low = 0  # the other's count is at least every wait_for already passed
        for j, sp in enumerate(ss, 1):
            k = sp["wait_for"]
            if k > 0:
                # the other stops at its first sync point that waits for more than j - 1
                high = next((i - 1 for i, b in enumerate(back, 1) if b["wait_for"] > j - 1), None)
                high = len(back) if high is None else high
                if k - low > 128 or high - k > 127:
                    raise InputError(
                        f"arm {arm} waits at sync {j} for {other} >= {k} while {other} may have "
                        f"passed anything from {low} to {high} sync points: the 8-bit count "
                        "tells apart leads below 128 only"
                    )
            low = max(low, k)


def _line(s: Any) -> str:
    """``s`` on one line (a name or reason with line breaks must not break the table)."""
    return " ".join(str(s).split())


def _interlock_table(syncs: dict[str, list[dict[str, Any]]], arms: list[str]) -> str:
    rows = sorted(
        ((sp["t"], arms.index(arm), arm, sp) for arm, ss in syncs.items() for sp in ss),
        key=lambda r: (*r[:2], r[3]["index"]),
    )
    pairs = sorted({tuple(sorted((arm, ss[0]["other"]))) for arm, ss in syncs.items()})
    out = [
        "tspbot dual-arm interlocks: the arms synchronise on events, over digital I/O",
        "",
        "Wiring (8 lines each way, and the controllers' 0 V joined):",
    ]
    for a, b in pairs:
        a, b = _line(a), _line(b)
        out += [
            f"  {a} DO0..DO7 -> {b} DI0..DI7 (DOn to DIn)",
            f"  {b} DO0..DO7 -> {a} DI0..DI7 (DOn to DIn)",
        ]
    out += [
        "The control box's standard outputs give 24 V when on and its inputs read 24 V as on",
        "(both PNP), so each DOn wires straight to the other's DIn, with a 0 V (GND) wire joining",
        "the two controllers. DO0..DO7 and DI0..DI7 are reserved for the interlock.",
        "",
        "Each program shows on DO0..DO7 how many of its sync points it has passed, mod 256 in Gray",
        "code, and at a sync point first waits until the other arm's count (read on DI0..DI7) has",
        "reached the number below. Leads between the arms stay below 128 sync points (checked).",
        "",
        "Before starting: reset DO0..DO7 of both controllers to off (each program also does it",
        "when it starts), then start both programs.",
        "",
        f"{'arm':<16} {'index':>5} {'nominal t (s)':>13}  {'waits for':<24} reason",
    ]
    for t, _, arm, sp in rows:
        wait = f"{_line(sp['other'])} >= {sp['wait_for']}" if sp["wait_for"] > 0 else "-"
        row = f"{_line(arm):<16} {sp['index']:>5} {t:>13.3f}  {wait:<24} {_line(sp['reason'])}"
        out.append(row.rstrip())
    return "\n".join(out) + "\n"


def _run_text(files: dict[str, list[str]], skipped: dict[str, str], interlocked: bool,
              max_commands: Any) -> str:
    out = [
        "tspbot URScript programs: how to run them",
        "",
        f"Each arm's program is split into parts of at most {max_commands} servoj commands (a",
        "controller compiles a whole program before it runs it, and UR users report programs of",
        "more than about 2,500 targets failing). A part ends with the arm at rest; the next one",
        "starts at that pose and first checks that the arm is there (it stops with a message if",
        "not). For long drawings, streaming over RTDE is the primary path:",
        "    tspbot run PLAN_DIR --arm left=HOST [--arm right=HOST]",
        "",
        "Run the parts of an arm one after the other, each when the previous one has finished:",
        "load each file as its own program (File > Load in PolyScope, or a program holding one",
        "Script node with the file), or send each file to the controller's secondary interface",
        "(port 30002, remote control) after the dashboard server (port 29999) reports",
        "'programState' STOPPED for the previous one. Do not put all parts in one program: it",
        "would again be compiled as one.",
        "",
    ]
    for arm, fs in files.items():
        out.append(f"Arm {_line(arm)}, in this order:")
        out += [f"  {k}. {f}" for k, f in enumerate(fs, 1)]
        out.append("")
    for arm, why in skipped.items():
        out += [f"Arm {_line(arm)}: no programs written: {_line(why)}", ""]
    if interlocked:
        out += [
            "Dual-arm interlocks: see interlocks.txt. Run the two arms' parts side by side; each",
            "part shows its arm's sync count on DO0..DO7 again when it starts, and waits on DI0..DI7",
            "as the single program would. Set DO0..DO7 to keep their value when a program stops",
            "(Installation > I/O Setup), so the other arm does not wait between two parts.",
            "",
        ]
    return "\n".join(out)


def write_urscript(
    plan: Any,
    out_dir: str | Path,
    *,
    skip_unsplittable: bool = False,
    **options: Any,
) -> list[Path]:
    """Write every UR arm's programs ``<arm>_pNNN.script`` into ``out_dir``, with ``RUN.txt``.

    Arms whose model is not a UR (e.g. the iiwa) are skipped. Options are those of
    :func:`urscript_parts` (``max_commands`` included). ``RUN.txt`` lists the parts of each arm in
    the order to run them, and how. When an arm has sync points (dual-arm interlocks), they are
    checked against each other (peers, deadlock, leads below 128) and ``interlocks.txt`` (their
    table and the wiring) is written as well. File names are :func:`tspbot.names.unique_slugs` of
    the arm names.

    Parameters
    ----------
    skip_unsplittable : bool
        Where an arm's motion cannot be split under ``max_commands`` (a long motion without rest),
        write no programs for it and say so in ``RUN.txt`` instead of raising
        :class:`~tspbot.errors.ParameterError`.

    Returns
    -------
    list of Path
        The files written (empty when the plan has no UR arm).
    """
    trajs = plan_arms(plan)
    tracks = [track(traj) for traj in trajs]
    syncs = {tr.arm: tr.syncs for tr in tracks if tr.syncs}
    if syncs:
        for tr in tracks:
            _check_syncs(tr)
        _check_interlocks(syncs, [tr.arm for tr in tracks])
    stems = names.unique_slugs([tr.arm for tr in tracks], "arm")
    texts: list[tuple[str, str]] = []
    files: dict[str, list[str]] = {}
    skipped: dict[str, str] = {}
    for traj, tr, stem in zip(trajs, tracks, stems, strict=True):
        tr_model = tr.model_name.lower()
        if tr_model and not tr_model.startswith("ur"):
            continue
        try:
            parts = urscript_parts(traj, **options)
        except ParameterError as exc:
            if not skip_unsplittable or "without rest" not in str(exc):
                raise
            skipped[tr.arm] = str(exc)
            continue
        fs = [f"{stem}_p{k:03d}.script" for k in range(1, len(parts) + 1)]
        files[tr.arm] = fs
        texts += list(zip(fs, parts, strict=True))
    if skipped and syncs:  # the interlocked peer would wait for an arm that never runs
        for arm in list(files):
            skipped[arm] = "its interlocked peer has no programs (see below)"
        files.clear()
        texts.clear()
    if not texts and not skipped:
        return []
    texts.append(("RUN.txt", _run_text(files, skipped, bool(syncs),
                                       options.get("max_commands", MAX_COMMANDS))))
    if syncs:
        texts.append(("interlocks.txt", _interlock_table(syncs, [tr.arm for tr in tracks])))
    return [fsutil.write_text(Path(out_dir) / fn, text) for fn, text in texts]
