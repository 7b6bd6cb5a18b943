"""Dual-arm interlocks in the URScript programs: sync points over digital I/O, checked by running
the two generated programs against each other with random delays."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from export_fixtures import HOME, UR
from plan_samples import motion_plan, segment, trajectory

from tspbot.errors import InputError, ParameterError
from tspbot.export.urscript import (
    count_reached,
    gray,
    gray_decode,
    trajectory_to_urscript,
    write_urscript,
)
from tspbot.motion.trajectory import ArmTrajectory, MotionPlan, SyncPoint

DT = 0.008
LA = 0.1  # servoj look-ahead of the default programs
SETTLE = math.ceil(LA / DT)  # rest periods streamed before a sync that waits


Sync = SyncPoint  # the planner's own interlock record


# --- reference Gray code, written independently of the module's


def ref_gray(n: int) -> int:
    m = n % 256
    return m ^ (m >> 1)


def ref_decode(g: int) -> int:
    bits = [(g >> b) & 1 for b in range(8)]
    out, acc = 0, 0
    for b in range(7, -1, -1):
        acc ^= bits[b]
        out |= acc << b
    return out


# --- trajectories from pieces: moves, holds and sync points, on a grid of DT


def build(arm: str, other: str, pieces: list[tuple]) -> tuple[ArmTrajectory, list[tuple]]:
    """An arm trajectory from ``pieces`` and its sync points still by label.

    Pieces: ``("move", steps, kind, dq)`` (smooth, from the current pose by ``dq`` rad on every
    joint), ``("hold", steps, kind)`` and ``("sync", label, wait_label or None, reason)``.
    """
    q, qd = [HOME.copy()], [np.zeros(6)]
    spans, syncs = [], []
    for p in pieces:
        s0 = len(q) - 1
        if p[0] == "move":
            _, steps, kind, dq = p
            a = q[-1]
            for s in range(1, steps + 1):
                q.append(a + dq * (1 - math.cos(math.pi * s / steps)) / 2)
                qd.append(dq * math.sin(math.pi * s / steps) * math.pi / (2 * steps * DT))
            spans.append((kind, s0, s0 + steps, int(kind == "draw"), "cyan"))
        elif p[0] == "hold":
            _, steps, kind = p
            q += [q[-1].copy() for _ in range(steps)]
            qd += [np.zeros(6) for _ in range(steps)]
            spans.append((kind, s0, s0 + steps, 0, None))
        else:
            syncs.append((s0, *p[1:]))
    t = np.arange(len(q)) * DT
    segs = [segment(t, kind, t[i0], t[i1], pen, layer) for kind, i0, i1, pen, layer in spans]
    return trajectory(arm, "ur5e", UR, t, q, qd=np.array(qd), segments=segs), syncs


def link(a: tuple[ArmTrajectory, list[tuple]], b: tuple[ArmTrajectory, list[tuple]]) -> MotionPlan:
    """Give both arms their SyncPoints, numbering them and resolving the labels waited for."""
    (ta, la), (tb, lb) = a, b
    index = {
        ta.arm: {lab: j for j, (_, lab, _, _) in enumerate(la, 1)},
        tb.arm: {lab: j for j, (_, lab, _, _) in enumerate(lb, 1)},
    }
    for tr, labels, other in ((ta, la, tb.arm), (tb, lb, ta.arm)):
        tr.syncs = [
            Sync(s * DT, s, j, other, index[other][w] if w else 0, reason)
            for j, (s, _, w, reason) in enumerate(labels, 1)
        ]
    return motion_plan({ta.arm: ta, tb.arm: tb})


def shared_canvas() -> MotionPlan:
    """Left draws, then right, then left again; the idle arm parks and waits."""
    d = np.full(6, 0.3)
    left = [
        ("move", 50, "travel", d),
        ("move", 100, "draw", -d / 2),
        ("move", 50, "travel", -d / 2),
        ("hold", 10, "park"),
        ("sync", "L1", None, "left clear of canvas"),  # t = 210
        ("move", 40, "toolchange", d / 3),
        ("hold", 20, "park"),
        ("hold", 150, "wait"),
        ("sync", "L2", "R2", "right clear of canvas"),  # t = 420
        ("move", 50, "travel", d / 2),
        ("move", 100, "draw", -d / 2),
        ("move", 50, "travel", -d / 3),
        ("hold", 10, "park"),
        ("sync", "L3", None, "left clear of canvas"),  # t = 630
        ("move", 30, "travel", d / 4),
        ("hold", 20, "wait"),
        ("sync", "L4", None, "a nominal pause"),  # t = 680, waits for nothing
        ("move", 20, "travel", d / 4),
    ]
    right = [
        ("hold", 210, "wait"),
        ("sync", "R1", "L1", "left clear of canvas"),  # t = 210
        ("move", 50, "travel", -d),
        ("move", 100, "draw", d / 2),
        ("move", 50, "travel", d / 2),
        ("hold", 10, "park"),
        ("sync", "R2", None, "right clear of canvas"),  # t = 420
        ("move", 40, "travel", -d / 3),
        ("hold", 20, "park"),
        ("hold", 150, "wait"),
        ("sync", "R3", "L3", "left clear of canvas"),  # t = 630
        ("move", 60, "travel", -d / 2),
        ("hold", 15, "park"),
        ("sync", "R4", "L3", 'done: "quoted"\nend\n# not code'),  # nothing left to wait for
        ("move", 10, "travel", d / 10),
    ]
    return link(build("left", "right", left), build("right", "left", right))


def ping_pong(rounds: int, w: int = 12) -> MotionPlan:
    """The arms take turns ``rounds`` times: more than 256 sync points each, so the counts wrap."""
    d = np.full(6, 0.04)
    left, right = [], [("hold", w, "wait")]
    for r in range(rounds):
        for pieces, me, you, sign in ((left, "L", "R", 1), (right, "R", "L", -1)):
            wait = (f"{you}done{r - 1}" if r else None) if me == "L" else f"{you}done{r}"
            pieces += [
                ("sync", f"{me}start{r}", wait, "other clear"),
                ("move", w - 2, "draw", sign * (-1) ** r * d),
                ("hold", 2, "park"),
                ("sync", f"{me}done{r}", None, "clear"),
            ]
            if r + 1 < rounds:
                pieces.append(("hold", w, "wait"))
    return link(build("left", "right", left), build("right", "left", right))


# --- the programs as operations


_Q = r"(\[[^\]]*\])"
_OPS = [
    ("move1", re.compile(rf"^tspbot_s\({_Q}\)$")),
    ("move", re.compile(rf"^tspbot_hold\({_Q}, (\d+)\)$")),
    ("wait", re.compile(r"^tspbot_wait_for\((\d+)\)$")),
    ("signal", re.compile(r"^tspbot_signal\((\d+)\)(?:\s+#.*)?$")),
    ("call", re.compile(r"^(tspbot_\w+_part\d+)\(\)$")),
    ("movej", re.compile(r"^movej\(.*\)$")),
    ("popup", re.compile(r'^popup\(".*", title="tspbot", blocking=True\)$')),
    ("skip", re.compile(r'^(#.*|textmsg\("[^"]*"\)|stopj\([\d.]+\))$')),
]


def functions(text: str) -> tuple[dict[str, list[str]], list[str]]:
    """The sub-functions of a program (name -> body lines) and the main body's statements."""
    lines = text.splitlines()
    assert re.match(r"^def \w+\(\):$", lines[0])
    assert lines[-1] == "end"
    funcs: dict[str, list[str]] = {}
    main: list[str] = []
    cur = None
    for line in lines[1:-1]:
        m = re.match(r"^  def (\w+)\((.*)\):$", line)
        if m:
            cur = funcs.setdefault(m.group(1), [])
        elif line == "  end":
            cur = None
        elif cur is not None:
            cur.append(line)
        else:
            main.append(line.strip())
    return funcs, main


