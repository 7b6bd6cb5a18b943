from __future__ import annotations

import json
import re

import numpy as np
import pytest
from export_fixtures import HOME, UR, ur_traj

from tspbot import robot
from tspbot.errors import ParameterError, TspBotError, ValidationError
from tspbot.export._traj import resample, track
from tspbot.export.rosbag import default_topic, read_rosbag, write_rosbag
from tspbot.export.rtde import stream_trajectory
from tspbot.export.trajectories import read_csv, trajectory_table, write_trajectories
from tspbot.export.urscript import program_name, trajectory_to_urscript, write_urscript
from tspbot.motion.trajectory import Event, GripperEvent

_SERVOJ = re.compile(r"^\s*servoj\(q, t=([\d.]+), lookahead_time=([\d.]+), gain=(\d+)\)$")
_CALL = re.compile(r"^\s*tspbot_(s|hold)\(\[([^\]]*)\](?:, (\d+))?\)$")


def servo_targets(text: str) -> np.ndarray:
    """Every servoj target of a program in order (tspbot_hold expanded), shape (K, 6)."""
    out = []
    for line in text.splitlines():
        m = _CALL.match(line)
        if m:
            q = [float(v) for v in m.group(2).split(",")]
            out += [q] * (int(m.group(3)) if m.group(1) == "hold" else 1)
    return np.array(out)


def _blocks_balanced(text: str) -> bool:
    depth = 0
    for line in text.splitlines():
        s = line.split("#")[0].strip()
        if re.match(r"^(def \w+\(.*\):|if .*:|while .*:)$", s):
            depth += 1
        elif s == "end":
            depth -= 1
            if depth < 0:
                return False
    return depth == 0


def test_urscript_one_program_per_arm(ur_plan, tmp_path):
    paths = write_urscript(ur_plan, tmp_path)
    assert [p.name for p in paths] == ["left_p001.script", "right_p001.script", "RUN.txt"]
    assert "1. left_p001.script" in paths[-1].read_text()
    for p, arm in zip(paths[:2], ["left", "right"], strict=True):  # not RUN.txt
        text = p.read_text()
        tops = [line for line in text.splitlines() if line.startswith("def ")]
        assert tops == [f"def {program_name(arm)}():"]  # one part: no _pNNN suffix
        assert text.rstrip().endswith("end")
        assert _blocks_balanced(text)
        traj = ur_plan.arms[arm]
        q = servo_targets(text)
        assert len(q) == len(traj.t)
        np.testing.assert_allclose(q, traj.q, atol=5e-8)  # 7 decimals
        ur5e = robot.load(traj.model)
        assert np.all(q >= ur5e.lower)
        assert np.all(q <= ur5e.upper)
        servo = [m.groups() for m in map(_SERVOJ.match, text.splitlines()) if m]
        assert servo == [("0.008", "0.1", "300")] * 2  # in tspbot_s and tspbot_hold
        # the main body runs movej to the start, then the parts in order
        main = [
            line.strip()
            for line in text.splitlines()
            if line.startswith("  ")
            and not line.startswith("   ")
            and not line.strip().startswith(("#", "def", "end"))
        ]
        calls = [s for s in main if re.match(r"tspbot_\w+_part\d+\(\)$", s)]
        assert (
            main.index(calls[0]) == main.index(next(s for s in main if s.startswith("movej("))) + 1
        )
        assert calls == sorted(calls)
        assert len(calls) == 2
        # both gripper events, as blocking popups, in time order
        pops = [line for line in text.splitlines() if "popup(" in line]
        assert len(pops) == 2
        assert "open" in pops[0]
        assert "close" in pops[1]


def test_urscript_reorders_joints_and_resamples():
    tr = ur_traj(n=50, dt=0.02)
    perm = [2, 0, 1, 5, 4, 3]
    tr.joint_names = [UR[k] for k in perm]
    want = tr.q.copy()
    tr.q, tr.qd = tr.q[:, perm], tr.qd[:, perm]
    text = trajectory_to_urscript(tr, dt=0.01, gripper="comment")
    q = servo_targets(text)
    assert len(q) == 99  # 0.98 s at 0.01 s, both ends
    np.testing.assert_allclose(q[::2], want, atol=5e-6)  # controller order restored
    # events past the end of the (shortened) trajectory are placed at its last sample; comments only
    assert "popup(" not in text
    assert "# gripper at t = 2.400 s: Gripper open (pen cyan)" in text


