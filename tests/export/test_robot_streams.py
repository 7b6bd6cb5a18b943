"""Robot outputs read back by the tools that consume them (issue 19): trajectory CSVs on a uniform
grid, ROS 2 bags read with rosbags' AnyReader and rosbag2 Reader, FollowJointTrajectory goals,
URScript split into parts, the limit gate after resampling and rounding, and the RTDE streaming
loop in its dry run."""

from __future__ import annotations

import gzip
import json
from itertools import pairwise

import numpy as np
import pytest
from export_fixtures import HOME, UR
from plan_samples import motion_plan, segment, trajectory

from tspbot.errors import ParameterError, TspBotError, ValidationError
from tspbot.export.rosbag import default_topic, write_goals, write_rosbag
from tspbot.export.rtde import RunControl, run_plan
from tspbot.export.trajectories import read_csv, write_trajectories
from tspbot.export.urscript import urscript_parts, write_urscript
from tspbot.motion.trajectory import ArmTrajectory, Event, SyncPoint


@pytest.fixture(scope="module")
def real_plans():
    """A dual-UR5e plan (two arms, interlocks) and a mobile-iiwa plan from the real planner."""
    from tspbot.cell import load_cell, place
    from tspbot.drawing import Drawing, Layer, Pen, Stroke
    from tspbot.motion import plan_motion

    bz = np.array(
        [[[10, 10], [40, 0], [60, 40], [90, 20]], [[90, 20], [100, 15], [110, 40], [100, 60]]],
        float,
    )
    d = Drawing(120, 80, [
        Layer(Pen("cyan", "#00ffff", 0.8), [Stroke(bz[:, [0, 3]].reshape(-1, 2)[[0, 1, 3]], bz)]),
        Layer(Pen("yellow, light", "#ffff00", 0.8),
              [Stroke([[20, 70], [100, 70], [60, 30]], closed=True)]),
    ])
    out = {}
    for name in ("dual-ur5e", "mobile-iiwa"):
        cell = load_cell(name)
        out[name] = plan_motion(place(d, cell), cell)
    return out


def csv_of(plan, tmp_path, name="trajectories"):
    write_trajectories(plan, tmp_path / name, formats=("csv",))
    return {a: read_csv(tmp_path / name / f"{a}.csv") for a in plan.arms}


# --- CSV -----------------------------------------------------------------------------------------


def test_csv_is_uniform_with_units_and_pen_names(real_plans, tmp_path):
    for name, dt in (("dual-ur5e", 0.008), ("mobile-iiwa", 0.005)):
        plan = real_plans[name]
        files = csv_of(plan, tmp_path, name)
        for arm, f in files.items():
            traj = plan.arms[arm]
            assert f.columns == ["t", *traj.joint_names, "pen_down", "pen_name"]
            np.testing.assert_allclose(np.diff(f.t), dt, atol=1.5e-6)  # µs rounding only
            assert f.t[0] == traj.t[0]
            assert f.t[-1] == pytest.approx(traj.t[-1], abs=dt)
            side = json.loads((tmp_path / name / f"{arm}.csv-metadata.json").read_text())
            cols = side["tableSchema"]["columns"]
            assert [c["name"] for c in cols] == f.columns
            units = {c["name"]: c["unit"] for c in side["tspbot"]["columns"]}
            assert units["t"] == "s"
            assert {units[j] for j in traj.joint_names} == {"rad"}
            assert f.meta["dt"] == dt
            assert f.meta["holds"] == "written as samples"
            # pen_down is the contact flag; the pen is a name, the segment's layer
            assert set(np.unique(f.pen_down)) == {0, 1}
            layers = {s.layer for s in traj.segments if s.layer}
            assert set(f.pen_name) - {""} == layers
            drawing = f.pen_down == 1
            assert all(p in layers for p in np.array(f.pen_name)[drawing])
            # the positions are those of the plan at its samples, to the interpolant's accuracy
            k = np.searchsorted(f.t, traj.t[::50] - 1e-9)
            on = np.abs(f.t[np.minimum(k, len(f.t) - 1)] - traj.t[::50]) < 1e-6
            np.testing.assert_allclose(f.q[k[on]], traj.q[::50][on], atol=1e-6)