def operations(text: str) -> list[tuple]:
    """The program as ``("move", n, q)``, ``("wait", k)``, ``("signal", n)``, ``("movej",)``,
    ``("popup",)``, parts inlined; any other statement fails the test."""
    funcs, main = functions(text)

    def run(stmts: list[str]) -> list[tuple]:
        out: list[tuple] = []
        for s in stmts:
            s = s.strip()
            hits = [(k, m) for k, rx in _OPS if (m := rx.match(s))]
            if not hits:
                raise AssertionError(f"unexpected statement in the streamed body: {s!r}")
            kind, m = hits[0]  # the first pattern that matches
            if kind == "move1":
                out.append(("move", 1, m.group(1)))
            elif kind == "move":
                out.append(("move", int(m.group(2)), m.group(1)))
            elif kind in ("wait", "signal"):
                out.append((kind, int(m.group(1))))
            elif kind == "call":
                out += run(funcs[m.group(1)])
            elif kind in ("movej", "popup"):
                out.append((kind,))
        return out

    return run(main)


def targets(ops: list[tuple]) -> np.ndarray:
    q = []
    for op in ops:
        if op[0] == "move":
            q += [[float(v) for v in op[2][1:-1].split(",")]] * op[1]
    return np.array(q)


# --- two controllers running the programs, in discrete time (one tick = one servoj period)


