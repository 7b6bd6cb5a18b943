from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tspbot.cell import describe_cell, list_presets, load_cell, parse_cell
from tspbot.cell._geom import pose_from_xyz_rpy, rpy_from_matrix
from tspbot.errors import InputError, ParameterError
from tspbot.geometry import inv_pose

MINIMAL = """
name = "t"
[canvas]
xyz = [0.0, 0.3, 0.0]
rpy_deg = [0.0, 0.0, 0.0]
max_size_mm = [400.0, 300.0]
[[robots]]
name = "a"
model = "ur5e"
xyz = [0.0, 0.0, 0.0]
rpy_deg = [0.0, 0.0, 0.0]
"""


def test_presets_load_and_describe():
    assert set(list_presets()) >= {"dual-ur5e", "mobile-iiwa"}
    dual = load_cell("dual-ur5e")
    assert [r.model for r in dual.robots] == ["ur5e", "ur5e"]
    gap = np.linalg.norm(dual.robots[0].base[:3, 3] - dual.robots[1].base[:3, 3])
    assert 0.8 <= gap <= 1.0
    assert dual.speed_scale == pytest.approx(0.2)
    assert {d.arm for d in dual.docks} == {"left", "right"}
    assert dual.tool.gripper == "robotiq-3f"
    np.testing.assert_allclose(dual.canvas.normal, [0, 0, 1], atol=1e-12)
    mob = load_cell("mobile-iiwa")
    assert mob.is_mobile
    assert mob.robots[0].model == "iiwa7"
    assert 0.3 <= mob.robots[0].base[2, 3] <= 0.4
    # Wall canvas: normal horizontal, canvas y points down.
    assert abs(mob.canvas.normal[2]) < 1e-12
    np.testing.assert_allclose(mob.canvas.pose[:3, 1], [0, 0, -1], atol=1e-12)
    text = describe_cell(dual, drawable=False)
    assert "arm left: ur5e" in text
    assert "dock pen 0 -> arm left" in text
    assert "clearpath-ridgeback" in describe_cell(mob, drawable=False)


def test_canvas_frames_are_rotations():
    for name in list_presets():
        c = load_cell(name)
        for t in [c.canvas.pose] + [r.base for r in c.robots] + [d.pose for d in c.docks]:
            np.testing.assert_allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-12)
            assert np.linalg.det(t[:3, :3]) == pytest.approx(1.0)


def test_file_round_trip_and_error_names_file(tmp_path: Path):
    p = tmp_path / "mycell.toml"
    p.write_text(MINIMAL, encoding="utf-8")
    c = load_cell(p)
    assert c.reach_options == {}
    assert parse_cell(MINIMAL.replace('name = "t"', 'name = "t"\n[reach]\nlimit_margin_rad = 0.1')
                      ).reach_options == {"limit_margin": 0.1}
    assert c.name == "t"
    assert c.tool.tcp_m == pytest.approx(0.2)
    assert c.robots[0].tcp_m == pytest.approx(0.2)
    p.write_text(MINIMAL.replace('"ur5e"', '"ur10"'), encoding="utf-8")
    with pytest.raises(ParameterError) as e:
        load_cell(p)
    assert "mycell.toml" in str(e.value)
    assert "robots[0].model" in str(e.value)
    assert "ur10" in str(e.value)


