"""The 3D viewer's data, page and the run's figures and report, on real plans (no browser here)."""

from __future__ import annotations

import base64
import html as html_mod
import json
import re

import numpy as np
import pytest
from viewer_fixtures import dual_plan, mobile_plan, pipeline_run

from tspbot.errors import InputError
from tspbot.sim.animate import animation_html, page_data, page_html
from tspbot.sim.viewer import Q_STEP, TABLE_HEIGHT_M, viewer_data


def _arr(p: dict) -> np.ndarray:
    dt = {"u1": "<u1", "i1": "<i1", "u2": "<u2", "i2": "<i2", "f4": "<f4"}[p["dtype"]]
    return np.frombuffer(base64.b64decode(p["b64"]), dtype=dt).reshape(p["shape"])


def _m(rows: list[float]) -> np.ndarray:
    return np.asarray(rows, float).reshape(4, 4)


def _rot(axis: np.ndarray, a: float) -> np.ndarray:
    x, y, z = axis
    c, s, C = np.cos(a), np.sin(a), 1 - np.cos(a)
    R = np.eye(4)
    R[:3, :3] = [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]
    return R


@pytest.fixture(scope="module")
def data():
    d, cell, pl, plan = dual_plan()
    return viewer_data(plan, cell, d, placement=pl, max_frames=400, max_trace_points=2000)


def test_the_page_chain_reproduces_the_collision_capsules(data):
    """FK as the page does it (base, then per joint the fixed transform and the rotation, then the
    flange) from the packed keyframes puts every capsule where the collision check has it."""
    from tspbot import robot as robot_mod
    from tspbot.collision import collision_model
    from tspbot.collision.check import capsule_points

    _d, cell, _pl, plan = dual_plan()
    robots = {r.name: robot_mod.load(r.model, tcp=r.tcp_m) for r in cell.robots}
    cm = collision_model(cell, robots)
    n, dt = data["frames"], data["dt"]
    assert dt >= 1 / 30 - 1e-12
    assert (n - 1) * dt == pytest.approx(plan.duration, rel=1e-6)
    for A in data["arms"]:
        tr = plan.arms[A["name"]]
        q = _arr(A["q"]).astype(float).reshape(n, -1) * A["q"]["scale"]
        tf = np.linspace(0, plan.duration, n)
        ref_q = np.column_stack([np.interp(tf, tr.t, tr.q[:, j]) for j in range(tr.dof)])
        assert np.abs(q - ref_q).max() <= Q_STEP
        pick = np.linspace(0, n - 1, 25).astype(int)
        ref = capsule_points(
            robots[A["name"]], cm.arms[A["name"]], ref_q[pick], cm.bases[A["name"]]
        )
        pre = [_m(r) for r in A["chain"]["pre"]]
        axes = np.asarray(A["chain"]["axes"], float)
        for row, i in enumerate(pick):
            F = [_m(A["base"])]
            for k in range(len(pre)):
                F.append(F[-1] @ pre[k] @ _rot(axes[k], q[i, k]))
            flange = F[-1] @ _m(A["chain"]["tip"])
            for li, c in enumerate(A["capsules"]):
                M = F[c["frame"]] if c["frame"] >= 0 else flange
                for e, p in enumerate((c["p0"], c["p1"])):
                    got = (M @ np.append(p, 1.0))[:3]
                    assert np.linalg.norm(got - ref[row, li, e]) < 1e-3, (A["name"], c["name"])


def test_the_ink_is_the_drawing_and_appears_in_time(data):
    from tspbot.geometry import stroke_polyline
    from tspbot.sim._geometry import nearest_distance, stack_dense
    d, _cell, pl, plan = dual_plan()
    planned = stack_dense(
        [pl.to_canvas(stroke_polyline(s, 0.01)) for la in d.layers for s in la.strokes], 0.02
    )
    pens = {p["name"] for p in data["pens"]}
    assert pens == {"cyan", "yellow"}
    inked = set()
    for A in data["arms"]:
        ink = A["ink"]
        xy = _arr(ink["xy"]).astype(float).reshape(-1, 2) * ink["xy"]["scale"] + ink["xy"]["offset"]
        t, flags = _arr(ink["t"]), _arr(ink["flags"])
        if not len(t):
            continue
        assert nearest_distance(xy, planned).max() < 0.15  # 0.1 mm quantisation
        assert np.all(np.diff(t) >= 0)
        assert t[0] >= 0
        assert t[-1] <= plan.duration + 1e-3
        inked |= {data["pens"][c]["name"] for c in flags & 127}
        # drawn while that arm's stage is "draw"
        st = A["stages"]
        t0, kind = _arr(st["t0"]), _arr(st["kind"])
        at = kind[np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(t0) - 1)]
        assert np.mean(at == 0) > 0.95
    assert inked == {"cyan", "yellow"}