def simulate(progs: dict[str, list[tuple]], rng: np.random.Generator | None) -> dict:
    """Run both programs concurrently, a random delay before every operation when ``rng``.

    The outputs hold Gray codes (reset to 0 by the operator before the start) and a wait decodes
    the other's outputs, as the controllers do. Within a tick both arms run until neither can go
    on, so that a signal is seen in the tick it is given. Returns per arm the signals and waits
    passed as ``(value, tick, seq)`` and the moves as ``(start, end, first target, targets)``;
    fails on a deadlock.
    """
    arms = list(progs)
    other = {arms[0]: arms[1], arms[1]: arms[0]}
    st = {a: {"pc": 0, "busy": 0, "delayed": False, "out": 0, "n": 0} for a in arms}
    log = {a: {"signal": [], "wait": [], "moves": []} for a in arms}
    seq = tick = 0
    while True:
        order = arms if rng is None or rng.random() < 0.5 else arms[::-1]
        progress = True
        while progress:
            progress = False
            for a in order:
                s, ops = st[a], progs[a]
                while s["pc"] < len(ops) and s["busy"] <= tick:
                    if rng is not None and not s["delayed"]:
                        s["delayed"] = True
                        u = rng.random()
                        d = int(rng.geometric(0.1)) if u < 0.25 else 0
                        d += int(rng.integers(100, 600)) if u > 0.995 else 0  # pop-up, operator
                        if d:
                            s["busy"] = tick + d
                            continue
                    op = ops[s["pc"]]
                    if op[0] == "wait":
                        if (ref_decode(st[other[a]]["out"]) - op[1]) % 256 >= 128:
                            break
                        log[a]["wait"].append((op[1], tick, seq))
                    elif op[0] == "signal":
                        s["out"] = ref_gray(op[1])
                        log[a]["signal"].append((op[1], tick, seq))
                    elif op[0] == "move":
                        log[a]["moves"].append((tick, tick + op[1], s["n"], op[1]))
                        s["busy"], s["n"] = tick + op[1], s["n"] + op[1]
                    seq += 1
                    s["pc"] += 1
                    s["delayed"] = False
                    progress = True
        if all(st[a]["pc"] >= len(progs[a]) for a in arms):
            return log
        # nothing changes before the next operation ends: a blocked wait needs a signal
        busy = [st[a]["busy"] for a in arms if st[a]["busy"] > tick]
        assert busy, f"deadlock at tick {tick}: {st}"
        tick = min(busy)


def streamed_samples(tr, settle: int = SETTLE) -> np.ndarray:
    """The sample indices a program must stream: all but the wait holds that end at a sync point
    that waits, of which the last ``settle`` periods stay (they settle the servo)."""
    keep = np.ones(len(tr.t), bool)
    prev = -1  # a sync point's own sample stays, also where the next wait starts
    for sp in tr.syncs:
        for s in tr.segments:
            if s.kind == "wait" and abs(s.t1 - sp.t) < 1e-9 and sp.wait_for:
                keep[max(round(s.t0 / DT), prev + 1) : sp.i - settle + 1] = False
        prev = sp.i
    return np.flatnonzero(keep)