def test_csv_reader_refuses_the_old_format(tmp_path):
    p = tmp_path / "left.csv"
    p.write_text("t,a,b,pen\n0,0,0,1\n")
    with pytest.raises(TspBotError, match="pen_down, pen_name"):
        read_csv(p)


# --- ROS 2 bag -----------------------------------------------------------------------------------


def _bag_points_anyreader(bag):
    from rosbags.highlevel import AnyReader

    out = {}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections
                 if c.msgtype == "trajectory_msgs/msg/JointTrajectory"]
        for conn, stamp_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            # start on receipt
            assert msg.header.stamp.sec == 0
            assert msg.header.stamp.nanosec == 0
            t = [stamp_ns * 1e-9 + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                 for p in msg.points]
            out.setdefault(conn.topic, []).append(
                (list(msg.joint_names), np.array(t), np.array([p.positions for p in msg.points]),
                 np.array([p.velocities for p in msg.points])))
    return out


def _bag_points_rosbag2(bag):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    with Reader(bag) as reader:
        for conn, stamp_ns, raw in reader.messages():
            if conn.msgtype != "trajectory_msgs/msg/JointTrajectory":
                continue
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            t = [stamp_ns * 1e-9 + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                 for p in msg.points]
            out.setdefault(conn.topic, []).append(
                (np.array(t), np.array([p.positions for p in msg.points])))
    return out


def _check_against_csv(t, q, f):
    """Every bag point is a CSV row (1e-6 s, 1e-6 rad); rows it leaves out are inner hold rows."""
    dt = f.meta["dt"]
    k = np.rint((t - f.t[0]) / dt).astype(int)
    assert np.all((k >= 0) & (k < len(f.t)))
    np.testing.assert_allclose(t, f.t[k], atol=1e-6, rtol=0)
    np.testing.assert_allclose(q, f.q[k], atol=1e-6, rtol=0)
    missing = np.setdiff1d(np.arange(len(f.t)), k)
    assert np.all(f.q[missing] == f.q[missing - 1])  # held, as the controller interpolates


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_read_back_by_both_readers_matches_the_csv(real_plans, tmp_path, storage):
    plan = real_plans["dual-ur5e"]
    files = csv_of(plan, tmp_path)
    bag = write_rosbag(plan, tmp_path / "rosbag2_plan", storage=storage, max_points=800)
    meta = (bag / "metadata.yaml").read_text()
    assert f"storage_identifier: {storage}" in meta
    assert "version: 8" in meta
    assert sorted(p.suffix for p in bag.iterdir()) == sorted([".yaml", f".{storage[:4]}"
                                                              if storage == "mcap" else ".db3"])
    any_ = _bag_points_anyreader(bag)
    r2 = _bag_points_rosbag2(bag)
    assert set(any_) == set(r2) == {default_topic(a, "ur5e", 2) for a in plan.arms}
    for arm, f in files.items():
        chunks = any_[default_topic(arm, "ur5e", 2)]
        assert len(chunks) > 2  # chunks end at rests and sync points
        for (names, t, q, v), (t2, q2) in zip(chunks, r2[default_topic(arm, "ur5e", 2)], strict=True):
            assert names == f.joint_names
            np.testing.assert_array_equal(t, t2)
            np.testing.assert_array_equal(q, q2)
            assert np.all(np.diff(t) > 0)
            assert np.all(np.abs(v[-1]) <= 1e-6)  # every chunk ends at rest
        # each chunk starts from the previous one's end state, at time_from_start 0
        for (_, ta, qa, _), (_, tb, qb, _) in pairwise(chunks):
            assert tb[0] == pytest.approx(ta[-1], abs=1e-9)
            assert np.array_equal(qb[0], qa[-1])
        t = np.concatenate([c[1] for c in chunks])
        q = np.concatenate([c[2] for c in chunks])
        first = np.concatenate([[True], np.diff(t) > 1e-7])  # the shared boundary points once
        _check_against_csv(t[first], q[first], f)
        assert t[-1] == pytest.approx(f.t[-1], abs=1e-9)


