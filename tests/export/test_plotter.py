"""Plotter outputs at the machine: real G-code parsers, page layout, pen wear, resuming part-way and
the time model (issue 20)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from gcodeparser import parse_gcode_lines
from pygcode import Line

from tspbot.cli import main
from tspbot.colour.palette import parse_palette
from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import InputError, ParameterError
from tspbot.export.gcode import (
    GcodeProfile,
    drawing_to_gcode,
    list_profiles,
    load_profile,
    resume_position,
    write_gcode,
)
from tspbot.export.layout import layout_drawing
from tspbot.export.plotter import plotter_job
from tspbot.export.plotter_time import plot_time, polyline_time
from tspbot.geometry import densify
from tspbot.path.resume import parse_from, position_at_length, total_length
from tspbot.path.split import (
    DrawPosition,
    cut_stroke,
    drawing_from,
    drawing_until,
    pen_run_pieces,
    pen_runs,
    stroke_pieces,
)


def _tour(n: int = 400, seed: int = 0) -> Stroke:
    """A closed smooth-ish tour as a Bézier chain: dense in the left half, sparse in the right."""
    rng = np.random.default_rng(seed)
    left = rng.uniform([5, 5], [50, 75], size=(n // 2 * 3, 2))
    right = rng.uniform([55, 5], [115, 75], size=(n // 6, 2))
    pts = np.vstack([left, right])
    order = np.argsort(np.arctan2(pts[:, 1] - 40, pts[:, 0] - 60))
    pts = pts[order]
    nxt = np.roll(pts, -1, axis=0)
    d = nxt - pts
    bz = np.stack([pts, pts + d / 3, pts + 2 * d / 3 + [0.2, -0.1], nxt], axis=1)
    bz[:, 2] = np.clip(bz[:, 2], 1, 119)
    return Stroke(pts, bz, closed=True)


@pytest.fixture
def art():
    return Drawing(120, 80, [
        Layer(Pen("cyan", "#00ffff", 0.3), [_tour(300, 1), Stroke([[10, 10], [20, 30], [40, 12]])]),
        Layer(Pen("black", "#000000", 0.3), [_tour(200, 2)]),
    ])


def _polylines(text: str) -> list[np.ndarray]:
    """Pen-down polylines of a program of a Z-lift profile, read with gcodeparser (machine units)."""
    out, cur, pen, x, y = [], [], False, 0.0, 0.0
    for ln in parse_gcode_lines(text):
        word = f"{ln.command[0]}{ln.command[1]}"
        params = ln.params
        if word == "G1" and "Z" in params and not ("X" in params or "Y" in params):
            pen = params["Z"] <= 0.0 + 1e-9
            cur = [(x, y)] if pen else cur
            if not pen and len(cur) > 1:
                out.append(np.array(cur))
            continue
        if word == "G0" and "Z" in params:
            if pen and len(cur) > 1:
                out.append(np.array(cur))
            pen, cur = False, []
            continue
        if word in ("G0", "G1") and ("X" in params or "Y" in params):
            x, y = float(params.get("X", x)), float(params.get("Y", y))
            if pen:
                assert word == "G1"
                cur.append((x, y))
    assert not pen, "the program ends with the pen down"
    return out


# --- real parsers --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list_profiles())
def test_every_profile_parses_with_pygcode_and_gcodeparser(art, name):
    text = drawing_to_gcode(art, profile=name, max_length_m=0.4)
    lines = [raw for raw in text.splitlines() if raw.strip()]
    for raw in lines:
        Line(raw)  # pygcode raises on a word it cannot read ($X, M117 text, ...)
    parsed = list(parse_gcode_lines(text))
    assert len(parsed) == len([r for r in lines if not r.lstrip().startswith(";")])
    prof = load_profile(name)
    assert "$X" not in text
    head = text.splitlines()[:6]
    assert any("estimated time" in h for h in head)
    assert any(f"firmware {prof.firmware}" in h for h in head)
    assert any(("Y up" if prof.flip_y else "Y down") in h for h in head)
    tail = [r for r in lines if not r.startswith(";")][-3:]
    if prof.firmware == "marlin":
        assert "M2" not in tail
        assert "M400" in tail
    if prof.firmware == "grbl" and prof.lift == "z":
        assert tail[-1] == "M2"
    if prof.firmware == "generic":
        assert not any(t.startswith(("M2", "M30", "M84")) for t in tail)
    if prof.requires:
        assert any("requires" in h for h in head)


def test_profiles_cli_lists_and_prints_a_copyable_file(tmp_path):
    r = CliRunner().invoke(main, ["profiles"])
    assert r.exit_code == 0, r.output
    assert {line.split()[0] for line in r.output.splitlines()} == set(list_profiles())
    r = CliRunner().invoke(main, ["profiles", "grbl-servo"])
    assert r.exit_code == 0
    (tmp_path / "mine.toml").write_text(r.output.replace('name = "grbl-servo"', 'name = "mine"'))
    assert load_profile(tmp_path / "mine.toml").lift == "servo"
    r = CliRunner().invoke(main, ["profiles", "nope"])
    assert r.exit_code != 0
    assert "unknown G-code profile" in r.output


# --- layout -------------------------------------------------------------------------------------
def test_layout_keeps_xy_inside_the_paper_and_margins(art):
    page, lay = layout_drawing(art, (210.0, 297.0), margin_mm=12.0, fit=True, rotate="auto")
    assert lay.rotated  # a landscape drawing on a portrait page
    assert (page.width_mm, page.height_mm) == (210.0, 297.0)
    prof = load_profile("grbl")
    pts = np.vstack(_polylines(drawing_to_gcode(page, profile=prof)))
    assert pts[:, 0].min() >= 12 - 1e-6
    assert pts[:, 0].max() <= 210 - 12 + 1e-6
    assert pts[:, 1].min() >= 12 - 1e-6
    assert pts[:, 1].max() <= 297 - 12 + 1e-6
    # the canvas (120 x 80 mm, turned) fills the page inside the margins along its long side
    assert lay.scale == pytest.approx(min((297 - 24) / 120, (210 - 24) / 80))
    assert lay.offset_mm == pytest.approx(((210 - 80 * lay.scale) / 2, 12.0))
    span = pts.max(axis=0) - pts.min(axis=0)  # the strokes span 110 x 70 mm of the canvas
    assert span == pytest.approx([70 * lay.scale, 110 * lay.scale], rel=0.02)


def test_layout_refuses_what_does_not_fit_unless_fitted(art):
    with pytest.raises(ParameterError, match=r"does not fit.*--fit"):
        layout_drawing(art, (100.0, 70.0), margin_mm=5)
    _, lay = layout_drawing(art, (100.0, 70.0), margin_mm=5, fit=True, rotate="no")
    assert lay.scale == pytest.approx(min(90 / 120, 60 / 80))
    prof = GcodeProfile(**{**load_profile("grbl").__dict__, "travel_mm": (100.0, 60.0)})
    with pytest.raises(ParameterError, match="travel"):
        plotter_job(art, profile=prof)
    job = plotter_job(art, profile=prof, fit=True, margin_mm=0)  # fitted into the travel
    assert (job.page.width_mm, job.page.height_mm) == (100.0, 60.0)


# --- pen wear -----------------------------------------------------------------------------------
def _banded() -> Stroke:
    """A zigzag path through alternating bands: 40 mm of dense tone (0.3 mm steps), then 40 mm of
    highlight (3 mm steps), and so on, as a chain of straight cubics."""
    steps = np.concatenate([np.full(133, 0.3) if k % 2 == 0 else np.full(13, 3.0) for k in range(12)])
    ang = np.where(np.arange(len(steps)) % 2 == 0, 0.3, -0.3)
    d = np.column_stack([steps * np.cos(ang), steps * np.sin(ang)])
    pts = np.vstack([[0.0, 0.0], np.cumsum(d, axis=0)])
    a, b = pts[:-1], pts[1:]
    return Stroke(pts, np.stack([a, a + (b - a) / 3, a + 2 * (b - a) / 3, b], axis=1))


def test_pen_runs_stay_within_the_limit_and_rebuild_the_path():
    s = _banded()
    lengths, geom = stroke_pieces(s)
    limit = 110.0
    runs = pen_run_pieces([s], limit)
    assert len(runs) == int(np.ceil(lengths.sum() / limit)) + 1  # cuts come a little early
    for run in runs:
        assert sum(float(stroke_pieces(p)[0].sum()) for _, _, p in run) <= limit + 1e-9
    parts = np.vstack([p.beziers for run in runs for _, _, p in run])
    np.testing.assert_array_equal(parts, geom)  # cut at joints: exactly the same segments
    # every cut sits in dense tone, between 0.3 mm pieces, where a restart is least visible
    for run in runs[1:]:
        _, off, _part = run[0]
        k = int(np.searchsorted(np.cumsum(lengths), off - 1e-9)) + 1  # first piece of the run
        assert lengths[k - 1] == pytest.approx(0.3)
        assert lengths[k] == pytest.approx(0.3)
    assert pen_runs([s], 1e9) == [[s]]
    with pytest.raises(ParameterError):
        pen_runs([s], 0.0)


def test_gcode_pauses_for_a_fresh_pen_and_svg_splits_layers(art, tmp_path):
    prof = load_profile("generic-z")
    text = drawing_to_gcode(art, profile=prof, max_length_m={"black": 0.15})
    total_black = sum(float(stroke_pieces(s)[0].sum()) for s in art.layers[1].strokes)
    n_runs = int(np.ceil(total_black / 150.0))
    assert text.count("fit a fresh black pen") >= n_runs - 1 >= 1
    assert "fit a fresh cyan pen" not in text
    from tspbot.export.svg import drawing_to_svg

    svg = drawing_to_svg(art, max_length_m=0.15)
    assert svg.count('inkscape:label="!2 black (fresh pen') >= 1
    with pytest.raises(ParameterError, match="magenta"):
        drawing_to_gcode(art, max_length_m={"magenta": 1.0})


def test_palette_max_length_m():
    pal = parse_palette({"pen": [{"name": "a", "color": "#000000", "max_length_m": 120}]})
    assert pal.pen_lengths == {"a": 120.0}
    with pytest.raises(InputError, match="max_length_m"):
        parse_palette({"pen": [{"name": "a", "color": "#000000", "max_length_m": -1}]})


# --- resuming -----------------------------------------------------------------------------------
def _sample(d: Drawing, per_piece: int = 400) -> list[np.ndarray]:
    """Every stroke's curve at ``per_piece`` uniform parameters per piece."""
    t = np.linspace(0, 1, per_piece)[:, None]
    out = []
    for layer in d.layers:
        for s in layer.strokes:
            g = stroke_pieces(s)[1]
            if g.ndim == 3:
                w = [(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3]
                out.append(sum(w[i][None] * g[:, i, None, :] for i in range(4)).reshape(-1, 2))
            else:
                out.append((g[:-1, None] + t[None] * (g[1:] - g[:-1])[:, None]).reshape(-1, 2))
    return out


@pytest.mark.parametrize("where", [DrawPosition(0, 0, 0.0), DrawPosition(0, 0, 137.3),
                                   DrawPosition(0, 1, 5.0), DrawPosition(1, 0, 400.0),
                                   DrawPosition(0, 2, 0.0)])
def test_until_and_from_rebuild_the_drawing(art, where):
    head, tail = drawing_until(art, where), drawing_from(art, where)
    assert total_length(head) + total_length(tail) == pytest.approx(total_length(art), rel=1e-9)
    # the two parts meet at the cut, and draw the same curve as the whole
    whole = np.vstack(_sample(art))
    joined = np.vstack(_sample(head) + _sample(tail))
    from scipy.spatial import cKDTree

    # within the sampling step (pieces are up to ~40 mm long: 0.1 mm apart at 400 per piece)
    assert cKDTree(whole).query(joined)[0].max() < 0.06
    assert cKDTree(joined).query(whole)[0].max() < 0.06


def test_cut_stroke_is_exact_de_casteljau():
    s = _tour(100, 4)
    a, b = cut_stroke(s, 55.5)
    assert np.allclose(a.beziers[-1, 3], b.beziers[0, 0])
    assert float(stroke_pieces(a)[0].sum()) == pytest.approx(55.5, rel=0.02)


def test_parse_from_forms_and_errors():
    assert parse_from("120").kind == "stroke"
    assert parse_from("stroke:7").value == 7
    assert parse_from("40%").value == pytest.approx(0.4)
    assert parse_from("12:30").value == 750
    assert parse_from("1:02:03").value == 3723
    assert parse_from("750s").value == 750
    assert parse_from("line:12").kind == "line"
    for bad in ("abc", "120%", "-3", "line:0"):
        with pytest.raises(ParameterError):
            parse_from(bad)


def _draw_lines(text: str) -> list[np.ndarray]:
    return [p for p in _polylines(text) if len(p) > 1]


@pytest.mark.parametrize("spec", ["1", "35%", "0:20", "LINE"])
def test_resumed_export_joined_with_its_prefix_reproduces_the_path(art, tmp_path, spec):
    prof = GcodeProfile(**{**load_profile("generic-z").__dict__, "decimals": 5})
    written = write_gcode(art, tmp_path / "full", profile=prof, single_file=True)
    index = json.loads(written[-1].read_text())
    if spec == "LINE":
        entries = index["files"]["drawing.gcode"]
        line = entries[0]["draw_line"] + 777  # a move in the middle of the first tour
        spec = f"{written[0]}:{line}"
        pos = resume_position(art, spec, index=index)
        assert pos.layer == 0
        assert pos.stroke == 0
        assert pos.offset_mm > 0
    else:
        pos = resume_position(art, spec, profile=prof)
    head = _draw_lines(drawing_to_gcode(drawing_until(art, pos), profile=prof))
    tail_text = drawing_to_gcode(drawing_from(art, pos), profile=prof)
    tail = _draw_lines(tail_text)
    full = _draw_lines(written[0].read_text())
    def length(ps):
        return sum(float(np.hypot(*np.diff(p, axis=0).T).sum()) for p in ps)
    assert length(head) + length(tail) == pytest.approx(length(full), rel=2e-4)
    from scipy.spatial import cKDTree

    joined = np.vstack(head + tail)
    dense = np.vstack([densify(p, 0.005) for p in full])
    assert cKDTree(dense).query(joined)[0].max() < 0.03  # within the flattening tolerance
    assert "resumed part-way" in tail_text
    rows = tail_text.splitlines()
    prompt = next(i for i, r in enumerate(rows) if r.startswith("M0 ; change to pen"))
    assert prompt < next(i for i, r in enumerate(rows) if r.startswith("G1 X"))  # the right pen first


def test_resume_line_at_a_move_resumes_at_its_start(art, tmp_path):
    prof = load_profile("generic-z")
    written = write_gcode(art, tmp_path, profile=prof, single_file=True)
    index = json.loads(written[-1].read_text())
    e = index["files"]["drawing.gcode"][0]
    text = written[0].read_text().splitlines()
    k = 300
    line = e["draw_line"] + k  # line numbers count from 1: this is draw move k
    move = text[line - 1]
    assert move.startswith("G1 X")
    pos = resume_position(art, f"{written[0]}:{line}", index=index)
    rest = drawing_to_gcode(drawing_from(art, pos), profile=prof).splitlines()
    x0, y0 = (float(w[1:]) for w in text[line - 2].split()[1:3])  # where move k starts
    travel = next(r for r in rest if r.startswith("G0 X"))
    tx, ty = (float(w[1:]) for w in travel.split()[1:3])
    assert (tx, ty) == pytest.approx((x0, y0), abs=2e-3)


def test_cli_export_gcode_resume_from_file_line(art, tmp_path):
    d = tmp_path / "art"
    art.save(d)
    r = CliRunner().invoke(main, ["export", "gcode", str(d), "--profile", "grbl", "--paper", "a4",
                                  "--fit", "--pen-length", "0.3m", "-o", str(tmp_path / "g")])
    assert r.exit_code == 0, r.output
    assert "estimated" in r.output
    assert "pen(s) of 0.3 m" in r.output
    f = tmp_path / "g" / "drawing-01-cyan.gcode"
    r = CliRunner().invoke(main, ["export", "gcode", str(d), "--profile", "grbl", "--from",
                                  f"{f}:900", "-o", str(tmp_path / "g2")])
    assert r.exit_code == 0, r.output
    assert "resuming at layer 0" in r.output
    text = (tmp_path / "g2" / "drawing-01-cyan.gcode").read_text()
    assert "resumed part-way" in text
    r = CliRunner().invoke(main, ["export", "gcode", str(d), "--paper", "50x40mm", "-o",
                                  str(tmp_path / "g3")])
    assert r.exit_code != 0
    assert "does not fit" in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "g3").exists()