def check_interlocks(plan: MotionPlan, log: dict, samples: dict | None = None) -> None:
    """Every wait passed only after the other's signal, and no motion crossed a sync point.

    ``samples`` (per arm, the sample index of each streamed target) places the moves on the
    nominal trajectory, independently of where the program put its signals.
    """
    moves = {}
    for a in plan.arms if samples is not None else ():
        t0, t1, p, n = np.array(log[a]["moves"]).T
        first, last = samples[a][p], samples[a][p + n - 1]
        # in the program's order
        assert np.all(np.diff(first) > 0)
        assert np.all(last >= first)
        moves[a] = {
            "first": first,
            "last": last,
            "first_start": np.minimum.accumulate(t0[::-1])[::-1],  # of this move and later ones
            "last_end": np.maximum.accumulate(t1),  # of this move and earlier ones
        }
    for a, tr in plan.arms.items():
        b = tr.syncs[0].other
        sig_b = {n: (tick, seq) for n, tick, seq in log[b]["signal"]}
        assert [n for n, *_ in log[a]["signal"]] == list(range(len(tr.syncs) + 1))
        waits = iter(log[a]["wait"])
        for sp in tr.syncs:
            if sp.wait_for == 0:
                continue
            k, tick, seq = next(waits)
            assert k == sp.wait_for
            assert seq > sig_b[k][1]
            assert tick >= sig_b[k][0]
            if samples is None:
                continue
            # a's motion past its sync point starts after b's motion up to sync k has ended
            ik = plan.arms[b].syncs[k - 1].i
            ja = int(np.searchsorted(moves[a]["last"], sp.i, side="right"))
            jb = int(np.searchsorted(moves[b]["first"], ik, side="right")) - 1
            if ja < len(moves[a]["last"]) and jb >= 0:
                after, before = moves[a]["first_start"][ja], moves[b]["last_end"][jb]
                assert after >= before, f"{a} moves past sync {sp.index} before {b} reached {k}"
        assert next(waits, None) is None


# --- tests


@pytest.fixture(scope="module")
def canvas_programs():
    plan = shared_canvas()
    # toy step motions: the interlock is the subject here, not the plan's limits (check=False)
    return plan, {
        a: trajectory_to_urscript(tr, chunk=40, check=False) for a, tr in plan.arms.items()
    }


def test_gray_helpers_match_reference():
    for n in range(1000):
        assert gray(n) == ref_gray(n)
        assert gray_decode(gray(n)) == n % 256
        assert (gray(n) ^ gray(n + 1)).bit_count() == 1  # also across the wrap 255 -> 256
    for c in range(256):
        for k in range(0, 600, 7):
            assert count_reached(c, k) == ((c - k) % 256 < 128)
    assert ref_decode(0b10110001) == gray_decode(0b10110001)


@pytest.mark.parametrize("division", ["/", "//"])  # URScript's int / int: either way it works
def test_generated_helpers_run(canvas_programs, division):
    _, progs = canvas_programs
    text = progs["right"]
    lines = text.splitlines()
    a = lines.index("  def tspbot_bit(n, d):")
    b = next(i for i in range(a, len(lines)) if lines[i].startswith("  def tspbot_wait_for("))
    b = lines.index("  end", b)
    # the helpers' URScript is Python once the `end`s go (the generator indents its blocks)
    src = "\n".join(x[2:] for x in lines[a : b + 1] if x.strip() != "end")
    assert "tspbot_hold" not in src
    assert "sleep" not in src
    src = src.replace(" / ", f" {division} ")
    dout, din, msgs = [False] * 8, [False] * 8, []
    state = {"other": 0, "syncs": 0, "step": 0}

    def set_di(count):
        g = ref_gray(count)
        din[:] = [bool((g >> i) & 1) for i in range(8)]

    def sync():
        state["syncs"] += 1
        state["other"] += state["step"]
        set_di(state["other"])

    env = {
        "floor": math.floor,
        "set_standard_digital_out": lambda i, v: dout.__setitem__(i, bool(v)),
        "get_standard_digital_in": lambda i: din[i],
        "sync": sync,
        "textmsg": lambda *s: msgs.append("".join(map(str, s))),
    }
    exec(src, env)  # the generator's own helper code
    for n in range(700):
        env["tspbot_signal"](n)
        assert sum(v << i for i, v in enumerate(dout)) == ref_gray(n), n
    for c in range(256):
        set_di(c)
        assert env["tspbot_count"]() == c
    # the other arm at count 300 (written as 44): in modular order, leads up to 127 and 128 behind
    for k, other, step, n_msgs in [
        (300, 300, 0, 0),
        (299, 300, 0, 0),
        (173, 300, 0, 0),
        (301, 300, 1, 2),
        (310, 300, 1, 2),
        (428, 300, 1, 2),
    ]:
        state.update(other=other, syncs=0, step=step)
        set_di(other)
        msgs.clear()
        env["tspbot_wait_for"](k)
        # the other moves on one count per cycle: seen at k (or past), seen again, gone on
        assert state["other"] == max(other, k) + 2 * step
        assert state["syncs"] >= 2
        assert len(msgs) == n_msgs
        if n_msgs:
            assert "waits for left to pass sync" in msgs[0]
            assert msgs[0].endswith(str(k))
            assert "goes on" in msgs[1]
    # a wrap: the other at 254, waiting for 258 ( = 2 mod 256): goes on at 258, not before
    state.update(other=254, syncs=0, step=1)
    set_di(254)
    env["tspbot_wait_for"](258)
    assert state["other"] == 258 + 2