def test_the_cell_and_the_gripper_states(data):
    _d, cell, _pl, plan = dual_plan()
    kinds = {b["kind"] for b in data["boxes"]}
    assert {"obstacle", "holder", "dock_pen"} <= kinds
    dock_pens = [b for b in data["boxes"] if b["kind"] == "dock_pen"]
    assert len(dock_pens) == len(cell.docks)
    # the docks the plan takes the pens from show those pens
    names = [p["name"] for p in data["pens"]]
    for tr in plan.arms.values():
        for pen, k in tr.docks.items():
            assert [b["pen"] for b in dock_pens if b["dock"] == k] == [names.index(pen)]
    for A in data["arms"]:
        tr = plan.arms[A["name"]]
        states = {c["state"] for c in A["capsules"]}
        # a Robotiq gripper
        assert {"always", "pen"} <= states
        assert {"open", "closed"} <= states
        hold = A["holding"]
        draws = [s for s in tr.segments if s.kind == "draw"]
        for s in draws:  # while drawing the arm holds that pen, fingers closed, from its dock
            h = [x for x in hold if x[0] <= s.t0 + 1e-6][-1]
            assert names[h[2]] == s.layer
            assert h[3] == 1
            assert h[4] == tr.docks[s.layer]
    lo, hi = np.array(data["scene"]["lo"]), np.array(data["scene"]["hi"])
    c = data["canvas"]
    assert np.all(hi - lo > 0.3)
    assert c["w"] > 0
    assert c["h"] > 0


def test_the_page_is_standalone_and_safe():
    d, cell, pl, plan = dual_plan()
    page = animation_html(plan, cell, d, placement=pl, title='run <"1">', max_frames=300)
    assert "<title>run &lt;&quot;1&quot;&gt;</title>" in page
    assert not re.search(r"<script[^>]*\bsrc=|<link\b|\bhref=\"https?:", page)
    scripts = re.findall(r"<script>(.*?)</script>", page, re.DOTALL)
    assert len(scripts) == 1
    assert not re.search(
        r"^\s*(import|export)\s*\{", scripts[0], re.MULTILINE
    )
    assert "OrbitControls" in scripts[0]
    assert "WebGLRenderer" in scripts[0]
    m = re.search(r'<script type="application/json" id="tsp-data">(.*?)</script>', page, re.DOTALL)
    assert json.loads(m.group(1))["frames"] == 300
    assert len(page) < 2.5e6


def test_a_mobile_cell_is_shown_with_its_base_and_wall():
    """The mobile iiwa: its base rides with the arm (a track per keyframe over the regions)."""
    d, cell, pl, plan = mobile_plan()
    data = viewer_data(plan, cell, d, placement=pl, max_frames=300)
    (A,) = data["arms"]
    names = {b["name"] for b in data["boxes"]}
    assert {"wall", "floor"} <= names
    assert any(b["kind"] == "mobile_base" and b["arm"] == A["name"] for b in data["boxes"])
    tr = plan.arms[A["name"]]
    if tr.base_poses is not None and len(tr.base_poses) > 1:
        xyz = _arr(A["base_track"]["xyz"]).reshape(-1, 3)
        assert len(xyz) == data["frames"]
        assert np.ptp(xyz[:, 0]) > 0.2  # the base drives along the wall
        region = _arr(A["base_track"]["region"])
        assert set(region.tolist()) == set(range(len(tr.base_poses)))


def _corners(pose: np.ndarray, size: list[float]) -> np.ndarray:
    h = np.asarray(size, float) / 2
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    return c @ pose[:3, :3].T + pose[:3, 3]


def _inside(p: np.ndarray, pose: np.ndarray, size: list[float], tol: float = 1e-6) -> bool:
    local = (p - pose[:3, 3]) @ pose[:3, :3]
    return bool(np.all(np.abs(local) <= np.asarray(size, float) / 2 + tol))