# --- time model ---------------------------------------------------------------------------------
def _machine(**kw) -> GcodeProfile:
    base = load_profile("generic-z").__dict__
    return GcodeProfile(**{**base, "feed_draw": 6000.0, "accel_mm_s2": 1000.0, "max_rate_mm_min": 1e6,
                           "junction_deviation_mm": 0.0, "planner_blocks": 0, **kw})


def test_time_model_square_against_hand_computed_trapezoids():
    square = np.array([[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]], float)
    # v = 100 mm/s, a = 1000 mm/s²: each side accelerates over 5 mm in 0.1 s, cruises 90 mm in
    # 0.9 s and brakes in 0.1 s (corners stop with no junction deviation): 4 × 1.1 s
    assert polyline_time(square, _machine()) == pytest.approx(4.4, rel=1e-9)
    small = square * 0.02  # 2 mm sides: triangles peaking at sqrt(a L) = 44.7 mm/s
    assert polyline_time(small, _machine()) == pytest.approx(4 * 2 * np.sqrt(1000 * 2) / 1000, rel=1e-9)
    # a corner with junction deviation d: v_j^2 = a d sin(θ/2)/(1 - sin(θ/2)) at 90°
    d = 0.05
    s = np.sin(np.pi / 4)
    vj = np.sqrt(1000 * d * s / (1 - s))
    ell = np.array([[0, 0], [100, 0], [100, 100]], float)
    t_side = (100 / 1000) + (100 - vj) / 1000 + (100 - (100**2 / 2000 + (100**2 - vj**2) / 2000)) / 100
    assert polyline_time(ell, _machine(junction_deviation_mm=d)) == pytest.approx(2 * t_side, rel=1e-9)
    # per-axis rate: a diagonal is capped by the axis rate / cos 45°
    diag = np.array([[0, 0], [300, 300]], float)
    slow = _machine(max_rate_mm_min=(3000.0, 3000.0))  # 50 mm/s per axis: 70.7 mm/s along
    v = 50 * np.sqrt(2)
    a = 1000 * np.sqrt(2)
    L = 300 * np.sqrt(2)
    assert polyline_time(diag, slow) == pytest.approx(2 * v / a + (L - v * v / a) / v, rel=1e-9)


def test_plot_time_is_slower_than_length_over_feed_on_a_tour(art):
    est = plot_time(art, load_profile("grbl"))
    assert est.total_s > est.naive_s > 0
    d = est.as_dict()
    assert d["plotter_min"] == pytest.approx(est.total_s / 60, abs=0.01)
    assert [p["pen"] for p in d["pens"]] == ["cyan", "black"]
    assert d["pens"][0]["ink_m"] == pytest.approx(
        sum(float(stroke_pieces(s)[0].sum()) for s in art.layers[0].strokes) / 1000, rel=1e-2)


def test_position_at_length_bounds(art):
    total = total_length(art)
    assert position_at_length(art, 0.0) == DrawPosition(0, 0, 0.0)
    end = position_at_length(art, 2 * total)
    assert end.layer == 1
    with pytest.raises(ParameterError, match="strokes"):
        resume_position(art, "99")