def test_program_structure(canvas_programs):
    plan, progs = canvas_programs
    for arm, text in progs.items():
        tr = plan.arms[arm]
        other = tr.syncs[0].other
        assert "sleep(" not in text
        assert "popup(" not in text
        for f in ("tspbot_bit", "tspbot_signal", "tspbot_count", "tspbot_wait_for"):
            assert f"  def {f}(" in text
        assert "this arm's DO0-7 -> the other's DI0-7" in text
        assert f"{len(tr.syncs)} sync points with arm {other}" in text
        assert "below 128" in text
        assert "reset DO0-7 of both controllers" in text
        funcs, main = functions(text)
        # outputs reset before the first motion
        assert main.index(next(s for s in main if s.startswith("tspbot_signal(0)"))) + 1 == (
            main.index(next(s for s in main if s.startswith("movej(")))
        )
        # the sync comments, in index order, each followed by its wait (if any) and signal
        body = [x.strip() for x in text.splitlines()]
        at = [i for i, x in enumerate(body) if x.startswith("# sync ")]
        assert len(at) == len(tr.syncs)
        for i, sp in zip(at, tr.syncs, strict=True):
            head = f"# sync {sp.index}: wait for {other} >= {sp.wait_for}"
            assert body[i].startswith(head), body[i]
            nxt = body[i + 1 : i + 3]
            if sp.wait_for:
                assert nxt == [f"tspbot_wait_for({sp.wait_for})", f"tspbot_signal({sp.index})"]
            else:
                assert nxt[0] == f"tspbot_signal({sp.index})"
        # some sync points sit inside part functions (chunk=40)
        assert any(any(x.strip().startswith("tspbot_wait_for(") for x in b) for b in funcs.values())


def test_syncs_at_rest_points_and_wait_rows_dropped(canvas_programs):
    plan, progs = canvas_programs
    for arm, text in progs.items():
        tr = plan.arms[arm]
        ops = operations(text)
        q = targets(ops)
        keep = streamed_samples(tr)
        assert len(keep) < len(tr.t)
        np.testing.assert_allclose(q, tr.q[keep], atol=5e-6)
        # each signal comes after the sync's own sample and before the next one
        n_before, signals = 0, []
        for op in ops:
            if op[0] == "move":
                n_before += op[1]
            elif op[0] == "signal" and op[1] > 0:
                signals.append((op[1], n_before))
        assert [n for n, _ in signals] == [sp.index for sp in tr.syncs]
        for (_, nb), sp in zip(signals, tr.syncs, strict=True):
            assert keep[nb - 1] == sp.i  # no hold runs across the sync point
            assert nb == len(keep) or keep[nb] == sp.i + 1
        # of a wait hold before a sync that waits, only the settle is streamed
        for sp in tr.syncs:
            for s in tr.segments:
                if s.kind == "wait" and abs(s.t1 - sp.t) < 1e-9:
                    n = np.count_nonzero((keep >= round(s.t0 / DT)) & (keep <= sp.i))
                    # nothing to wait for: the nominal hold stays, timed
                    assert n == (SETTLE if sp.wait_for else sp.i - round(s.t0 / DT) + 1)


