"""URScript programs for UR e-Series arms (UR5e), one program per arm.

Each program is one definition ``def tspbot_<arm>(): ... end`` (send it to the controller's
secondary interface, port 30002, or load it in a Script node), which first moves to the first sample with ``movej``, then
streams the joint trajectory with ``servoj`` (through two small helpers, one target per period and a
run of equal targets held) at a fixed step ``dt`` (the trajectory is resampled onto
that grid), split into sub-functions of ``chunk`` commands so that no function body grows huge. Gripper
events (the Robotiq 3F pen-change stages) are inserted at their time, as a blocking ``popup`` for the
operator, a line sent over a socket to a gripper bridge, or a comment only.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.errors import InputError, ParameterError
from tspbot.export import _plan
from tspbot.export._numfmt import compact
from tspbot.export._traj import Track, check_limits, prepare, reorder_ur, track, uniform_dt

__all__ = ["program_name", "trajectory_to_urscript", "write_urscript"]

GRIPPER_MODES = ("popup", "socket", "comment")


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
    return re.sub(r"[^A-Za-z0-9_ .,:()/-]", "", str(s))[:n]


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
        lines.append(f'{indent}popup("{text}, then Continue.", title="tspbot", blocking=True)')
    else:
        lines.append(f'{indent}tspbot_gripper("{action}")')
    return lines


def trajectory_to_urscript(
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
    decimals: int = 5,
    check: bool = True,
) -> str:
    """The URScript program of one UR arm's joint trajectory.

    Parameters
    ----------
    traj : ArmTrajectory
        ``t (T,)`` s, ``q (T, 6)`` rad (UR joint names are put in controller order), ``pen``,
        ``segments``, gripper events.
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
        Digits of the joint values (rad); 5 is 10 µm at 1 m from the joint.
    check : bool
        Check joint limits and speeds first (raises :class:`~tspbot.errors.ValidationError`).

    Returns
    -------
    str
        The program text.
    """
    if gripper not in GRIPPER_MODES:
        raise ParameterError(f"gripper must be one of {', '.join(GRIPPER_MODES)}, got {gripper!r}")
    if not 0.03 <= lookahead_time <= 0.2:
        raise ParameterError(f"lookahead_time must be in [0.03, 0.2] s, got {lookahead_time!r}")
    if not 100 <= gain <= 2000:
        raise ParameterError(f"gain must be in [100, 2000], got {gain!r}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ParameterError(f"chunk must be a positive integer, got {chunk!r}")
    if not isinstance(decimals, int) or not 3 <= decimals <= 9:
        raise ParameterError(f"decimals must be an integer in 3..9, got {decimals!r}")
    tr = track(traj)
    if tr.q.shape[1] != 6:
        raise InputError(
            f"arm {tr.arm}: URScript needs a 6-joint UR trajectory, got {tr.q.shape[1]} joints"
        )
    step = dt if dt is not None else (uniform_dt(tr.t) or 0.008)
    if not 0.002 <= step <= 0.2:
        raise ParameterError(f"servoj period dt must be in [0.002, 0.2] s, got {step!r}")
    tr = reorder_ur(prepare(traj, step))
    if check:
        check_limits(tr)
    return _program(
        tr,
        step,
        lookahead_time,
        gain,
        chunk,
        gripper,
        gripper_host,
        gripper_port,
        move_speed,
        move_accel,
        decimals,
    )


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
) -> str:
    name = program_name(tr.arm)
    n = len(tr.t)
    head = [
        f"def {name}():",
        (
            f"  # tspbot: arm {tr.arm}, model {tr.model_name or 'ur'}, {n} samples every {dt:g} s "
            f"({tr.t[-1] - tr.t[0]:.1f} s)"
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
    marks = set(ev_at) | set(seg_at)
    body: list[str] = []
    calls: list[str] = []
    lines: list[str] = []

    def flush() -> None:
        if lines:
            fn = f"{name}_part{len(calls):05d}"
            calls.append(f"  {fn}()")
            body.extend([f"  def {fn}():", *lines, "  end"])
            lines.clear()

    i = 0
    n_cmd = 0
    while i < n:
        for s in seg_at.get(i, []):
            pen = f" pen {s['pen']}" if "pen" in s else ""
            lines.append(f"    # {s['kind']}{pen} from t = {s['t0']:.3f} s")
        for ev in ev_at.get(i, []):
            lines += _event_lines(ev, mode, "    ")
        j = i + 1
        while j < n and rows[j] == rows[i] and j not in marks:
            j += 1
        if j - i >= 3:
            lines.append(f"    tspbot_hold({rows[i]}, {j - i})")
        else:
            lines.extend(f"    tspbot_s({rows[k]})" for k in range(i, j))
        n_cmd += 1 if j - i >= 3 else j - i
        i = j
        if n_cmd >= chunk:
            flush()
            n_cmd = 0
    flush()
    tail = [
        f"  movej({_list(tr.q[0], decimals)}, a={a:g}, v={v:g})",
        *calls,
        "  stopj(2.0)",
        '  textmsg("tspbot: done ' + name + '")',
        "end",
        "",
    ]
    return "\n".join(head + body + tail)


def write_urscript(plan: Any, out_dir: str | Path, **options: Any) -> list[Path]:
    """Write ``<arm>.script`` for every UR arm of ``plan`` into ``out_dir`` (atomically).

    Arms whose model is not a UR (e.g. the iiwa) are skipped. Options are those of
    :func:`trajectory_to_urscript`. Returns the paths written.
    """
    out = []
    for traj in _plan.arm_trajectories(plan):
        tr_model = track(traj).model_name.lower()
        if tr_model and not tr_model.startswith("ur"):
            continue
        text = trajectory_to_urscript(traj, **options)
        arm = re.sub(r"[^A-Za-z0-9_.-]", "_", str(getattr(traj, "arm", "arm")))
        out.append(fsutil.write_text(Path(out_dir) / f"{arm}.script", text))
    return out