def test_iiwa_bag_uses_lbr_stack_names(real_plans, tmp_path):
    plan = real_plans["mobile-iiwa"]
    files = csv_of(plan, tmp_path)
    back = _bag_points_anyreader(write_rosbag(plan, tmp_path / "bag"))
    assert list(back) == ["/lbr/joint_trajectory_controller/joint_trajectory"]
    chunks = back["/lbr/joint_trajectory_controller/joint_trajectory"]
    assert chunks[0][0] == ["A1", "A2", "A3", "A4", "A5", "A6", "A7"]
    t = np.concatenate([c[1] for c in chunks])
    q = np.concatenate([c[2] for c in chunks])
    first = np.concatenate([[True], np.diff(t) > 1e-7])
    _check_against_csv(t[first], q[first], files["arm"])


def test_topics_are_configurable_and_checked(real_plans, tmp_path):
    plan = real_plans["dual-ur5e"]
    one = motion_plan({"left": plan.arms["left"]})
    assert list(_bag_points_anyreader(write_rosbag(one, tmp_path / "a"))) == [
        "/scaled_joint_trajectory_controller/joint_trajectory"]
    topics = {"left": "/ur_left/scaled_joint_trajectory_controller/joint_trajectory",
              "right": "/ur_right/scaled_joint_trajectory_controller/joint_trajectory"}
    assert set(_bag_points_anyreader(write_rosbag(plan, tmp_path / "b", topics=topics))) == set(
        topics.values())
    with pytest.raises(ParameterError, match="topic name"):
        write_rosbag(plan, tmp_path / "c", topics={"left": "left arm"})
    with pytest.raises(ParameterError, match="storage"):
        write_rosbag(plan, tmp_path / "d", storage="bag")


def test_base_moves_are_pose_stamped_messages(tmp_path):
    from rosbags.highlevel import AnyReader
    from scipy.spatial.transform import Rotation

    n = 200
    t = np.arange(n) * 0.005
    q = np.zeros((n, 7))
    names = [f"lbr_A{i}" for i in range(1, 8)]
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[1, :3, :3] = Rotation.from_euler("z", 0.7).as_matrix()
    poses[1, :3, 3] = [1.5, -0.25, 0.0]
    tr = trajectory("arm", "iiwa7", names, t, q, segments=[segment(t, "base_move", 0.0, t[-1])],
                    base_poses=poses, events=[Event(0.4, 0.9, "base_move", "drive to region 1", 1)])
    bag = write_rosbag(motion_plan({"arm": tr}), tmp_path / "bag", check=False)
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/goal_pose"]
        assert [c.msgtype for c in conns] == ["geometry_msgs/msg/PoseStamped"]
        got = [(ts * 1e-9, reader.deserialize(raw, c.msgtype))
               for c, ts, raw in reader.messages(connections=conns)]
    assert [round(ts, 9) for ts, _ in got] == [0.0, 0.4]
    for (_, msg), pose in zip(got, poses, strict=True):
        assert msg.header.frame_id == "map"
        p, o = msg.pose.position, msg.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], pose[:3, 3])
        np.testing.assert_allclose(Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix(),
                                   pose[:3, :3], atol=1e-12)