def test_reason_and_names_cannot_break_the_program(canvas_programs):
    plan, progs = canvas_programs
    text = progs["right"]
    line = next(x for x in text.splitlines() if x.strip().startswith("# sync 4:"))
    # names.comment_text: quotes and comment characters become "_"
    assert line.strip() == "# sync 4: wait for left >= 3 (done: _quoted_ end _ not code)"
    for x in text.splitlines():
        if "textmsg(" in x:
            assert x.count('"') == 2
    # an arm name with quotes and a line break
    tr = plan.arms["left"]
    tr2 = dataclasses.replace(
        tr, arm='le"ft\nx',
        syncs=[Sync(s.t, s.i, s.index, 'ri"ght\nend', s.wait_for, s.reason) for s in tr.syncs])
    out = trajectory_to_urscript(tr2, check=False)
    assert out.splitlines()[0] == "def tspbot_le_ft_x():"
    for x in out.splitlines():
        if "textmsg(" in x:
            assert x.count('"') == 2
    # the quote becomes "_" and the line break a space (names.comment_text)
    assert "# sync 1: wait for ri_ght end >= 0 (left clear of canvas)" in out
    opened = [x for x in out.splitlines() if re.match(r"^\s*(def |while |if )", x)]
    assert len([x for x in out.splitlines() if x.strip() == "end"]) == len(opened)


def test_event_simulation_shared_canvas(canvas_programs):
    plan, progs = canvas_programs
    ops = {a: operations(t) for a, t in progs.items()}
    samples = {a: streamed_samples(tr) for a, tr in plan.arms.items()}
    for seed in range(80):
        check_interlocks(plan, simulate(ops, np.random.default_rng(seed)), samples)


def nominal_order_kept(plan: MotionPlan, log: dict) -> None:
    """With no delays, every sync point is passed when the nominal plan passes it."""
    passed = {}
    for a, tr in plan.arms.items():
        sig = {n: (tick, seq) for n, tick, seq in log[a]["signal"]}
        for sp in tr.syncs:
            passed[(a, sp.index)] = (sp.t, *sig[sp.index])
    for tick_t, tick, _ in passed.values():
        assert tick == round(tick_t / DT) + 1  # sample i is reached at the end of period i
    items = sorted(passed.values())
    assert [x[2] for x in items] == sorted(x[2] for x in items)


def test_event_simulation_no_delays_keeps_nominal_times(canvas_programs):
    plan, progs = canvas_programs
    log = simulate({a: operations(t) for a, t in progs.items()}, None)
    check_interlocks(plan, log, {a: streamed_samples(tr) for a, tr in plan.arms.items()})
    nominal_order_kept(plan, log)


def test_ping_pong_wraps_the_8_bit_count(tmp_path):
    plan = ping_pong(132)
    assert len(plan.arms["left"].syncs) == 264
    paths = write_urscript(plan, tmp_path, lookahead_time=0.03, chunk=60, check=False)
    names = ["left_p001.script", "right_p001.script", "RUN.txt", "interlocks.txt"]
    assert [p.name for p in paths] == names
    progs = {a: (tmp_path / f"{a}_p001.script").read_text() for a in plan.arms}
    ops = {a: operations(t) for a, t in progs.items()}
    samples = {a: streamed_samples(tr, settle=4) for a, tr in plan.arms.items()}  # 0.03 / 0.008
    for a, tr in plan.arms.items():
        np.testing.assert_allclose(targets(ops[a]), tr.q[samples[a]], atol=5e-6)
    log = simulate(ops, None)
    check_interlocks(plan, log, samples)
    nominal_order_kept(plan, log)
    for seed in range(12):
        check_interlocks(plan, simulate(ops, np.random.default_rng(1000 + seed)), samples)