def test_urscript_socket_gripper():
    text = trajectory_to_urscript(ur_traj(n=400), gripper="socket", gripper_host="10.0.0.5")
    assert 'socket_open("10.0.0.5", 63352, "tspbot_gripper")' in text
    assert text.count('tspbot_gripper("') == 2
    assert _blocks_balanced(text)


def test_urscript_limits_checked():
    tr = ur_traj(n=100)
    tr.q[40, 2] = 7.0
    with pytest.raises(ValidationError, match=r"elbow_joint = 7\.0000 rad at t = 0\.320 s"):
        trajectory_to_urscript(tr)
    tr = ur_traj(n=100)
    tr.q[40:, 0] += 0.1  # a 0.1 rad jump in 8 ms: 12.5 rad/s
    with pytest.raises(ValidationError, match="rad/s"):
        trajectory_to_urscript(tr)


def test_urscript_bad_options():
    tr = ur_traj(n=10)
    with pytest.raises(ParameterError):
        trajectory_to_urscript(tr, gain=50)
    with pytest.raises(ParameterError):
        trajectory_to_urscript(tr, gripper="pigeon")
    with pytest.raises(ParameterError):
        trajectory_to_urscript(tr, dt=1.0)


def test_csv_json_round_trip(ur_plan, tmp_path):
    paths = write_trajectories(ur_plan, tmp_path)
    assert sorted(p.name for p in paths) == [
        "left.csv", "left.csv-metadata.json", "left.json",
        "right.csv", "right.csv-metadata.json", "right.json",
    ]
    for arm, traj in ur_plan.arms.items():
        f = read_csv(tmp_path / f"{arm}.csv")
        assert f.columns == ["t", *traj.joint_names, "pen_down", "pen_name"]
        np.testing.assert_allclose(f.t, traj.t, atol=1e-6)  # already on the 8 ms grid
        np.testing.assert_allclose(f.q, traj.q, atol=1e-8)
        np.testing.assert_array_equal(f.pen_down, traj.pen)
        assert f.meta["dt"] == 0.008
        assert f.meta["arm"] == arm
        # the pen held, by name, from the segments' layers
        assert f.pen_name[0] == "cyan"
        assert f.pen_name[-1] == "magenta"
        js = json.loads((tmp_path / f"{arm}.json").read_text())
        assert js["arm"] == arm
        assert js["joint_names"] == traj.joint_names
        assert js["model"] == "ur5e"
        assert js["format_version"] == 2
        assert js["units"]["q"] == "rad"
        np.testing.assert_allclose(np.array(js["q"]), traj.q, atol=1e-8)
        assert [s["kind"] for s in js["segments"]] == ["travel", "draw", "toolchange"]
        assert [e["action"] for e in js["gripper"]] == ["open", "closed"]
        # the draw segment covers exactly the pen-down samples
        draw = js["segments"][1]
        assert np.all(np.array(js["pen_down"])[draw["i0"] : draw["i1"]] == 1)


def test_table_and_resample():
    tr = ur_traj(n=101, dt=0.01)
    cols, a = trajectory_table(tr, dt=0.025)
    assert cols[0] == "t"
    assert cols[-1] == "pen_down"
    assert a.shape == (41, 8)
    np.testing.assert_allclose(np.diff(a[:, 0]), 0.025)
    # through the samples' positions and velocities: the fixture's sine itself, to O(dt^2)
    phase = np.random.default_rng(0).uniform(0, 2 * np.pi, 6)
    ref = 0.6 * np.sin(0.8 * a[:, :1] + phase) + HOME
    np.testing.assert_allclose(a[:, 1:7], ref, atol=2e-5)
    r = resample(track(tr), 0.03)
    # every step is dt; the grid point after the last sample holds the last pose
    np.testing.assert_allclose(np.diff(r.t), 0.03)
    assert r.t[-1] == pytest.approx(1.02)
    np.testing.assert_allclose(r.q[-1], tr.q[-1], atol=1e-12)


def test_rosbag_round_trip(ur_plan, tmp_path):
    bag = write_rosbag(ur_plan, tmp_path / "plan_bag", max_points=150)
    assert (bag / "metadata.yaml").is_file()
    back = read_rosbag(bag)
    topic = {a: default_topic(a, "ur5e", 2) for a in ur_plan.arms}
    assert set(back) == set(topic.values())
    for arm, traj in ur_plan.arms.items():
        b = back[topic[arm]]
        assert b["joint_names"] == traj.joint_names
        assert b["messages"] == 1  # the sine never rests: one chunk, whatever max_points
        np.testing.assert_allclose(b["t"], traj.t, atol=1e-9)
        np.testing.assert_allclose(b["positions"], traj.q, atol=1e-9)
        np.testing.assert_allclose(b["velocities"], traj.qd, atol=1e-9)
    write_rosbag(ur_plan, bag)  # replacing an existing bag works
    assert read_rosbag(bag)[topic["left"]]["messages"] == 1


