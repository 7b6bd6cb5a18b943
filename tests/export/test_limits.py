"""The limit gate before any robot output: limits come from the robot model, and a limit that is not
known refuses the export instead of being skipped (issue 23)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from export_fixtures import UR, ur_traj
from plan_samples import motion_plan

from tspbot import robot
from tspbot.errors import InputError, ValidationError
from tspbot.export._traj import LIMIT_NAMES, check_limits, check_stream, reorder_ur, track
from tspbot.export.rosbag import write_goals, write_rosbag
from tspbot.export.rtde import stream_trajectory
from tspbot.export.trajectories import read_plan_dir, write_trajectories
from tspbot.export.urscript import trajectory_to_urscript, write_urscript


@pytest.mark.parametrize("name", ["ur5e", "iiwa7"])
def test_limits_are_the_robot_models(name):
    model = robot.load(name)
    tr = dataclasses.replace(ur_traj(), model=name)
    if model.dof != 6:
        n = len(tr.t)
        tr = dataclasses.replace(tr, joint_names=list(model.joint_names), q=np.zeros((n, 7)),
                                 qd=np.zeros((n, 7)))
    got = track(tr)
    for k in LIMIT_NAMES:
        np.testing.assert_array_equal(getattr(got, k), getattr(model, k))


def _exporters(plan, tmp_path):
    traj = next(iter(plan.arms.values()))
    return {
        "csv/json": lambda: write_trajectories(plan, tmp_path / "t"),
        "rosbag": lambda: write_rosbag(plan, tmp_path / "b"),
        "goals": lambda: write_goals(plan, tmp_path / "g"),
        "urscript": lambda: write_urscript(plan, tmp_path / "u"),
        "urscript text": lambda: trajectory_to_urscript(traj),
        "rtde": lambda: stream_trajectory(traj, interface=object(), on_event=print),
    }


@pytest.mark.parametrize("model", ["ur5e-custom", "ur10", "scara"])
def test_a_model_tspbot_does_not_know_is_refused(model, tmp_path):
    # before: "ur5e-custom" was checked against hard-coded UR5e limits, the others not at all
    plan = motion_plan({"left": dataclasses.replace(ur_traj(), model=model)})
    for what, write in _exporters(plan, tmp_path).items():
        with pytest.raises(InputError, match=rf"unknown robot '{model}'.*joint limits"):
            write()
        assert not any(tmp_path.iterdir()), what


def test_a_model_object_without_limits_is_refused():
    class Toy:  # FK only, as the sim tests' SCARA arm
        name = "toy"

        def fk(self, q):
            return np.broadcast_to(np.eye(4), (len(q), 4, 4))

    with pytest.raises(InputError, match="joint limits are unknown"):
        track(dataclasses.replace(ur_traj(), model=Toy()))


@pytest.mark.parametrize("limit", ["lower_rad", "upper_rad", "vmax_rad_s", "amax_rad_s2"])
def test_a_plan_directory_without_a_limit_is_refused(limit, tmp_path):
    write_trajectories(motion_plan({"left": ur_traj()}), tmp_path / "trajectories", formats=("csv",))
    side = tmp_path / "trajectories" / "left.csv-metadata.json"
    meta = json.loads(side.read_text())
    meta["tspbot"]["limits"][limit] = None
    side.write_text(json.dumps(meta))
    tracks = list(read_plan_dir(tmp_path).values())
    with pytest.raises(ValidationError, match=rf"the {limit.split('_')[0]} joint limit\(s\).* unknown"):
        write_rosbag(tracks, tmp_path / "bag", dt="plan")
    assert not (tmp_path / "bag").exists()


def test_limits_of_the_wrong_length_are_refused():
    tr = track(ur_traj())
    for k in LIMIT_NAMES:
        short = dataclasses.replace(tr, **{k: getattr(tr, k)[:5]})
        with pytest.raises(ValidationError, match=rf"5 {k} joint limits for 6 joints"):
            check_stream(short)
        with pytest.raises(ValidationError, match=rf"5 {k} joint limits for 6 joints"):
            check_limits(short)


def test_controller_order_moves_every_limit_with_its_joint():
    tr = track(ur_traj())
    perm = [2, 0, 1, 5, 4, 3]
    tr.joint_names = [UR[k] for k in perm]
    tr.q, tr.qd = tr.q[:, perm], tr.qd[:, perm]
    for k in LIMIT_NAMES:
        setattr(tr, k, np.arange(6.0)[perm] + 10 * (1 + LIMIT_NAMES.index(k)))
    out = reorder_ur(tr)
    assert out.joint_names == UR
    for k in LIMIT_NAMES:
        np.testing.assert_array_equal(getattr(out, k), np.arange(6.0) + 10 * (1 + LIMIT_NAMES.index(k)))