def test_simulator_catches_an_early_signal(canvas_programs):
    """The checks fail where a program signals too early (so passing them means something)."""
    plan, progs = canvas_programs
    ops = {a: operations(t) for a, t in progs.items()}
    samples = {a: streamed_samples(tr) for a, tr in plan.arms.items()}
    check_interlocks(plan, simulate(ops, None), samples)
    left = [op for op in ops["left"] if op != ("signal", 1)]
    left.insert(left.index(("movej",)) + 1, ("signal", 1))  # "clear of canvas" before drawing
    with pytest.raises(AssertionError, match="right moves past sync 1 before left reached 1"):
        check_interlocks(plan, simulate({**ops, "left": left}, None), samples)


def test_interlocks_table(tmp_path):
    plan = shared_canvas()
    paths = write_urscript(plan, tmp_path, check=False)
    assert [p.name for p in paths] == [
        "left_p001.script", "right_p001.script", "RUN.txt", "interlocks.txt"
    ]
    text = (tmp_path / "interlocks.txt").read_text()
    assert "left DO0..DO7 -> right DI0..DI7" in text
    assert "right DO0..DO7 -> left DI0..DI7" in text
    assert "reset DO0..DO7 of both controllers" in text
    rows = [x.split() for x in text.splitlines() if re.match(r"^(left|right)\s+\d+\s", x)]
    assert len(rows) == 8
    assert [float(r[2]) for r in rows] == sorted(float(r[2]) for r in rows)
    got = {(r[0], int(r[1])): (float(r[2]), " ".join(r[3:6])) for r in rows}
    for a, tr in plan.arms.items():
        for sp in tr.syncs:
            t, wait = got[(a, sp.index)]
            assert t == pytest.approx(sp.t, abs=1e-3)
            assert wait.startswith(f"{sp.other} >= {sp.wait_for}" if sp.wait_for else "-")
    assert 'done: "quoted" end # not code' in text  # one line


def test_interlock_none_refuses_syncs_and_keeps_old_output():
    plan = shared_canvas()
    tr = plan.arms["left"]
    with pytest.raises(ParameterError, match='interlock="io"'):
        trajectory_to_urscript(tr, interlock="none", check=False)
    with pytest.raises(ParameterError, match="interlock must be"):
        trajectory_to_urscript(tr, interlock="timing", check=False)
    tr.syncs = []
    text = trajectory_to_urscript(tr, interlock="none", check=False)
    assert text == trajectory_to_urscript(tr, check=False)
    assert "tspbot_signal" not in text
    assert "DO0" not in text
    # without interlocks the wait holds stay timed: every sample is streamed
    assert len(targets(operations(text))) == len(tr.t)


def test_bad_interlocks_are_refused(tmp_path):
    def plan_with(sl, sr):
        plan = shared_canvas()
        plan.arms["left"].syncs, plan.arms["right"].syncs = sl, sr
        return plan

    one, one_r = [Sync(1.0, 125, 1, "right", 0)], [Sync(1.0, 125, 1, "left", 0)]
    with pytest.raises(InputError, match="deadlock"):
        write_urscript(
            plan_with([Sync(1.0, 125, 1, "right", 1)], [Sync(1.0, 125, 1, "left", 1)]), tmp_path
        )
    many = [Sync(0.001 * j, 0, j, "left", 0) for j in range(1, 201)]
    too_many = plan_with([Sync(1.0, 125, 1, "right", 200)], many)
    with pytest.raises(InputError, match="128"):
        write_urscript(too_many, tmp_path, check=False)
    with pytest.raises(InputError, match="has 1 sync points"):
        write_urscript(plan_with([Sync(1.0, 125, 1, "right", 2)], one_r), tmp_path, check=False)
    with pytest.raises(InputError, match="count 1, 2, 3"):
        trajectory_to_urscript(plan_with([Sync(1.0, 125, 2, "right", 0)], one_r).arms["left"])
    tr = plan_with([*one, Sync(2.0, 250, 2, "third", 0)], one_r).arms["left"]
    with pytest.raises(InputError, match="exactly one other arm"):
        trajectory_to_urscript(tr, check=False)
    with pytest.raises(InputError, match="not in the plan"):
        write_urscript(plan_with([Sync(1.0, 125, 1, "ghost", 0)], []), tmp_path, check=False)
    assert not list(tmp_path.iterdir())  # nothing written on a refusal


