"""Inside ``shared_streams()`` the exporters resample each arm once and write the same files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from export_fixtures import ur_traj
from plan_samples import motion_plan

from tspbot.export import _traj
from tspbot.export._traj import drop_shared, shared_streams
from tspbot.export.rosbag import write_goals, write_rosbag
from tspbot.export.trajectories import arm_stream, write_trajectories
from tspbot.export.urscript import write_urscript


@pytest.fixture
def plan():
    # sampled every 4 ms, so every 8 ms stream is a real resampling (ending on the 8 ms grid)
    return motion_plan({"left": ur_traj("left", n=401, dt=0.004, seed=1, prefix="left_"),
                        "right": ur_traj("right", n=401, dt=0.004, seed=2, prefix="right_")})


def _write_all(plan, out: Path) -> None:
    write_trajectories(plan, out / "trajectories", formats=("csv",))
    write_urscript(plan, out / "programs", dt=0.008)  # a plan's servo period (its own is not uniform)
    write_rosbag(plan, out / "rosbag2_plan")
    write_goals(plan, out / "ros2_goals")


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_shared_writers_resample_once_per_arm_and_write_the_same_bytes(plan, tmp_path, monkeypatch):
    calls = []
    real = _traj.resample
    monkeypatch.setattr(_traj, "resample", lambda tr, dt: calls.append(tr.arm) or real(tr, dt))
    _write_all(plan, tmp_path / "alone")
    alone = len(calls)
    calls.clear()
    with shared_streams():
        _write_all(plan, tmp_path / "shared")
    assert alone == 8  # four writers x two arms
    assert sorted(calls) == ["left", "right"]
    a, b = _files(tmp_path / "alone"), _files(tmp_path / "shared")
    assert len(a) >= 8
    assert a == b


def test_shared_tracks_are_read_only_copies_and_the_plan_stays_as_it_was(plan):
    traj = plan.arms["left"]
    with shared_streams():
        s1 = arm_stream(traj)
        s2 = arm_stream(traj)
        assert s1 is not s2
        assert s1.segments is not s2.segments
        assert np.array_equal(s1.q, s2.q)
        assert np.array_equal(s1.t, s2.t)
        with pytest.raises(ValueError, match="read-only"):
            s1.q[0, 0] = 1.0  # one writer cannot change another's stream
        s1.segments.clear()  # its own lists
        assert arm_stream(traj).segments == s2.segments
        assert traj.q.flags.writeable
        assert traj.t.flags.writeable
    after = arm_stream(traj)  # the block is over: nothing is kept
    assert after.q.flags.writeable
    assert np.array_equal(after.q, s2.q)


def test_nested_blocks_share_until_the_outermost_ends(plan):
    traj = plan.arms["right"]
    with shared_streams():
        with shared_streams():
            first = arm_stream(traj)
        assert not arm_stream(traj).q.flags.writeable  # still the shared one
        assert np.shares_memory(arm_stream(traj).q, first.q)
    assert not np.shares_memory(arm_stream(traj).q, first.q)


def test_a_dropped_kind_is_made_again(plan, monkeypatch):
    calls = []
    real = _traj.resample
    monkeypatch.setattr(_traj, "resample", lambda tr, dt: calls.append(tr.arm) or real(tr, dt))
    traj = plan.arms["left"]
    with shared_streams():
        first = arm_stream(traj)
        drop_shared("prepare")  # the rounded stream stays ...
        assert np.shares_memory(arm_stream(traj).q, first.q)
        assert len(calls) == 1
        _traj.prepare(traj, 0.008)  # ... the resampled track is made again
        assert len(calls) == 2
