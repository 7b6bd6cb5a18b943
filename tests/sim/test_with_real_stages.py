"""The exporters and the simulation on a real plan (cell, robot and motion stages)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from viewer_fixtures import two_pen_drawing


@pytest.fixture(scope="module")
def real_plan():
    from tspbot.cell import load_cell, place
    from tspbot.motion import plan_motion

    d = two_pen_drawing()
    cell = load_cell("dual-ur5e")
    pl = place(d, cell)
    return d, cell, pl, plan_motion(pl, cell)


def test_simulated_dual_ur5e_draws_the_plan(real_plan):
    from tspbot.sim import simulate

    d, cell, pl, plan = real_plan
    sim = simulate(plan, cell, d, placement=pl, px_per_mm=3)
    dev = sim.stats["deviation"]
    assert dev["max_deviation_mm"] < 0.5
    assert dev["coverage"] > 0.99
    assert set(sim.replay.traces) == {"cyan", "yellow"}
    assert sim.image.shape == (240, 360, 3)
    # sim.png shows the canvas from the pen's side, the same way round as the preview (not mirrored)
    from tspbot.sim.render import render_drawing

    def ink(img, k=8):
        a = 1.0 - np.asarray(img, float).mean(axis=2) / 255.0
        h, w = (a.shape[0] // k) * k, (a.shape[1] // k) * k
        return a[:h, :w].reshape(h // k, k, w // k, k).mean(axis=(1, 3)).ravel()

    ref = render_drawing(d, px_per_mm=3)
    same = np.corrcoef(ink(sim.image), ink(ref))[0, 1]
    for flipped in (ref[:, ::-1], ref[::-1]):
        mirrored = np.corrcoef(ink(sim.image), ink(flipped))[0, 1]
        assert same > 0.8, (same, mirrored)
        assert same > mirrored + 0.3, (same, mirrored)
    assert sim.stats["placement"]["mirror"] == cell.canvas.mirror_axis


def test_robot_files_from_a_real_plan(real_plan, tmp_path):
    from tspbot.errors import ParameterError
    from tspbot.export import read_rosbag, write_rosbag, write_urscript
    from tspbot.export.rosbag import default_topic
    from tspbot.export.trajectories import arm_stream

    _d, _cell, _pl, plan = real_plan
    # no target repeats for 52 s on the left arm, but the arm stops between samples (at the ends of
    # its rest-to-rest moves): parts of at most 2,500 targets end there
    from tspbot.export.urscript import urscript_parts

    parts = urscript_parts(plan.arms["left"], max_commands=2500)
    assert len(parts) >= 2
    tr = arm_stream(plan.arms["left"])
    speed = np.abs(tr.qd).max(axis=1)
    for text in parts[:-1]:
        last = [ln for ln in text.splitlines() if ln.strip().startswith("tspbot_s([")][-1]
        q = np.array(json.loads(last.strip()[len("tspbot_s("):-1]))  # the part's last target
        k = int(np.argmin(np.abs(tr.q - q).max(axis=1)))
        assert speed[k] <= 0.05 * speed.max(), "a part ends while the arm moves"
    with pytest.raises(ParameterError, match="without rest"):
        urscript_parts(plan.arms["left"], max_commands=40)
    scripts = [p for p in write_urscript(plan, tmp_path, max_commands=10_000)
               if p.suffix == ".script"]
    assert sorted(p.name for p in scripts)[:2] == ["left_p001.script", "right_p001.script"]
    text = (tmp_path / "left_p001.script").read_text()
    assert text.startswith("def tspbot_left")
    assert text.count("tspbot_s([") > 100
    assert "popup(" in text  # the Robotiq stages of the pen pick-up
    assert "left_p001.script" in (tmp_path / "RUN.txt").read_text()
    back = read_rosbag(write_rosbag(plan, tmp_path / "bag"))
    for arm, traj in plan.arms.items():
        b = back[default_topic(arm, "ur5e", 2)]
        want = arm_stream(traj)  # the 8 ms stream the CSV holds
        k = np.searchsorted(want.t, b["t"] - 1e-9)
        np.testing.assert_allclose(b["t"], want.t[k], atol=1e-9)
        np.testing.assert_allclose(b["positions"], want.q[k], atol=1e-9)
        assert b["t"][-1] == pytest.approx(want.t[-1])
