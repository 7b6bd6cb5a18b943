"""Compact robot outputs (issue 26): streamed writers give the same files as the in-memory ones,
the block-wise resampling and limit checks give the same streams and verdicts as whole-array ones,
the bag's MCAP chunks are zstd-compressed and read back by rosbags, the CSV may be gzip-compressed,
and the goals are gzip-compressed JSON of exactly the uncompressed text."""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest
from export_fixtures import ur_traj
from plan_samples import motion_plan

from tspbot.errors import ValidationError
from tspbot.export import _traj, rosbag, trajectories
from tspbot.export.rosbag import goal_document, joint_trajectory_cdr, write_goals, write_rosbag
from tspbot.export.trajectories import (
    read_csv,
    read_plan_dir,
    trajectory_csv,
    write_trajectories,
)

MSG = "trajectory_msgs/msg/JointTrajectory"


@pytest.fixture
def long_plan():
    """Two UR5e arms sampled every 3 ms (so the 8 ms streams are resampled), 1,500 stream rows."""
    return motion_plan({"left": ur_traj("left", n=4001, dt=0.003, seed=1, prefix="left_"),
                        "right": ur_traj("right", n=4001, dt=0.003, seed=2, prefix="right_")})


@pytest.fixture
def rest_plan():
    """One UR5e arm making 6 rest-to-rest moves (cosine profiles, 0.6 s each) with 0.3 s holds
    between them, sampled every 3 ms: its streams split into several chunks at the holds."""
    from export_fixtures import HOME, UR
    from plan_samples import segment, trajectory

    dt, n, hold = 0.003, 201, 100
    s = (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    ds = np.sin(np.linspace(0, np.pi, n)) / 2 * np.pi / ((n - 1) * dt)
    q, qd = [HOME], [np.zeros(6)]
    for k in range(6):
        a, b = q[-1], q[-1] + 0.2 * np.sin(np.arange(6) + k)
        q += list(a + (b - a) * s[1:, None]) + [b] * hold
        qd += list((b - a) * ds[1:, None]) + [np.zeros(6)] * hold
    t = np.arange(len(q)) * dt
    tr = trajectory("left", "ur5e", UR, t, np.array(q), qd=np.array(qd),
                    pen=np.ones(len(q), np.int8), segments=[segment(t, "draw", 0.0, t[-1], 1, "k")])
    return motion_plan({"left": tr})


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


# --- CSV ---------------------------------------------------------------------------------------------


def test_streamed_csv_is_the_in_memory_csv(long_plan, tmp_path, monkeypatch):
    monkeypatch.setattr(trajectories, "_ROWS", 97)  # many blocks, none of them aligned to anything
    files = write_trajectories(long_plan, tmp_path / "s", formats=("csv",))
    for arm in ("left", "right"):
        text = trajectory_csv(long_plan.arms[arm])
        assert text.count("\n") > 1000
        assert (tmp_path / "s" / f"{arm}.csv").read_bytes() == text.encode("utf-8")
    monkeypatch.setattr(trajectories, "_ROWS", 1 << 20)  # one block
    again = write_trajectories(long_plan, tmp_path / "one", formats=("csv",))
    assert [p.read_bytes() for p in files] == [p.read_bytes() for p in again]


def test_gzip_csv_holds_the_csv_and_every_reader_takes_it(long_plan, tmp_path):
    plain = write_trajectories(long_plan, tmp_path / "plain" / "trajectories", formats=("csv",))
    gz = write_trajectories(long_plan, tmp_path / "gz" / "trajectories", formats=("csv.gz",))
    assert [p.name for p in gz] == ["left.csv.gz", "left.csv.gz-metadata.json",
                                    "right.csv.gz", "right.csv.gz-metadata.json"]
    assert gz[0].stat().st_size < plain[0].stat().st_size / 2
    assert gzip.decompress(gz[0].read_bytes()) == plain[0].read_bytes()
    # the sidecar names its own file; otherwise it is the plain CSV's
    side = json.loads(gz[1].read_text())
    assert side["url"] == "left.csv.gz"
    assert side["tspbot"] == json.loads(plain[1].read_text())["tspbot"]
    # numpy reads it as it is
    num = np.loadtxt(gz[0], delimiter=",", skiprows=1, usecols=range(8))
    f = read_csv(gz[0])
    np.testing.assert_array_equal(num[:, 0], f.t)
    np.testing.assert_array_equal(num[:, 1:7], f.q)
    ref = read_csv(plain[0])
    np.testing.assert_array_equal(f.q, ref.q)
    assert f.pen_name == ref.pen_name
    assert f.meta == ref.meta
    # the plan-directory reader (tspbot run, export rosbag) takes .csv.gz too
    back = read_plan_dir(tmp_path / "gz")
    assert sorted(back) == ["left", "right"]
    np.testing.assert_array_equal(back["left"].q, ref.q)
    # deterministic: no time or name in the gzip header
    again = write_trajectories(long_plan, tmp_path / "gz2", formats=("csv.gz",))
    assert again[0].read_bytes() == gz[0].read_bytes()


def test_blockwise_csv_reader_equals_one_block(long_plan, tmp_path, monkeypatch):
    write_trajectories(long_plan, tmp_path, formats=("csv",))
    whole = read_csv(tmp_path / "left.csv")
    monkeypatch.setattr(trajectories, "_ROWS", 97)  # the reader parses in blocks too
    f = read_csv(tmp_path / "left.csv")
    assert len(f.t) > 1000
    np.testing.assert_array_equal(f.t, whole.t)
    np.testing.assert_array_equal(f.q, whole.q)
    np.testing.assert_array_equal(f.pen_down, whole.pen_down)
    assert f.pen_name == whole.pen_name
    assert f.columns == whole.columns
    assert f.meta == whole.meta


def test_parquet_holds_the_csv_and_pyarrow_reads_it(long_plan, tmp_path, monkeypatch):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is the tspbot[parquet] extra")
    write_trajectories(long_plan, tmp_path / "csv" / "trajectories", formats=("csv",))
    monkeypatch.setattr(trajectories, "_ROWS", 61)  # several row groups
    files = write_trajectories(long_plan, tmp_path / "pq" / "trajectories", formats=("parquet",))
    assert [p.name for p in files] == ["left.parquet", "right.parquet"]
    for arm in ("left", "right"):
        ref = read_csv(tmp_path / "csv" / "trajectories" / f"{arm}.csv")
        table = pq.read_table(files[0 if arm == "left" else 1])  # the consumer's own reader
        assert table.column_names == ref.columns
        assert pq.ParquetFile(files[0]).metadata.num_row_groups > 1
        np.testing.assert_array_equal(table.column("t").to_numpy(), ref.t)
        for j, name in enumerate(ref.columns[1:-2]):
            np.testing.assert_array_equal(table.column(name).to_numpy(), ref.q[:, j])
        assert table.column("pen_name").to_pylist() == ref.pen_name
        assert table.column("pen_down").type == "int8"
        meta = json.loads(table.schema.metadata[b"tspbot"])
        assert meta["arm"] == arm
        assert meta == json.loads(
            (tmp_path / "csv" / "trajectories" / f"{arm}.csv-metadata.json").read_text())["tspbot"]
    back, csv_back = read_plan_dir(tmp_path / "pq"), read_plan_dir(tmp_path / "csv")
    assert sorted(back) == ["left", "right"]
    for arm in back:
        np.testing.assert_array_equal(back[arm].q, csv_back[arm].q)
        assert back[arm].segments == csv_back[arm].segments
        assert back[arm].events == csv_back[arm].events


def test_not_a_trajectory_parquet_is_a_clear_error(tmp_path):
    pa = pytest.importorskip("pyarrow", reason="pyarrow is the tspbot[parquet] extra")
    import pyarrow.parquet as pq

    from tspbot.errors import InputError

    pq.write_table(pa.table({"x": [1.0, 2.0]}), tmp_path / "x.parquet")
    with pytest.raises(InputError, match="not a tspbot trajectory Parquet"):
        trajectories.read_parquet(tmp_path / "x.parquet")
    (tmp_path / "bad.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(InputError, match="cannot read trajectory Parquet"):
        trajectories.read_parquet(tmp_path / "bad.parquet")


def test_csv_and_csv_gz_together_are_refused(long_plan, tmp_path):
    from tspbot.errors import ParameterError

    with pytest.raises(ParameterError, match=r"csv or as csv\.gz"):
        write_trajectories(long_plan, tmp_path, formats=("csv", "csv.gz"))
    assert not tmp_path.joinpath("left.csv").exists()


def test_corrupt_gzip_csv_is_a_clear_error(tmp_path):
    from tspbot.errors import InputError

    p = tmp_path / "arm.csv.gz"
    p.write_bytes(b"\x1f\x8b\x08\x00not gzip at all")
    with pytest.raises(InputError, match="cannot read trajectory CSV"):
        read_csv(p)


# --- block-wise resampling and limit checks ------------------------------------------------------------


def test_blockwise_resampling_equals_one_block(long_plan, monkeypatch):
    tr = _traj.track(long_plan.arms["left"])
    whole = _traj.resample(tr, 0.005)
    monkeypatch.setattr(_traj, "_BLOCK", 37)
    parts = _traj.resample(tr, 0.005)
    assert len(whole.t) > 2000
    for k in ("t", "q", "qd", "pen"):
        np.testing.assert_array_equal(getattr(parts, k), getattr(whole, k))


def _bumpy_track(n: int = 3000) -> _traj.Track:
    """A UR5e stream at 8 ms whose acceleration peaks at one sample, and a position 1e-6 beyond
    the upper limit of joint 3 at a later one."""
    tr = _traj.track(ur_traj("left", n=n, dt=0.008))
    q = tr.q.copy()
    q[1700, 2] += 5e-5  # a second difference of 2 * 5e-5 / 64e-6 s^2 = 1.6 rad/s^2 there
    tr.q = q
    tr.speed_scale = tr.accel_scale = 1.0
    return tr


@pytest.mark.parametrize("block", [5, 64, 1700, 1 << 20])
def test_blockwise_limit_check_matches_whole(block, monkeypatch):
    tr = _bumpy_track()
    ref = _traj.check_stream(tr)  # one block (the default is larger than the stream)
    monkeypatch.setattr(_traj, "_BLOCK", block)
    assert _traj.check_stream(tr) == ref
    assert ref["max_accel_ratio"] > 0.2
    tight = _traj.Track(**{**tr.__dict__, "amax": tr.amax * ref["max_accel_ratio"] / 1.5})
    with pytest.raises(ValidationError) as exc:
        _traj.check_stream(tight)
    monkeypatch.setattr(_traj, "_BLOCK", 1 << 20)
    with pytest.raises(ValidationError) as whole:
        _traj.check_stream(tight)
    assert str(exc.value) == str(whole.value)
    assert "t = 13.600 s" in str(exc.value)  # the bumped sample's time: 1700 * 8 ms
    over = _traj.Track(**{**tr.__dict__, "upper": tr.q.max(axis=0) - 1e-6})
    monkeypatch.setattr(_traj, "_BLOCK", block)
    with pytest.raises(ValidationError, match="beyond its upper limit") as pos:
        _traj.check_stream(over)
    first = int(np.argwhere(tr.q > over.upper + 1e-9)[0][0])
    assert f"t = {tr.t[first]:.3f} s" in str(pos.value)


# --- the bag -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("names", [[], ["a"], ["ab"], ["abc", "de"], ["A1", "A2", "A3"]])
@pytest.mark.parametrize("n", [0, 1, 3])
@pytest.mark.parametrize("dof", [1, 6, 7])
def test_cdr_encoder_is_byte_for_byte_rosbags(names, n, dof):
    ts = _typestore()
    T = ts.types
    rng = np.random.default_rng(dof * 10 + n)
    q, v = rng.normal(size=(n, dof)), rng.normal(size=(n, dof))
    t = np.sort(rng.uniform(0, 5000, n))
    e = np.empty(0)
    pts = []
    for i in range(n):
        ns = round(t[i] * 1e9)
        pts.append(T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=q[i].copy(), velocities=v[i].copy(), accelerations=e, effort=e,
            time_from_start=T["builtin_interfaces/msg/Duration"](sec=ns // 10**9, nanosec=ns % 10**9)))
    msg = T[MSG](header=T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
        joint_names=list(names), points=pts)
    assert joint_trajectory_cdr(list(names), t, q, v) == bytes(ts.serialize_cdr(msg, MSG))


def _bag_messages(bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        return sorted((c.topic, t, bytes(raw)) for c, t, raw in reader.messages())


def test_bag_chunks_are_zstd_and_read_back_the_same(long_plan, rest_plan, tmp_path):
    from rosbags.rosbag2.storage_mcap import McapReader

    a = _bag_messages(write_rosbag(rest_plan, tmp_path / "rp", max_points=300))
    b = _bag_messages(write_rosbag(rest_plan, tmp_path / "rq", max_points=300, compress=False))
    # chunks end at the holds
    assert a == b
    assert len(a) >= 3
    packed = write_rosbag(long_plan, tmp_path / "packed", max_points=300)
    plain = write_rosbag(long_plan, tmp_path / "plain", max_points=300, compress=False)
    # the same messages, decoded by rosbags' AnyReader from either bag
    a, b = _bag_messages(packed), _bag_messages(plain)
    # one per arm: the sine never rests
    assert a == b
    assert len(a) == 2
    ts = _typestore()
    for _, _, raw in a:
        assert len(ts.deserialize_cdr(raw, MSG).points) >= 2
    # zstd inside the MCAP chunks; metadata.yaml says no rosbag2 file/message compression
    r = McapReader(packed / "packed.mcap")
    r.open()
    try:
        assert r.chunks
        assert {c.compression for c in r.chunks} == {"zstd"}
    finally:
        r.close()
    meta = (packed / "metadata.yaml").read_text()
    assert "compression_mode: ''" in meta
    assert "compression_format: ''" in meta
    def size(d):
        return sum(p.stat().st_size for p in d.iterdir())
    assert size(packed) < size(plain)


def test_bag_from_precomputed_streams_is_identical(long_plan, tmp_path):
    """Writing from the plan and from its streams (as ``tspbot export rosbag`` does from the CSVs'
    tracks) gives the same messages: the streams are the same samples."""
    from tspbot.export.trajectories import arm_stream

    streams = [arm_stream(a) for a in long_plan.arms.values()]
    a = _bag_messages(write_rosbag(long_plan, tmp_path / "a"))
    b = _bag_messages(write_rosbag(streams, tmp_path / "b"))
    assert a == b


# --- goals -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["long_plan", "rest_plan"])
def test_streamed_goals_are_the_in_memory_document(which, request, tmp_path, monkeypatch):
    plan = request.getfixturevalue(which)
    monkeypatch.setattr(rosbag, "_GOAL_BLOCK", 7)  # a goal's points go out in many blocks
    gz = write_goals(plan, tmp_path / "gz", max_points=200)
    plain = write_goals(plan, tmp_path / "plain", max_points=200, compress=False)
    specs = rosbag._specs(plan, None, None)
    for spec, g, p in zip(specs, gz, plain, strict=True):
        doc = goal_document(rosbag._arm_out(spec, None, 200, True))
        assert len(doc["goals"]) == 1 if which == "long_plan" else len(doc["goals"]) >= 3
        text = p.read_text(encoding="utf-8")
        # the same numbers (9-decimal text parses back to the stream's rounded values exactly);
        # compared as booleans: pytest's diff of megabytes of JSON would take minutes
        same = json.loads(text) == doc
        assert same
        assert text.endswith("}\n")
        assert "NaN" not in text
        assert gzip.decompress(g.read_bytes()).decode("utf-8") == text
        assert g.stat().st_size < p.stat().st_size / 2


# --- the plan command --------------------------------------------------------------------------------


def test_plan_cli_writes_gzip_csv_that_run_and_export_read(drawing, tmp_path):
    from click.testing import CliRunner

    from tspbot.cli import main

    art = drawing.save(tmp_path / "art").parent
    out = tmp_path / "plan"
    r = CliRunner().invoke(main, ["plan", str(art), "--cell", "dual-ur5e", "-o", str(out),
                                  "--no-animation", "--csv-format", "csv.gz", "-q"])
    assert r.exit_code == 0, r.output
    traj = out / "trajectories"
    assert sorted(p.name for p in traj.iterdir()) == [
        "left.csv.gz", "left.csv.gz-metadata.json", "right.csv.gz", "right.csv.gz-metadata.json"]
    assert sorted(p.name for p in (out / "ros2_goals").iterdir()) == ["left.json.gz", "right.json.gz"]
    # the report links the files it lists, and each link resolves
    page = (out / "report.html").read_text()
    assert 'href="trajectories/left.csv.gz"' in page
    # tspbot run reads the compressed CSVs (a dry run on the simulated controller)
    r = CliRunner().invoke(main, ["run", str(out), "--dry-run", "-q"])
    assert r.exit_code == 0, r.output
    assert "done (dry run; servo period 8 ms)" in r.output, r.output
    # and so does the bag export from a plan directory
    bag = tmp_path / "again"
    r = CliRunner().invoke(main, ["export", "rosbag", str(out), "-o", str(bag)])
    assert r.exit_code == 0, r.output
    # every point of that bag is a row of the compressed CSV, at its time
    back = rosbag.read_rosbag(bag)
    for arm in ("left", "right"):
        f = read_csv(traj / f"{arm}.csv.gz")
        got = back[rosbag.default_topic(arm, "ur5e", 2)]
        k = np.searchsorted(f.t, got["t"] - 1e-7)
        assert len(got["t"]) > 100
        np.testing.assert_allclose(f.t[k], got["t"], atol=1e-6)
        np.testing.assert_array_equal(f.q[k], got["positions"])