def test_goals_are_the_bag_chunks_as_follow_joint_trajectory(real_plans, tmp_path):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plan = real_plans["dual-ur5e"]
    paths = write_goals(plan, tmp_path / "goals", max_points=800)
    plain = write_goals(plan, tmp_path / "plain", max_points=800, compress=False)
    assert [p.name for p in paths] == [p.name + ".gz" for p in plain]
    bag = _bag_points_anyreader(write_rosbag(plan, tmp_path / "bag", max_points=800))
    for p, u in zip(paths, plain, strict=True):
        with gzip.open(p, "rt", encoding="utf-8") as fh:
            text = fh.read()
        assert text == u.read_text(encoding="utf-8")  # the .json.gz holds the .json, nothing else
        doc = json.loads(text)
        arm = doc["arm"]
        assert doc["action"] == f"/{arm}/scaled_joint_trajectory_controller/follow_joint_trajectory"
        assert doc["action_type"] == "control_msgs/action/FollowJointTrajectory"
        chunks = bag[default_topic(arm, "ur5e", 2)]
        assert len(doc["goals"]) == len(chunks)
        waits = [g["sync"]["index"] for g in doc["goals"] if g["sync"]]
        assert waits == [sp.index for sp in plan.arms[arm].syncs]  # a chunk ends at each sync
        for g, (_, t, q, _) in zip(doc["goals"], chunks, strict=True):
            tj = g["goal"]["trajectory"]
            # the trajectory is a valid trajectory_msgs/JointTrajectory for the real serializer
            D = ts.types["builtin_interfaces/msg/Duration"]
            pts = [ts.types["trajectory_msgs/msg/JointTrajectoryPoint"](
                positions=np.array(x["positions"]), velocities=np.array(x["velocities"]),
                accelerations=np.empty(0), effort=np.empty(0), time_from_start=D(**x["time_from_start"]))
                for x in tj["points"]]
            msg = ts.types["trajectory_msgs/msg/JointTrajectory"](
                header=ts.types["std_msgs/msg/Header"](
                    stamp=ts.types["builtin_interfaces/msg/Time"](**tj["header"]["stamp"]),
                    frame_id=""),
                joint_names=tj["joint_names"], points=pts)
            back = ts.deserialize_cdr(ts.serialize_cdr(msg, "trajectory_msgs/msg/JointTrajectory"),
                                      "trajectory_msgs/msg/JointTrajectory")
            tg = g["t0_s"] + np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                                       for p in back.points])
            np.testing.assert_allclose(tg, t, atol=1e-9)
            np.testing.assert_array_equal(np.array([p.positions for p in back.points]), q)


# --- the limit gate after resampling and rounding ---------------------------------------------------


def rest_to_rest(moves: int = 8, n: int = 150, hold: int = 40, amp: float = 0.3) -> ArmTrajectory:
    """UR5e moves from rest to rest (cosine profiles, peak acceleration amp * (pi / T)^2 / 2) with
    holds between them, at 8 ms."""
    dt = 0.008
    th = np.linspace(0, np.pi, n)
    s = (1 - np.cos(th)) / 2
    ds = np.sin(th) / 2 * np.pi / ((n - 1) * dt)  # ds/dt
    q, qd = [HOME], [np.zeros(6)]
    for k in range(moves):
        a = q[-1]
        b = a + amp * np.sin(np.arange(6) + k)
        q += list(a + (b - a) * s[1:, None]) + [b] * hold
        qd += list((b - a) * ds[1:, None]) + [np.zeros(6)] * hold
    q = np.array(q)
    t = np.arange(len(q)) * dt
    return trajectory("left", "ur5e", UR, t, q, qd=np.array(qd), pen=np.ones(len(q), np.int8),
                      segments=[segment(t, "draw", 0.0, t[-1], 1, "black")])


def test_rounding_that_breaks_the_acceleration_limit_is_refused(tmp_path):
    tr = rest_to_rest()  # peak 0.3 * (pi / 1.19 s)^2 / 2: about 1 rad/s^2, limit 5
    urscript_parts(tr, decimals=7)
    write_trajectories(motion_plan({"left": tr}), tmp_path)
    # 3 decimals: steps of 1 mrad, second differences up to 2e-3 / 8 ms^2 = 31 rad/s^2
    with pytest.raises(ValidationError, match=r"rounded to 3 decimals.*acceleration"):
        urscript_parts(tr, decimals=3)


