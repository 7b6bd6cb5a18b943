"""Safety: the validator is the gate — exported trajectories keep joint and speed limits, and a plan
that breaks a limit is not exported at all, with an error saying where.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from robust_helpers import assert_clean_error, invoke, part_files, png_bytes, sample_image

SPEED_TOL = 1.05  # finite differences of the exported samples against speed_scale * vmax


@pytest.fixture(scope="module")
def art_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("safety")
    img = d / "img.png"
    img.write_bytes(png_bytes(sample_image()))
    r = invoke(["art", img, "--points", "300", "-q", "-o", d / "art"])
    assert r.exit_code == 0, r.output
    return d / "art"


@pytest.fixture(scope="module", params=["dual-ur5e", "mobile-iiwa"])
def plan_dir(request, art_dir) -> Path:
    out = art_dir.parent / f"plan-{request.param}"
    r = invoke(["plan", art_dir, "--cell", request.param, "-o", out, "--no-animation"])
    assert r.exit_code == 0, f"`tspbot plan --cell {request.param}` failed on a 300-point drawing:\n{r.output}"
    (out.parent / f"{out.name}.log").write_text(r.output)
    return out


def test_exported_trajectories_respect_limits(plan_dir):
    from tspbot import robot
    from tspbot.export.trajectories import read_csv

    plan = json.loads((plan_dir / "report.json").read_text())["plan"]
    speed = plan["speed_scale"]
    csvs = sorted((plan_dir / "trajectories").glob("*.csv"))
    assert [c.stem for c in csvs] == sorted(plan["placement"]["arms"]), csvs  # one per arm
    for csv in csvs:
        model = robot.load(plan["placement"]["arms"][csv.stem]["model"])
        f = read_csv(csv)
        t, q, pen = f.t, f.q, f.pen_down
        assert f.joint_names == list(model.joint_names)
        assert q.shape[1] == model.dof
        assert np.all(np.isfinite(t))
        assert np.all(np.isfinite(q))
        assert set(np.unique(pen)) <= {0, 1}
        # a uniform grid at the model's servo period, stated in the sidecar
        assert f.meta["dt"] in (0.008, 0.005)
        assert np.allclose(np.diff(t), f.meta["dt"], atol=2e-6)
        tol = 2e-9  # the CSV keeps 9 decimals
        lo, hi = q.min(axis=0), q.max(axis=0)
        assert np.all(lo >= model.lower - tol), f"{csv.name}: below the lower limits {lo - model.lower}"
        assert np.all(hi <= model.upper + tol), f"{csv.name}: above the upper limits {hi - model.upper}"
        dt, dq = np.diff(t), np.abs(np.diff(q, axis=0))
        assert np.all(dt >= 0), f"{csv.name}: time goes backwards"
        assert np.all(dq[dt == 0] < 1e-6), f"{csv.name}: a joint moves in zero time"
        ok = dt > 0
        v = dq[ok] / dt[ok, None]
        vlim = speed * np.asarray(model.vmax) * SPEED_TOL
        # the CSV rounds t to 1 µs: allow that rounding on top of the 5 %
        slack = 2e-6 / dt[ok, None] * np.maximum(v, 1e-12)
        worst = np.max(v - slack - vlim, axis=0)
        assert np.all(worst <= 0), f"{csv.name}: joint speed beyond {speed} x vmax x 1.05 by {worst} rad/s"
        assert t[-1] > 0, f"{csv.name}: the arm never draws"
        assert pen.any(), f"{csv.name}: the arm never draws"


def test_plan_progress_states_the_canvas_size(plan_dir):
    """The `place` progress line gives the physical canvas (width x height), as placed."""
    import re

    log = (plan_dir.parent / f"{plan_dir.name}.log").read_text()
    line = next(ln for ln in log.splitlines() if re.search(r"\]\s+place\s", ln))
    m = re.search(r"canvas ([\d.]+) x ([\d.]+) mm", line)
    assert m, line
    x, y, w, h = json.loads((plan_dir / "report.json").read_text())["plan"]["placement"]["canvas_mm"]
    assert (float(m.group(1)), float(m.group(2))) == (round(w), round(h)), (line, [x, y, w, h])


def _inject(monkeypatch, mutate):
    """Wrap the real motion planner so that its plan gets ``mutate(arm_trajectory, robot)`` applied."""
    import tspbot.motion
    from tspbot import robot

    real = tspbot.motion.plan_motion

    def planner(*args, **kwargs):
        plan = real(*args, **kwargs)
        name = min(plan.arms)
        arm = plan.arms[name]
        mutate(arm, robot.load(arm.model))
        return plan

    monkeypatch.setattr(tspbot.motion, "plan_motion", planner)


def _over_position(arm, model):
    i, j = len(arm.t) // 2, 2
    arm.q = np.array(arm.q, dtype=float)
    arm.q[i, j] = model.upper[j] + 0.05


def _over_speed(arm, model):
    arm.t = np.asarray(arm.t, dtype=float) * 0.25  # the same path four times as fast


@pytest.mark.parametrize("mutate,words", [(_over_position, ["position", "outside"]),
                                          (_over_speed, ["velocity"])],
                         ids=["position", "speed"])
def test_injected_violation_is_not_exported(tmp_path, art_dir, monkeypatch, mutate, words):
    _inject(monkeypatch, mutate)
    out = tmp_path / "plan"
    r = invoke(["plan", art_dir, "--cell", "dual-ur5e", "-o", out, "--no-animation", "-q"])
    line = assert_clean_error(r, "rejected", "left", *words)
    assert "joint" in line, f"the error does not say where: {line!r}"
    assert " s" in line, f"the error does not say where: {line!r}"
    assert not out.exists(), "a rejected plan was exported"
    assert part_files(tmp_path) == []
