"""The UR servo stream has one preparation for URScript and RTDE (issue 23): same samples, same
period rule, one error type for a trajectory that is not a 6-joint UR arm's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from export_fixtures import ur_traj

from tspbot import robot
from tspbot.errors import InputError, ParameterError
from tspbot.export._traj import ur_servo_stream
from tspbot.export.rtde import stream_trajectory
from tspbot.export.urscript import trajectory_to_urscript


class _Recorder:
    """An RTDE interface that records what it is sent."""

    def __init__(self):
        self.servo: list[np.ndarray] = []

    def servoJ(self, q, *_args):
        self.servo.append(np.asarray(q, dtype=np.float64))

    def initPeriod(self):
        return 0

    def __getattr__(self, _name):
        return lambda *_a: None


def _targets(script: str) -> np.ndarray:
    """Joint targets of the ``tspbot_s([...])`` calls of a URScript program, in order."""
    rows = []
    for line in script.splitlines():
        line = line.strip()
        if line.startswith(("tspbot_s([", "tspbot_hold([")):
            inner = line[line.index("[") + 1: line.index("]")]
            rows.append([float(x) for x in inner.split(",")])
    return np.array(rows)


def test_urscript_and_rtde_send_the_same_stream():
    tr = ur_traj(n=300, dt=0.016)  # resampled to the 8 ms servo period by both
    rec = _Recorder()
    stats = stream_trajectory(tr, interface=rec, on_event=lambda _e: None, dt=0.008)
    sent = np.array(rec.servo)
    want, step = ur_servo_stream(tr, 0.008, what="test stream")
    assert step == stats["dt"] == 0.008
    np.testing.assert_array_equal(sent, want.q)
    # URScript: the same stream, rounded to its decimals
    rounded, _ = ur_servo_stream(tr, 0.008, what="test stream", decimals=6)
    np.testing.assert_array_equal(rounded.q, np.round(want.q, 6) + 0.0)
    q = _targets(trajectory_to_urscript(tr, dt=0.008, decimals=6))  # the sine never rests: one target per sample
    assert q.shape == rounded.q.shape
    np.testing.assert_allclose(q, rounded.q, rtol=0, atol=1e-12)


def test_one_period_rule():
    # (the fixture's sine does not end at rest: the limit check would see the stop, not the period)
    fast = ur_traj(n=600, dt=0.001)  # a uniform period no servo runs at: both fall back to 8 ms
    _, step = ur_servo_stream(fast, None, what="test stream", check=False)
    assert step == 0.008
    assert stream_trajectory(fast, interface=_Recorder(), on_event=lambda _e: None, check=False)["dt"] == 0.008
    own = ur_traj(n=200, dt=0.004)  # one it can run at is kept
    assert ur_servo_stream(own, None, what="test stream", check=False)[1] == pytest.approx(0.004)
    with pytest.raises(ParameterError, match="servo period"):
        ur_servo_stream(own, 0.5, what="test stream")


def test_not_a_ur_arm_is_one_error_for_both():
    iiwa = robot.load("iiwa7")
    tr = ur_traj(n=50)
    n = len(tr.t)
    arm7 = dataclasses.replace(tr, model="iiwa7", joint_names=list(iiwa.joint_names), q=np.zeros((n, 7)),
                               qd=np.zeros((n, 7)))
    for call in (lambda: trajectory_to_urscript(arm7),
                 lambda: stream_trajectory(arm7, interface=_Recorder(), on_event=print)):
        with pytest.raises(InputError, match="not a 6-joint UR arm"):
            call()