def test_every_exporter_refuses_a_stream_beyond_the_limits(tmp_path):
    # peaks of 0.5 * pi / (2 * 0.47 s) = 1.7 rad/s (limit pi) and 0.5 * (pi / 0.47 s)^2 / 2
    # = 11 rad/s^2 (limit 5)
    tr = rest_to_rest(amp=0.5, n=60)
    plan = motion_plan({"left": tr})
    for write in (lambda: write_trajectories(plan, tmp_path / "t"),
                  lambda: write_rosbag(plan, tmp_path / "b"),
                  lambda: write_goals(plan, tmp_path / "g"),
                  lambda: write_urscript(plan, tmp_path / "u")):
        with pytest.raises(ValidationError, match=r"acceleration .* beyond the plan's limit 5\.000"):
            write()
    assert not any((tmp_path / d).exists() for d in "tbgu")


# --- URScript parts ----------------------------------------------------------------------------------


def _targets(text: str) -> list[str]:
    import re

    out = []
    for line in text.splitlines():
        m = re.match(r"^\s*tspbot_(s|hold)\((\[[^\]]*\])(?:, (\d+))?\)$", line)
        if m:
            out += [m.group(2)] * (int(m.group(3)) if m.group(1) == "hold" else 1)
    return out


def test_parts_start_where_the_last_ended(tmp_path):
    tr = rest_to_rest()
    whole = _targets(urscript_parts(tr, max_commands=None)[0])
    parts = urscript_parts(tr, max_commands=400)
    assert len(parts) >= 3
    tg = [_targets(p) for p in parts]
    for (a, b), text in zip(pairwise(tg), parts[1:], strict=True):
        assert b[0] == a[-1]  # the boundary target, at rest, streamed by both
        assert "get_actual_joint_positions()" in text
        assert "halt" in text
    joined = tg[0] + [x for b in tg[1:] for x in b[1:]]
    assert joined == whole
    for p in parts:  # each under the limit: holds count once
        assert sum(1 for x in p.splitlines() if x.strip().startswith(("tspbot_s(", "tspbot_hold("))
                   ) <= 400
    paths = write_urscript(motion_plan({"left": tr}), tmp_path, max_commands=400)
    run = (tmp_path / "RUN.txt").read_text()
    order = [x.split(". ", 1)[1] for x in run.splitlines() if x.strip()[:1].isdigit()]
    assert order == [p.name for p in paths if p.suffix == ".script"]
    assert [(tmp_path / f).read_text() for f in order] == parts


def test_a_motion_too_long_for_a_part_is_refused_or_reported(tmp_path):
    tr = rest_to_rest(moves=2, n=600)
    with pytest.raises(ParameterError, match=r"without rest.*tspbot run"):
        urscript_parts(tr, max_commands=300)
    paths = write_urscript(motion_plan({"left": tr}), tmp_path, max_commands=300, skip_unsplittable=True)
    assert [p.name for p in paths] == ["RUN.txt"]
    assert "no programs written" in paths[0].read_text()


# --- RTDE streaming: the dry run ---------------------------------------------------------------------


def test_dry_run_reproduces_the_plan_timing(real_plans, tmp_path):
    plan = real_plans["dual-ur5e"]
    files = csv_of(plan, tmp_path)
    seen = []
    res = run_plan(tmp_path, dry_run=True, on_progress=seen.append, progress_every_s=5.0)
    assert res.state == "done"
    assert res.dt == 0.008
    for arm, f in files.items():
        sent = res.sent[arm]
        assert res.samples[arm] == len(sent) == len(f.t)
        t_sent = np.array([s[0] for s in sent])
        # each target goes out within one servo period of its plan time (here: at it)
        assert np.max(np.abs(t_sent - (f.t - f.t[0]))) <= res.dt
        np.testing.assert_array_equal(np.array([s[1] for s in sent]), f.q)
        assert res.waited_s[arm] == 0.0  # the nominal plan never waits at an interlock
    assert seen[-1] == {"t": pytest.approx(files["left"].t[-1]), "total": seen[-1]["total"],
                        "eta": 0.0, "state": "done"}
    assert [round(p["eta"], 6) for p in seen] == [round(p["total"] - p["t"], 6) for p in seen]