class FakeRTDE:
    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        def f(*args):
            self.calls.append((name, args))
            return len(self.calls) if name == "initPeriod" else None

        return f


def test_rtde_sequence_on_fake_interface():
    tr = ur_traj(n=400)
    fake = FakeRTDE()
    seen = []
    stats = stream_trajectory(tr, interface=fake, on_event=lambda e: seen.append(e["action"]))
    assert stats == {"samples": 400, "events": 2, "dt": pytest.approx(0.008)}
    names = [c[0] for c in fake.calls]
    assert names[0] == "moveJ"
    assert names[-2:] == ["servoStop", "stopScript"]
    servo = [c[1] for c in fake.calls if c[0] == "servoJ"]
    assert len(servo) == 400
    np.testing.assert_allclose(np.array([s[0] for s in servo]), tr.q)
    assert all(s[3] == pytest.approx(0.008) and s[4] == 0.1 and s[5] == 300 for s in servo)
    # each servoJ is wrapped by initPeriod / waitPeriod with the period's handle
    for k, name in enumerate(names):
        if name == "servoJ":
            assert names[k - 1] == "initPeriod"
            assert names[k + 1] == "waitPeriod"
    assert seen == ["open", "closed"]
    # the servo stream stops before each gripper event
    i_first_ev = next(k for k, n in enumerate(names) if n == "servoStop")
    n_before = names[:i_first_ev].count("servoJ")
    assert tr.t[n_before] == pytest.approx(2.4, abs=0.008)


def test_rtde_needs_event_handler_and_extra():
    tr = ur_traj(n=400)
    with pytest.raises(ParameterError, match="on_event"):
        stream_trajectory(tr, interface=FakeRTDE())
    try:
        import rtde_control  # noqa: F401
    except ImportError:
        tr.gripper = []
        with pytest.raises(TspBotError, match=r'pip install "tspbot\[rtde\]"'):
            stream_trajectory(tr, host="192.0.2.1")
    else:  # pragma: no cover - only where the extra is installed
        pytest.skip("ur_rtde is installed here")


def test_gripper_commands_in_time_order():
    tr = ur_traj(n=400)
    tr.gripper = [GripperEvent(2.4, "half"), GripperEvent(2.0, "open")]
    text = trajectory_to_urscript(tr, gripper="comment")
    lines = [line.strip() for line in text.splitlines() if "# gripper" in line]
    assert lines[0] == "# gripper at t = 2.000 s: Gripper open"
    assert "half" in lines[1]


def test_manual_pause_events_always_stop():
    tr = ur_traj(n=400)
    tr.events = [Event(1.0, 2.0, "pause", "change pen to cyan")]
    text = trajectory_to_urscript(tr, gripper="socket")
    assert 'popup("pause: change pen to cyan, then Continue."' in text
    assert text.count('tspbot_gripper("') == 2  # the gripper commands still go to the bridge


def test_urscript_holds_compress_waits():
    tr = ur_traj(n=400)
    tr.q = np.vstack([tr.q[:100], np.repeat(tr.q[100:101], 200, 0), tr.q[101:201]])  # waits 1.6 s
    tr.qd = np.vstack([tr.qd[:100], np.zeros((200, 6)), tr.qd[101:201]])
    tr.gripper = []
    # the sine stops dead at sample 100: beyond any acceleration limit, so the check is off
    text = trajectory_to_urscript(tr, gripper="comment", chunk=50, check=False)
    holds = [line.strip() for line in text.splitlines() if line.strip().startswith("tspbot_hold(")]
    # one run of 200 equal targets, cut where the toolchange segment's comment goes (sample 250)
    assert [int(h.rsplit(", ", 1)[1][:-1]) for h in holds] == [150, 50]
    np.testing.assert_allclose(servo_targets(text), tr.q, atol=5e-6)
    assert _blocks_balanced(text)
    # parts hold at most `chunk` commands
    parts = re.findall(r"def tspbot_left_part\d+\(\):\n(.*?)\n  end", text, re.DOTALL)
    assert all(len([x for x in p.splitlines() if "tspbot_" in x]) <= 50 for p in parts)