def test_the_table_stands_on_legs_down_to_the_floor(data):
    """Four legs under the table, inside its footprint, from its underside to a floor
    TABLE_HEIGHT_M below its top (the dual cell has no floor box); the grid lies on that floor."""
    table = next(b for b in data["boxes"] if b["name"] == "table")
    tp, ts = _m(table["pose"]), table["size"]
    top, bottom = tp[2, 3] + ts[2] / 2, tp[2, 3] - ts[2] / 2
    legs = [s for s in data["solids"] if s["kind"] == "leg"]
    assert [s["name"] for s in legs] == [f"table leg {k}" for k in range(1, 5)]
    floor = top - TABLE_HEIGHT_M
    assert data["scene"]["floor_z"] == pytest.approx(floor, abs=1e-4)
    xy = []
    for s in legs:
        c = _corners(_m(s["pose"]), s["size"])
        assert c[:, 2].min() == pytest.approx(floor, abs=1e-4)
        assert c[:, 2].max() == pytest.approx(bottom, abs=1e-4)
        top_face = c.copy()
        top_face[:, 2] = tp[2, 3]
        assert all(_inside(p, tp, ts) for p in top_face)  # under the table, not beside it
        xy.append(_m(s["pose"])[:2, 3])
    xy = np.array(xy)
    # at its corners
    assert np.ptp(xy[:, 0]) > 0.8 * ts[0]
    assert np.ptp(xy[:, 1]) > 0.6 * ts[1]
    assert not any(s["kind"] in ("wheel", "chassis") for s in data["solids"])


def test_the_mobile_base_has_wheels_inside_its_collision_box():
    """The chassis and four wheels stay inside the body's collision box (nothing shown that the
    collision check does not hold), the wheels stand on the floor at its corners and roll along its
    longer side."""
    d, cell, pl, plan = mobile_plan()
    data = viewer_data(plan, cell, d, placement=pl, max_frames=300)
    body = next(b for b in data["boxes"] if b["kind"] == "mobile_base")
    bp, bs = _m(body["pose"]), body["size"]
    wheels = [s for s in data["solids"] if s["kind"] == "wheel"]
    (chassis,) = [s for s in data["solids"] if s["kind"] == "chassis"]
    assert len(wheels) == 4
    assert {s["arm"] for s in [*wheels, chassis]} == {body["arm"]}
    assert all(_inside(p, bp, bs) for p in _corners(_m(chassis["pose"]), chassis["size"]))
    long_axis = bp[:3, int(np.argmax(bs[:2]))]
    centres = []
    for w in wheels:
        wp = _m(w["pose"])
        size = [2 * w["radius"], 2 * w["radius"], w["length"]]  # the cylinder's box, axis z
        assert all(_inside(p, bp, bs) for p in _corners(wp, size))
        assert abs(wp[:3, 2] @ long_axis) < 1e-9  # the axle across the driving direction
        assert wp[2, 3] - w["radius"] == pytest.approx(bp[2, 3] - bs[2] / 2, abs=1e-6)  # on the floor
        centres.append((wp[:3, 3] - bp[:3, 3]) @ bp[:3, :3])
    signs = {tuple(np.sign(c[:2]).astype(int)) for c in centres}
    assert signs == {(-1, -1), (-1, 1), (1, -1), (1, 1)}  # one at each corner
    # the wheels are below the chassis' underside by their radius: half of each shows
    under = ((_corners(_m(chassis["pose"]), chassis["size"]) - bp[:3, 3]) @ bp[:3, :3])[:, 2].min()
    for c in centres:
        assert c[2] == pytest.approx(under, abs=1e-6)


def test_the_page_is_built_in_steps_and_its_data_read_back():
    """animation_html = page_html(viewer_data(...)); page_data reads the data back, so that a
    benchmark or a newer viewer script can rewrap an old page; a page without data is refused."""
    d, cell, pl, plan = dual_plan()
    data = viewer_data(plan, cell, d, placement=pl, max_frames=200, title="a <b> & c")
    page = page_html(data)
    same = page == animation_html(plan, cell, d, placement=pl, max_frames=200, title="a <b> & c")
    assert same  # (booleans: pytest would diff megabytes of page text)
    assert page_data(page) == data
    other = page_html(data, viewer_js="window.tspViewer = 1;")
    swapped = "window.tspViewer = 1;" in other and "function mergedRects" not in other
    assert swapped
    assert "function mergedRects" in page
    with pytest.raises(InputError, match="script end tag"):
        page_html(data, viewer_js="x = '</script>';")
    with pytest.raises(InputError, match="not a TSP-Bot viewer page"):
        page_data("<html><body>hello</body></html>")