def test_dry_run_holds_an_arm_at_its_interlock(tmp_path):
    # right's sync 1 (nominally at 1.4 s, at rest) waits for left's sync 1, passed at 2.9 s
    left, right = rest_to_rest(moves=3), rest_to_rest(moves=3)
    right.arm = "right"
    left.syncs = [SyncPoint(2.9, 0, 1, "right", 0)]
    right.syncs = [SyncPoint(1.4, 0, 1, "left", 1)]
    write_trajectories(motion_plan({"left": left, "right": right}), tmp_path / "trajectories",
                       formats=("csv",))
    f = read_csv(tmp_path / "trajectories" / "right.csv")
    k_left, k_right = int(2.9 / 0.008 + 1e-9), int(1.4 / 0.008 + 1e-9)  # samples at or before
    res = run_plan(tmp_path, dry_run=True)
    assert res.waited_s["left"] == 0.0
    assert res.waited_s["right"] == pytest.approx((k_left - k_right) * 0.008, abs=1e-9)
    t_right = np.array([s[0] for s in res.sent["right"]])
    q_right = np.array([s[1] for s in res.sent["right"]])
    # right holds its sync pose until left has passed, then goes on with its next sample
    np.testing.assert_array_equal(q_right[k_right : k_left + 1], f.q[[k_right] * (k_left - k_right + 1)])
    assert t_right[k_left + 1] == pytest.approx((k_left + 1) * 0.008)
    np.testing.assert_array_equal(q_right[k_left + 1], f.q[k_right + 1])
    assert res.samples["right"] == len(f.t) == len(q_right) - (k_left - k_right)
    assert res.end_s["right"] == pytest.approx(res.end_s["left"] + res.waited_s["right"], abs=1e-9)
    # left, done first, is kept at its last pose until right has finished
    q_left = np.array([s[1] for s in res.sent["left"]])
    assert len(q_left) == len(q_right)
    assert np.all(q_left[res.samples["left"] :] == q_left[-1])


def test_dry_run_pause_resume_and_stop_at_rest(tmp_path):
    write_trajectories(motion_plan({"left": rest_to_rest()}), tmp_path / "trajectories",
                       formats=("csv",))
    csv_q = read_csv(tmp_path / "trajectories" / "left.csv").q
    control = RunControl()
    states = []

    def progress(p):
        states.append(p["state"])
        if p["t"] >= 0.5 and len(states) < 30:
            control.pause()
        elif len(states) >= 30:
            control.resume()

    res = run_plan(tmp_path, dry_run=True, control=control, on_progress=progress,
                   progress_every_s=0.05)
    assert res.state == "done"
    assert res.paused_s > 0.1
    assert "paused" in states
    sent = np.array([s[1] for s in res.sent["left"]])
    # the stream is the CSV with repeats inserted only where the arm stood still
    j = inserted = 0
    for x in sent:
        if j < len(csv_q) and np.array_equal(x, csv_q[j]):
            j += 1
        else:
            assert j >= 2
            assert np.array_equal(x, csv_q[j - 1])
            assert np.array_equal(x, csv_q[j - 2])
            inserted += 1
    assert j == len(csv_q)
    assert inserted == round(res.paused_s / res.dt)
    control = RunControl()
    control.stop()
    res = run_plan(tmp_path, dry_run=True, control=control)
    # stopped at the first rest: the end of the first move (149) and its first hold sample
    assert res.state == "stopped"
    assert res.samples["left"] == 151
    np.testing.assert_array_equal(res.sent["left"][-1][1], csv_q[149])


