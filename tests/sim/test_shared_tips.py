"""The plan's later outputs reuse the replay's pen tips, and the replay's distances are exact."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.distance import cdist
from viewer_fixtures import dual_plan, mobile_plan

from tspbot.export.checkpoint import drawn_index
from tspbot.sim import simulate
from tspbot.sim._geometry import nearest_distance
from tspbot.sim.replay import tip_in_canvas
from tspbot.sim.viewer import viewer_data


@pytest.mark.parametrize("make", [dual_plan, mobile_plan], ids=["dual-ur5e", "mobile-iiwa"])
def test_outputs_from_the_replays_tips_equal_those_that_run_fk_again(make):
    d, cell, pl, plan = make()
    sim = simulate(plan, cell, d, placement=pl, px_per_mm=2)
    tips = sim.replay.tips
    assert set(tips) == set(plan.arms)
    for arm, traj in plan.arms.items():
        assert tips[arm].shape == (len(traj.t), 3)
        np.testing.assert_array_equal(tips[arm], tip_in_canvas(traj, cell))  # the same numbers
    a = drawn_index(plan, cell, pl, d)
    b = drawn_index(plan, cell, pl, d, tips=tips)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
    va = viewer_data(plan, cell, d, placement=pl, max_frames=300, max_trace_points=2000)
    vb = viewer_data(plan, cell, d, placement=pl, max_frames=300, max_trace_points=2000, tips=tips)
    assert json.dumps(va, sort_keys=True) == json.dumps(vb, sort_keys=True)


def test_tips_of_another_length_are_not_used():
    _d, cell, _pl, plan = dual_plan()
    traj = plan.arms["left"]
    wrong = {"left": np.zeros((len(traj.t) - 1, 3))}
    np.testing.assert_array_equal(tip_in_canvas(traj, cell, tips=wrong), tip_in_canvas(traj, cell))


def test_nearest_distance_is_exact_near_and_far():
    rng = np.random.default_rng(5)
    ref = rng.uniform(0, 50, (3000, 2))
    near = ref[rng.integers(0, len(ref), 400)] + rng.normal(0, 0.05, (400, 2))
    far = rng.uniform(-40, 90, (300, 2))  # many beyond the first search radius
    q = np.vstack([near, far])
    want = cdist(q, ref).min(axis=1)
    got = nearest_distance(q, ref)
    assert (want > 1.0).sum() > 50
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got, nearest_distance(q, ref, workers=1))
    assert np.isinf(nearest_distance(q, np.empty((0, 2)))).all()
    assert nearest_distance(np.empty((0, 2)), ref).shape == (0,)