def test_real_arm_trajectory_resampled():
    """The planner's ArmTrajectory at 10 ms, streamed at 8 ms: its own resample keeps the syncs."""
    from tspbot.motion.trajectory import ArmTrajectory, Segment, SyncPoint

    plan = shared_canvas()
    dt = 0.01  # the same motion on a 10 ms clock: times scale by 10 / 8
    arms = {}
    for a, tr in plan.arms.items():
        t = tr.t * dt / DT
        qd = np.gradient(tr.q, t, axis=0)
        segs = []
        for s in tr.segments:
            i0, i1 = round(s.t0 / DT), round(s.t1 / DT)
            segs.append(Segment(s.kind, i0 * dt, i1 * dt, s.pen, -1, i0, i1))
        qd[[j for s in segs for j in (s.i0, s.i1)]] = 0  # the moves start and end at rest
        syncs = [
            SyncPoint(sp.i * dt, sp.i, sp.index, sp.other, sp.wait_for, sp.reason)
            for sp in tr.syncs
        ]
        arms[a] = ArmTrajectory(a, "ur5e", list(UR), t, tr.q, qd, tr.pen, segs, syncs=syncs)
    for at in arms.values():
        text = trajectory_to_urscript(at, dt=DT, check=False)
        ops = operations(text)
        q = targets(ops)
        rs = at.resample(DT)
        assert len(q) < len(rs.t)  # the wait rows are gone
        n_before = 0
        sig = []
        for op in ops:
            n_before += op[1] if op[0] == "move" else 0
            if op[0] == "signal" and op[1]:
                sig.append(n_before)
        assert len(sig) == len(at.syncs)
        for nb, sp in zip(sig, at.syncs, strict=True):
            np.testing.assert_allclose(q[nb - 1], at.q[sp.i], atol=1e-4)  # at the rest pose
    log = simulate(
        {a: operations(trajectory_to_urscript(at, dt=DT, check=False)) for a, at in arms.items()},
        np.random.default_rng(7),
    )
    check_interlocks(motion_plan(arms), log)


def _strip_start_check(text: str) -> str:
    """A part after the first without its start check (the arm must be where the last one ended),
    which is not a streamed operation."""
    lines = text.splitlines()
    i = next(k for k, x in enumerate(lines) if x.startswith("  tspbot_start = "))
    j = next(k for k in range(i, len(lines)) if lines[k] == "  end")
    assert "get_actual_joint_positions()" in lines[i + 1]
    assert "halt" in "".join(lines[i:j])
    return "\n".join(lines[:i] + lines[j + 1 :])


def test_split_programs_keep_the_interlocks(tmp_path):
    """The parts of each arm, run one after the other, stream what the single program streams and
    pass the same sync points, checked by running both arms' parts against each other."""
    plan = ping_pong(20)
    write_urscript(plan, tmp_path, lookahead_time=0.03, chunk=60, max_commands=40, check=False)
    ops = {}
    for a in plan.arms:
        files = sorted(tmp_path.glob(f"{a}_p*.script"))
        assert len(files) > 3
        seq: list[tuple] = []
        passed = 0
        for j, f in enumerate(files):
            o = operations(_strip_start_check(f.read_text()) if j else f.read_text())
            assert o[0] == ("signal", passed)  # each part shows the count reached so far
            if j:
                o = o[1:]
                k = next(i for i, x in enumerate(o) if x[0] == "move")
                assert o[k][2] == next(x for x in reversed(seq) if x[0] == "move")[2]
                # the boundary pose, streamed by both parts, counts once
                o = o[:k] + ([("move", o[k][1] - 1, o[k][2])] if o[k][1] > 1 else []) + o[k + 1 :]
            passed = max([x[1] for x in o if x[0] == "signal"], default=passed)
            seq += o
        ops[a] = seq
    samples = {a: streamed_samples(tr, settle=4) for a, tr in plan.arms.items()}
    for a, tr in plan.arms.items():
        np.testing.assert_allclose(targets(ops[a]), tr.q[samples[a]], atol=5e-8)
    log = simulate(ops, None)
    check_interlocks(plan, log, samples)
    nominal_order_kept(plan, log)
    for seed in range(6):
        check_interlocks(plan, simulate(ops, np.random.default_rng(2000 + seed)), samples)
