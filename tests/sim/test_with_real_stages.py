"""The exporters and the simulation on a real plan (cell, robot and motion stages)."""

from __future__ import annotations

import numpy as np
import pytest

from tspbot.drawing import Drawing, Layer, Pen, Stroke


@pytest.fixture(scope="module")
def real_plan():
    from tspbot.cell import load_cell, place
    from tspbot.motion import plan_motion

    bz = np.array(
        [[[10, 10], [40, 0], [60, 40], [90, 20]], [[90, 20], [100, 15], [110, 40], [100, 60]]]
    )
    d = Drawing(
        120,
        80,
        [
            Layer(
                Pen("cyan", "#00ffff", 0.8), [Stroke(bz[:, [0, 3]].reshape(-1, 2)[[0, 1, 3]], bz)]
            ),
            Layer(
                Pen("yellow", "#ffff00", 0.8),
                [Stroke([[20, 70], [100, 70], [60, 30]], closed=True)],
            ),
        ],
    )
    cell = load_cell("dual-ur5e")
    pl = place(d, cell)
    return d, cell, pl, plan_motion(pl, cell)


def test_simulated_dual_ur5e_draws_the_plan(real_plan):
    from tspbot.sim import simulate

    d, cell, pl, plan = real_plan
    sim = simulate(plan, cell, d, placement=pl, px_per_mm=3)
    dev = sim.stats["deviation"]
    assert dev["max_deviation_mm"] < 0.5 and dev["coverage"] > 0.99
    assert set(sim.replay.traces) == {"cyan", "yellow"}
    assert sim.image.shape == (240, 360, 3)


def test_robot_files_from_a_real_plan(real_plan, tmp_path):
    from tspbot.export import read_rosbag, write_rosbag, write_urscript

    _d, _cell, _pl, plan = real_plan
    scripts = [p for p in write_urscript(plan, tmp_path) if p.suffix == ".script"]
    assert sorted(p.name for p in scripts) == ["left.script", "right.script"]
    text = scripts[0].read_text()
    assert text.startswith("def tspbot_left():") and text.count("tspbot_s([") > 100
    assert "popup(" in text  # the Robotiq stages of the pen pick-up
    back = read_rosbag(write_rosbag(plan, tmp_path / "bag"))
    for arm, traj in plan.arms.items():
        b = back[f"/{arm}/joint_trajectory"]
        np.testing.assert_allclose(b["positions"], traj.q)
        np.testing.assert_allclose(
            b["t"], traj.t - min(a.t[0] for a in plan.arms.values()), atol=1e-9
        )