# ----------------------------------------------------------------------------- figures and reports
def test_figures_have_units_legends_and_titles():
    from tspbot import robot as robot_mod
    from tspbot.cell import reachability_map
    from tspbot.sim import figures

    d, cell, pl, plan = dual_plan()
    robots = {r.name: robot_mod.load(r.model, tcp=r.tcp_m) for r in cell.robots}
    report = {
        "layers": [
            {
                "pen": "cyan",
                "color": "#00ffff",
                "points": 10,
                "tour_length_mm": 500.0,
                "drawn_length_mm": 490.0,
            }
        ],
        "color_fidelity": {
            "drawing": {
                "delta_e_mean": 3.0,
                "tone_curve": [
                    {"lo": 0.2, "hi": 0.3, "input": 0.25, "drawn": 0.2, "share": 0.5},
                    {"lo": 0.3, "hi": 0.4, "input": 0.35, "drawn": 0.33, "share": 0.5},
                ],
            }
        },
    }
    figs = {
        "reach": figures.reach_figure(
            reachability_map(cell, resolution_m=0.02), cell, canvas=pl.canvas
        ),
        "timeline": figures.timeline_figure(plan, d),
        "joints": figures.joints_figure(plan, robots),
        "pens": figures.pens_figure(report),
        "tone": figures.tone_figure(report),
    }
    for name, fig in figs.items():
        axes = [ax for ax in fig.axes if ax.get_visible()]
        assert axes, name
        for ax in axes:
            assert re.search(
                r"\((mm|s|min|m|%|points|.*limit.*|0 white – 1 black)\)|^arm$|^points$",
                ax.get_ylabel(),
            ), (name, ax.get_ylabel())
            assert ax.get_xlabel() == "" or "(" in ax.get_xlabel() or ax.get_xlabel() == "pen"
        assert any(ax.get_legend() is not None for ax in axes), name
        assert any(ax.get_title() for ax in axes) or fig._suptitle is not None, name
    reach_text = [t.get_text() for t in figs["reach"].axes[0].get_legend().get_texts()]
    assert f"canvas {pl.canvas.w:.0f} × {pl.canvas.h:.0f} mm" in reach_text
    assert any(t.startswith("shared") for t in reach_text)
    assert figs["reach"].axes[0].get_xlabel() == "canvas x (mm)"


def test_the_pipeline_reports():
    """What ``tspbot art`` and ``tspbot plan`` write: figures, a viewer, reports with the run's name."""
    from PIL import Image

    run = pipeline_run()
    art, plan = run / "art", run / "plan"
    for f in ("pens.png", "tone.png"):
        with Image.open(art / f) as im:  # closed here, not whenever it is collected
            assert im.size[0] >= 500, f
    for f in ("reach.png", "timeline.png", "joints.png"):
        with Image.open(plan / f) as im:
            assert im.size[0] >= 800, f
    page = (plan / "report.html").read_text()
    title = re.search(r"<title>(.*?)</title>", page).group(1)
    assert title == "starry-run · plan"
    assert ".part" not in page.split("<details>")[0]
    assert "starry-run · art" in (art / "report.html").read_text()
    # the art pictures are referenced, not embedded again; each link resolves
    assert "data:image" not in page
    srcs = re.findall(r'<img [^>]*src="([^"]+)"', page)
    assert "../art/preview.png" in srcs
    assert "sim.png" in srcs
    assert all((plan / s).is_file() for s in srcs)
    # outputs listed with sizes; every link resolves
    hrefs = set(re.findall(r'href="([^"]+)"', page))
    assert {"animation.html", "report.json", "../art/report.html"} <= hrefs
    assert any(h.startswith("trajectories/") for h in hrefs)
    assert all((plan / h).exists() for h in hrefs)
    # the Table I block: a canvas is a size in mm, and report.json in full, pretty-printed
    assert "mm²" not in page
    assert re.search(r"\d × \d+ mm</td>", page)
    report = json.loads((plan / "report.json").read_text())
    pre = re.search(r"<pre>(.*?)</pre>", page, re.DOTALL).group(1)
    assert json.loads(html_mod.unescape(pre)) == report
    for key, raw in re.findall(r'data-key="([^"]+)" data-value="([^"]*)"', page):
        cur = report
        for part in key.split("."):
            cur = cur[int(part)] if isinstance(cur, list) else cur[part]
        assert json.loads(html_mod.unescape(raw)) == cur, key
