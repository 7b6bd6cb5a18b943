"""The validator catches what it must (limits, jumps, path deviation, contact) and says where."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from motion_fixtures import two_arm_tasks

from tspbot.errors import ValidationError
from tspbot.geometry import polyline_distance
from tspbot.motion import MotionPlan, plan_tasks, validate


@pytest.fixture(scope="module")
def base():
    tasks = two_arm_tasks()
    plan = plan_tasks(tasks, canvas_size_mm=(200, 150))
    return plan, {t.arm: t.robot for t in tasks}


def with_arm(plan: MotionPlan, name: str, **changes) -> MotionPlan:
    arms = dict(plan.arms)
    arms[name] = replace(arms[name], **changes)
    return replace(plan, arms=arms)


def draw_sample(arm, k=0):
    s = [s for s in arm.segments if s.kind == "draw"][k]
    return (s.i0 + s.i1) // 2


def test_clean_plan_passes(base):
    plan, robots = base
    rep = validate(plan, robots)
    assert rep.ok
    assert not rep.violations
    assert set(rep.arms) == {"left", "right"}


def test_position_limit_violation(base):
    plan, robots = base
    arm = plan.arms["left"]
    q = arm.q.copy()
    i = draw_sample(arm)
    q[i:, 3] = robots["left"].upper[3] + 0.01  # a wrist beyond its limit from sample i on
    bad = with_arm(plan, "left", q=q)
    with pytest.raises(ValidationError, match=rf"arm left, t = .*sample {i}\), joint yaw: position"):
        validate(bad, robots)


def test_jump(base):
    plan, robots = base
    arm = plan.arms["right"]
    q = arm.q.copy()
    i = draw_sample(arm)
    q[i, 1] += 0.2
    with pytest.raises(ValidationError, match=rf"sample {i}\), joint y: jump of 0\.1\d+ rad"):
        validate(with_arm(plan, "right", q=q), robots)


def test_velocity_and_acceleration_violation(base):
    plan, robots = base
    arm = plan.arms["right"]
    t = arm.t.copy()
    s = next(s for s in arm.segments if s.kind == "draw")
    # play the stroke twice as fast: velocities x2, accelerations x4 (shift the rest to stay monotonic)
    seg_t = t[s.i0 : s.i1 + 1]
    new = seg_t[0] + (seg_t - seg_t[0]) * 0.5
    shift = (seg_t[-1] - seg_t[0]) * 0.5
    t[s.i0 : s.i1 + 1] = new
    t[s.i1 + 1 :] -= shift
    with pytest.raises(ValidationError, match=r"velocity .* beyond the limit"):
        validate(with_arm(plan, "right", t=t), robots)
    rep = validate(with_arm(plan, "right", t=t), robots, raise_on_error=False)
    assert not rep.ok
    assert any("acceleration" in v for v in rep.violations)
    assert rep.arms["right"]["max_velocity_ratio"] > 1.5


def test_small_overshoot_within_tolerance_passes(base):
    plan, robots = base
    arm = plan.arms["right"]
    t = arm.t.copy()
    t[1:] = t[0] + (t[1:] - t[0]) / 1.02  # 2 % faster everywhere: within the 5 % tolerance
    rep = validate(with_arm(plan, "right", t=t), robots, raise_on_error=False)
    assert not any("velocity" in v for v in rep.violations)


def test_path_deviation(base):
    plan, robots = base
    arm = plan.arms["left"]
    shifted = [c + np.array([0.0, 0.0005, 0.0]) for c in arm.planned]  # planned curves 0.5 mm away
    with pytest.raises(ValidationError, match="from the planned curve of stroke 0"):
        validate(plan, robots, planned_curves={"left": shifted})
    # canvas-mm curves are accepted too, and the exact ones pass
    C = arm.canvas_in_base[0]
    mm = [np.column_stack([(c - C[:3, 3]) @ C[:3, 0], (c - C[:3, 3]) @ C[:3, 1]]) * 1000 for c in arm.planned]
    assert validate(plan, robots, planned_curves={"left": mm}).ok


def test_contact_outside_pen_down(base):
    plan, robots = base
    arm = plan.arms["left"]
    C = arm.canvas_in_base[0]

    def over_canvas(i):
        rel = robots["left"].fk(arm.q[i])[:3, 3] - C[:3, 3]
        x, y = rel @ C[:3, 0] * 1000, rel @ C[:3, 1] * 1000
        return 5 < x < 195 and 5 < y < 145

    i = next((s.i0 + s.i1) // 2 for s in arm.segments
             if s.kind == "travel" and s.i1 - s.i0 > 4 and over_canvas((s.i0 + s.i1) // 2))
    q = arm.q.copy()
    tip_z = robots["left"].fk(q[i])[2, 3]
    q[i - 2 : i + 3, 2] -= tip_z  # gantry z: put the pen tip on the canvas (z = 0) mid-travel
    rep = validate(with_arm(plan, "left", q=q), robots, raise_on_error=False, max_step_rad=1.0)
    assert any(f"sample {i - 2})" in v and "travel segment" in v for v in rep.violations), rep.violations


def test_blocks_change_nothing(base, monkeypatch):
    """The checks run block by block (bounded memory on a mural's millions of samples): with tiny
    blocks, a broken plan gets the same report, each violation at the same sample, as in one block."""
    import importlib

    val = importlib.import_module("tspbot.motion.validate")  # the package's name is the function
    plan, robots = base
    arm = plan.arms["left"]
    q, t = arm.q.copy(), arm.t.copy()
    i = draw_sample(arm, 1)
    q[i:, 3] = robots["left"].upper[3] + 0.01  # position
    q[i // 2, 1] += 0.2  # a jump (and its velocity and acceleration)
    t[i // 3 + 1 :] -= 0.5 * (t[i // 3 + 1] - t[i // 3])  # a faster interval
    bad = with_arm(plan, "left", q=q, t=t)
    one = validate(bad, robots, raise_on_error=False)
    monkeypatch.setattr(val, "_BLOCK", 7)
    blocked = validate(bad, robots, raise_on_error=False)
    assert {"position", "jump", "velocity", "acceleration"} <= {
        k for k in ("position", "jump", "velocity", "acceleration") for v in one.violations if k in v}
    assert blocked.violations == one.violations
    assert blocked.arms == one.arms


@pytest.mark.parametrize("stray", [0, 5, 400])
def test_stroke_distance_is_exact_above_tolerance_and_at_its_maximum(stray):
    """The validator's fast distance (ordered search, then the exact tree search where it counts)
    gives the exact figure for every sample beyond the tolerance and for the largest, also when
    samples stray from their place along the curve (where the ordered search only bounds them)."""
    import importlib

    val = importlib.import_module("tspbot.motion.validate")
    rng = np.random.default_rng(stray)
    t = np.linspace(0, 12 * np.pi, 6000)
    curve = np.column_stack([np.cos(t), np.sin(t), 0.02 * t]) * 0.1
    pts = np.repeat(curve, 2, axis=0)[::3] + rng.normal(0, 2e-5, (4000, 3))  # in order, 20 µm off
    jump = rng.choice(len(pts), stray, replace=False)
    pts[jump] = curve[rng.integers(0, len(curve), stray)] + rng.normal(0, 1e-4, (stray, 3))
    exact = polyline_distance(pts, curve)
    got = val._stroke_distance(np.ascontiguousarray(pts), curve, 1e-4)
    assert np.all(got >= exact - 1e-15)  # never below the truth
    big = exact > 1e-4
    np.testing.assert_allclose(got[big], exact[big], rtol=0, atol=1e-15)
    assert got.max() == pytest.approx(exact.max(), abs=1e-15)
    assert np.count_nonzero(got > 1e-4) == np.count_nonzero(big)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 30))
def test_polyline_distance_matches_brute_force(seed, n):
    rng = np.random.default_rng(seed)
    curve = np.cumsum(rng.normal(0, 1, (n, 3)), axis=0)
    pts = curve[rng.integers(0, n, 20)] + rng.normal(0, 0.3, (20, 3))
    got = polyline_distance(pts, curve, k=n)
    A, B = curve[:-1], curve[1:]
    AB = B - A
    f = np.clip(np.einsum("mij,ij->mi", pts[:, None] - A, AB) / np.maximum((AB**2).sum(1), 1e-300), 0, 1)
    brute = np.linalg.norm(pts[:, None] - (A + f[..., None] * AB), axis=2).min(axis=1)
    np.testing.assert_allclose(got, brute, atol=1e-9)


def test_polyline_distance_tree_path_matches_brute_force():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 6 * np.pi, 3000)
    curve = np.column_stack([np.cos(t), np.sin(t), 0.05 * t]) * 0.1  # a helix, 3000 vertices
    pts = curve[rng.integers(0, len(curve), 40)] + rng.normal(0, 1e-3, (40, 3))
    got = polyline_distance(pts, curve)  # 120k pairs: the k-d tree path
    A, AB = curve[:-1], np.diff(curve, axis=0)
    f = np.clip(np.einsum("mij,ij->mi", pts[:, None] - A, AB) / (AB**2).sum(1), 0, 1)
    brute = np.linalg.norm(pts[:, None] - (A + f[..., None] * AB), axis=2).min(axis=1)
    np.testing.assert_allclose(got, brute, atol=1e-12)