@pytest.mark.parametrize("old,new,err,words", [
    ('model = "ur5e"', 'model = "abb"', ParameterError, ["robots[0].model", "ur5e, iiwa7"]),
    ('xyz = [0.0, 0.0, 0.0]', 'xyz = [0.0, 0.0]', ParameterError, ["robots[0].xyz", "3 numbers"]),
    ('rpy_deg = [0.0, 0.0, 0.0]\nmax', 'rpy_deg = ["a", 0.0, 0.0]\nmax', ParameterError, ["canvas.rpy_deg"]),
    ("[400.0, 300.0]", "[400.0, 0.0]", ParameterError, ["canvas.max_size_mm", "positive"]),
    ("[400.0, 300.0]", "[-4.0, 30.0]", ParameterError, ["canvas.max_size_mm"]),
    ("[canvas]", "[kanvas]", InputError, ["unknown key", "kanvas"]),
    ('name = "t"', 'name = "t"\nspeed_scale = 0.0', ParameterError, ["speed_scale", "positive"]),
    ('name = "t"', 'name = "t"\nspeed_scale = 1.5', ParameterError, ["speed_scale"]),
    ('name = "t"', 'name = "t"\n[tool]\ngripper = "hand"', ParameterError, ["tool.gripper", "robotiq-3f"]),
    ('name = "t"', 'name = "t"\n[heights]\nlift_mm = 40\ntravel_mm = 20', ParameterError, ["travel"]),
    ('name = "t"', 'name = "t = ', InputError, ["not valid TOML"]),
    ('name = "t"', 'name = "t"\n[reach]\nlimit_margin = 0.1', InputError, ["[reach]", "limit_margin_rad"]),
    ('name = "t"', 'name = "t"\n[reach]\nsingularity_margin_rad = -0.1', ParameterError,
     ["reach.singularity_margin_rad"]),
])
def test_validation_errors(old, new, err, words):
    assert old in MINIMAL
    with pytest.raises(err) as e:
        parse_cell(MINIMAL.replace(old, new, 1), source="x.toml")
    msg = str(e.value)
    assert msg.startswith("x.toml")
    for w in words:
        assert w in msg, msg


def test_missing_sections_and_cross_checks():
    no_canvas = MINIMAL[MINIMAL.index("[[robots]]"):]
    with pytest.raises(InputError, match=r"missing section \[canvas\]"):
        parse_cell('name = "t"\n' + no_canvas, source="x.toml")
    with pytest.raises(InputError, match="robots"):
        parse_cell(MINIMAL[:MINIMAL.index("[[robots]]")], source="x.toml")
    with pytest.raises(InputError, match=r"missing key robots\[0\]\.name"):
        parse_cell(MINIMAL.replace('name = "a"\n', ""), source="x.toml")
    dup = MINIMAL + MINIMAL[MINIMAL.index("[[robots]]"):]
    with pytest.raises(ParameterError, match="duplicate arm"):
        parse_cell(dup, source="x.toml")
    dock = MINIMAL + '[[docks]]\npen = 0\narm = "b"\nxyz = [0.0, 0.0, 0.0]\nrpy_deg = [0.0, 0.0, 0.0]\n'
    with pytest.raises(ParameterError, match=r"docks\[0\].arm.*no arm 'b'"):
        parse_cell(dock, source="x.toml")
    mob = MINIMAL.replace('rpy_deg = [0.0, 0.0, 0.0]\n', 'rpy_deg = [0.0, 0.0, 0.0]\nmobile = true\n')
    mob = mob.replace('xyz = [0.0, 0.3, 0.0]', 'xyz = [0.0, 0.3, 0.0]', 1)
    with pytest.raises(InputError, match="mobile_base"):
        parse_cell(mob, source="x.toml")
    base = ('[mobile_base]\ntype = "clearpath-ridgeback"\nstandoff_m = {s}\nx_limits_m = [-1.0, 1.0]\n'
            'y_limits_m = [-1.0, 1.0]\n')
    # The arm base sits at z = 0 on the canvas plane z = 0 (normal +z): standoff 0.
    with pytest.raises(ParameterError, match="standoff_m"):
        parse_cell(mob + base.format(s=0.5), source="x.toml")
    with pytest.raises(InputError, match="no cell"):
        load_cell("no-such-cell-or-file")


def test_pose_helpers():
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform([-179, -89, -179], [179, 89, 179])
        t = pose_from_xyz_rpy(rng.normal(size=3), rpy)
        np.testing.assert_allclose(rpy_from_matrix(t), rpy, atol=1e-9)
        np.testing.assert_allclose(inv_pose(t) @ t, np.eye(4), atol=1e-12)
    # Yaw 90 degrees maps x to y.
    np.testing.assert_allclose(pose_from_xyz_rpy([0, 0, 0], [0, 0, 90])[:3, 0], [0, 1, 0], atol=1e-12)