def test_run_needs_ur_rtde_and_both_interlocked_arms(real_plans, tmp_path):
    csv_of(real_plans["dual-ur5e"], tmp_path)
    with pytest.raises(ParameterError, match="--arm right=HOST"):
        run_plan(tmp_path, {"left": "192.0.2.1"})
    with pytest.raises(ParameterError, match="no arm 'middle'"):
        run_plan(tmp_path, {"middle": "192.0.2.1"})
    try:
        import rtde_control  # noqa: F401
    except ImportError:
        with pytest.raises(TspBotError, match=r'pip install "tspbot\[rtde\]"'):
            run_plan(tmp_path, {"left": "192.0.2.1", "right": "192.0.2.2"})
    else:  # pragma: no cover - only where the extra is installed
        pytest.skip("ur_rtde is installed here")


def test_cli_run_dry_run(real_plans, tmp_path):
    from click.testing import CliRunner

    from tspbot.cli import main

    csv_of(real_plans["dual-ur5e"], tmp_path)
    r = CliRunner().invoke(main, ["run", str(tmp_path), "--dry-run", "-q"])
    assert r.exit_code == 0, r.output
    assert "done (dry run; servo period 8 ms)" in r.output
    assert "left" in r.output
    r = CliRunner().invoke(main, ["run", str(tmp_path), "--arm", "left"])
    assert r.exit_code == 2
    assert "NAME=HOST" in r.output


def test_cli_export_rosbag_from_a_plan_dir(real_plans, tmp_path):
    from click.testing import CliRunner

    from tspbot.cli import main

    files = csv_of(real_plans["mobile-iiwa"], tmp_path)
    bag = tmp_path / "again"
    r = CliRunner().invoke(main, ["export", "rosbag", str(tmp_path), "-o", str(bag),
                                  "--storage", "sqlite3", "--goals", str(tmp_path / "goals")])
    assert r.exit_code == 0, r.output
    assert "storage_identifier: sqlite3" in (bag / "metadata.yaml").read_text()
    chunks = _bag_points_rosbag2(bag)["/lbr/joint_trajectory_controller/joint_trajectory"]
    t = np.concatenate([c[0] for c in chunks])
    q = np.concatenate([c[1] for c in chunks])
    first = np.concatenate([[True], np.diff(t) > 1e-7])
    _check_against_csv(t[first], q[first], files["arm"])
    assert (tmp_path / "goals" / "arm.json.gz").is_file()


class _RecordingRTDE:
    """Records the ``RTDEControlInterface`` calls ``run_plan`` makes on a real controller."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        def f(*args):
            self.calls.append((name, args))
            return len(self.calls) if name == "initPeriod" else True

        return f


def test_run_sends_the_ur_rtde_servo_sequence(tmp_path):
    tr = rest_to_rest(moves=2)
    write_trajectories(motion_plan({"left": tr}), tmp_path / "trajectories", formats=("csv",))
    f = read_csv(tmp_path / "trajectories" / "left.csv")
    rt = _RecordingRTDE()
    res = run_plan(tmp_path, interfaces={"left": rt}, lookahead_time=0.05, gain=500)
    names = [c[0] for c in rt.calls]
    assert names[0] == "moveJ"
    assert names[-2:] == ["servoStop", "stopScript"]
    assert names[1:-2] == ["initPeriod", "servoJ", "waitPeriod"] * len(f.t)
    servo = [c[1] for c in rt.calls if c[0] == "servoJ"]
    np.testing.assert_array_equal(np.array([s[0] for s in servo]), f.q)
    assert {s[3:] for s in servo} == {(0.008, 0.05, 500)}  # dt, look-ahead, gain
    waits = [c[1][0] for c in rt.calls if c[0] == "waitPeriod"]
    inits = [k + 1 for k, c in enumerate(rt.calls) if c[0] == "initPeriod"]
    assert waits == inits  # each period waits from its own start
    assert res.state == "done"
    assert res.sent == {}


def test_runs_cut_for_the_pendant_give_parts_that_end_at_rest():
    """A long stroke cannot be split into pendant parts; cut into runs (plan --max-run), it can, and
    each part ends where the planned motion stops (between two runs)."""
    from tspbot.cell import load_cell
    from tspbot.drawing import Drawing, Layer, Pen, Stroke
    from tspbot.pipeline import plan_drawing

    from tspbot.path import optimize_path

    t = np.linspace(0, 20 * np.pi, 2400)  # a smooth spiral of 10 turns: the arm never stops on it
    r = 8 + 27 * t / t[-1]
    res = optimize_path(np.column_stack([60 + r * np.cos(t), 40 + r * np.sin(t)]), closed=False)
    d = Drawing(120, 80, [Layer(Pen("black", "#000000", 0.5), [Stroke(res.points, res.beziers)])])
    cell = load_cell("dual-ur5e")
    whole = plan_drawing(d, cell, simulate=False)
    arm = next(a for a, tr in whole.motion.arms.items() if any(s.kind == "draw" for s in tr.segments))
    with pytest.raises(ParameterError, match="without rest"):
        urscript_parts(whole.motion.arms[arm], max_commands=600)
    cut = plan_drawing(d, cell, simulate=False, max_run_mm=150.0)
    kinds = [[sg.kind for sg in p.motion.arms[arm].segments] for p in (whole, cut)]
    assert kinds[1].count("draw") > kinds[0].count("draw")  # one segment per run ...
    assert kinds[1].count("lift") == kinds[0].count("lift")  # ... and the pen stays down between them
    parts = urscript_parts(cut.motion.arms[arm], max_commands=600)
    assert len(parts) >= 2
    tg = [_targets(p) for p in parts]
    for a, b in pairwise(tg):
        assert b[0] == a[-1]
    tr = cut.motion.arms[arm]
    vmax = np.abs(tr.qd).max()
    for p in tg[:-1]:  # the boundary is a stop: the plan's speed there is within one period's decel
        k = int(np.argmin(np.abs(tr.q - np.asarray(json.loads(p[-1]))).max(axis=1)))
        assert np.abs(tr.qd[k]).max() < 0.05 * vmax


def test_chunk_masks_in_blocks_give_the_same_chunks(monkeypatch):
    """arm_chunks computes its rest / hold masks block by block (a mural's whole-stream temporaries
    would add to the writer's peak): tiny blocks, so that holds and rests straddle block edges, must
    give exactly the chunks of one block."""
    from dataclasses import fields

    from tspbot.export import rosbag
    from tspbot.export._traj import Track

    rng = np.random.default_rng(7)
    for trial in range(12):
        n = int(rng.integers(50, 4000))
        q = np.cumsum(rng.normal(size=(n, 6)) * (rng.random((n, 1)) < 0.8), axis=0) * 1e-3
        for _ in range(int(rng.integers(1, 12))):  # holds: the arm at rest for a while
            a = int(rng.integers(0, n))
            q[a:a + int(rng.integers(2, 300))] = q[a]
        t = np.arange(n) * 0.008
        syncs = [{"t": float(x)} for x in np.sort(rng.uniform(0, t[-1], int(rng.integers(0, 4))))]
        given = {"t": t, "q": q, "qd": np.gradient(q, t, axis=0), "syncs": syncs}
        tr = Track(**{f.name: given.get(f.name, [] if f.name in ("joint_names", "segments", "events", "base")
                                        else None) for f in fields(Track)})
        max_points = int(rng.choice([2, 40, 500]))
        monkeypatch.setattr(rosbag, "_MASK_BLOCK", 1 << 30)
        whole = rosbag.arm_chunks(tr, max_points)
        monkeypatch.setattr(rosbag, "_MASK_BLOCK", int(rng.integers(1, 9)))
        blocks = rosbag.arm_chunks(tr, max_points)
        assert len(whole) > 1, trial
        assert [(c.i0, c.i1, c.t0, c.keep.tolist(), c.sync) for c in whole] == \
            [(c.i0, c.i1, c.t0, c.keep.tolist(), c.sync) for c in blocks], trial
