from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.drawing import Drawing, Layer, Pen, Stroke
from tspbot.errors import InputError, ParameterError
from tspbot.geometry import flatten_chain, flatten_chain_reference, pieces_per_segment
from tspbot.export.gcode import (
    GcodeProfile,
    drawing_to_gcode,
    list_profiles,
    load_profile,
    render_template,
    write_gcode,
)

_WORD = re.compile(r"([A-Z])([-+]?\d*\.?\d+)")


def parse(text: str, profile: GcodeProfile) -> dict:
    """A small G-code reader: follows X/Y through G0/G1/G5 and the pen state through the profile's
    pen commands; returns drawn length, travel, pen events, pauses and drawn polylines (machine units)."""
    fields = dict(profile.vars)
    up = render_template(profile.pen_up, fields).splitlines()
    down = render_template(profile.pen_down, fields).splitlines()
    x = y = 0.0
    pen_down = False
    drawn, travel, events, pauses, lines = 0.0, 0.0, [], 0, []
    cur: list = []
    for raw in text.splitlines():
        line = raw.split(";")[0].strip()
        if not line:
            continue
        if line == up[0]:
            if pen_down and cur:
                lines.append(np.array(cur))
            pen_down, cur = False, []
            events.append("up")
            continue
        if line == down[0]:
            pen_down, cur = True, [(x, y)]
            events.append("down")
            continue
        words = dict(_WORD.findall(line.split(" ", 1)[1] if " " in line else ""))
        code = line.split()[0]
        if code == "M0":
            pauses += 1
            assert not pen_down, "paused with the pen down"
        if code in ("G0", "G1", "G5") and ("X" in words or "Y" in words):
            nx, ny = float(words.get("X", x)), float(words.get("Y", y))
            if code == "G5":
                assert pen_down
                b = np.array(
                    [
                        [x, y],
                        [x + float(words["I"]), y + float(words["J"])],
                        [nx + float(words["P"]), ny + float(words["Q"])],
                        [nx, ny],
                    ]
                )
                p = flatten_chain(b[None], 1e-4)
                drawn += float(np.hypot(*np.diff(p, axis=0).T).sum())
                cur += p[1:].tolist()
            else:
                seg = float(np.hypot(nx - x, ny - y))
                if pen_down:
                    assert code == "G1", "rapid move with the pen down"
                    drawn += seg
                    cur.append((nx, ny))
                else:
                    travel += seg
            x, y = nx, ny
    assert not pen_down, "program ends with the pen down"
    return {"drawn": drawn, "travel": travel, "events": events, "pauses": pauses, "lines": lines}


def drawing_length(drawing: Drawing, pens=None) -> float:
    total = 0.0
    for layer in drawing.layers:
        if pens and layer.pen.name not in pens:
            continue
        for s in layer.strokes:
            if s.beziers is not None:
                p = flatten_chain(s.beziers, 1e-5)
            else:
                p = np.vstack([s.points, s.points[:1]]) if s.closed else s.points
            total += float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
    return total


def test_shipped_profiles_load():
    names = list_profiles()
    assert {"generic-z", "generic-z-g5", "grbl", "grbl-servo", "marlin", "marlin-servo"} <= set(names)
    for n in names:
        assert load_profile(n).name == n


@pytest.mark.parametrize("name", list_profiles())
def test_round_trip_single_file(drawing, name):
    prof = load_profile(name)
    out = parse(drawing_to_gcode(drawing, profile=name), prof)
    assert out["drawn"] == pytest.approx(drawing_length(drawing), rel=1e-3)
    n_strokes = sum(len(layer.strokes) for layer in drawing.layers)
    assert out["events"].count("down") == n_strokes
    assert out["events"][1:] == ["down", "up"] * n_strokes  # header lifts, then strict pairs
    assert out["pauses"] == len(drawing.layers) - 1


def test_flip_and_origin(drawing):
    base = load_profile("generic-z")
    prof = GcodeProfile(**{**base.__dict__, "origin_mm": (100.0, 50.0), "flip_y": True})
    first = parse(drawing_to_gcode(drawing, profile=prof), prof)["lines"][0]
    # the first stroke starts at drawing (10, 10): machine (110, 50 + 80 - 10)
    assert first[0] == pytest.approx([110.0, 120.0])
    prof2 = GcodeProfile(**{**base.__dict__, "flip_y": False})
    assert parse(drawing_to_gcode(drawing, profile=prof2), prof2)["lines"][0][0] == pytest.approx(
        [10, 10]
    )


def test_inch_units(drawing):
    base = load_profile("generic-z")
    prof = GcodeProfile(**{**base.__dict__, "units": "inch"})
    text = drawing_to_gcode(drawing, profile=prof)
    assert "G20" in text
    assert "G21" not in text
    assert parse(text, prof)["drawn"] * 25.4 == pytest.approx(drawing_length(drawing), rel=2e-3)


def test_one_file_per_pen(drawing, tmp_path):
    paths = write_gcode(drawing, tmp_path, profile="marlin-servo")
    assert [p.name for p in paths] == [
        "drawing-01-cyan.gcode",
        "drawing-02-magenta-pen.gcode",
        "drawing-03-black.gcode",
        "drawing.resume.json",
    ]
    prof = load_profile("marlin-servo")
    for p, layer in zip(paths[:-1], drawing.layers, strict=True):
        out = parse(p.read_text(), prof)
        assert out["pauses"] == 0
        assert out["drawn"] == pytest.approx(
            drawing_length(drawing, [layer.pen.name]), rel=1e-3, abs=1e-9
        )
    single = write_gcode(drawing, tmp_path, profile="marlin-servo", single_file=True)
    assert [p.name for p in single] == ["drawing.gcode", "drawing.resume.json"]
    assert "M0 ; change to pen 2 magenta pen" in single[0].read_text()


def test_dwell_after_pen_moves(drawing):
    text = drawing_to_gcode(drawing, profile="grbl-servo").splitlines()
    moves = [i for i, line in enumerate(text) if line in ("M3 S30", "M3 S50")]
    assert len(moves) == 1 + 2 * 4  # the header's lift, then down and up for each of 4 strokes
    assert all(text[i + 1] == "G4 P0.2" for i in moves)


def test_bad_profiles(tmp_path):
    with pytest.raises(ParameterError, match="unknown G-code profile"):
        load_profile("no-such-plotter")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\npen_up = "G0 Z{zz}"\npen_down = "G1 Z0"\n')
    with pytest.raises(ParameterError, match="zz"):
        load_profile(bad)
    bad.write_text('name = "x"\npen_up = "M5"\npen_down = "M3"\nfeed_draw = -1\n')
    with pytest.raises(ParameterError, match="feed_draw"):
        load_profile(bad)
    bad.write_text('name = "x"\npen_up = "M5"\npen_down = "M3"\nspeed = 1\n')
    with pytest.raises(InputError, match="speed"):
        load_profile(bad)
    bad.write_text("name = \n")
    with pytest.raises(InputError, match="TOML"):
        load_profile(bad)


def test_unknown_pen(drawing):
    with pytest.raises(ParameterError, match="no pen"):
        drawing_to_gcode(drawing, pens=["orange"])


# --- the flattening kernel ---------------------------------------------------------------------


def _chain(v: list[float], m: int) -> np.ndarray:
    b = np.array(v).reshape(m, 4, 2)
    b[1:, 0] = b[:-1, 3]  # a chain: each segment starts where the previous one ends
    return b


beziers = st.integers(1, 6).flatmap(
    lambda m: st.lists(st.floats(-100, 100), min_size=8 * m, max_size=8 * m).map(
        lambda v: _chain(v, m)
    )
)


@settings(max_examples=40, deadline=None)
@given(beziers, st.sampled_from([0.5, 0.05, 0.005]))
def test_flatten_matches_reference_and_tolerance(b, tol):
    p = flatten_chain(b, tol)
    np.testing.assert_allclose(p, flatten_chain_reference(b, tol), atol=1e-9)
    # every dense sample of the curve is within tol of the polyline
    from shapely.geometry import LineString, Point

    n = pieces_per_segment(b, tol)
    assert len(p) == 1 + n.sum()
    if len(p) < 2 or np.ptp(p, axis=0).max() < 1e-9:  # shapely needs a non-degenerate line
        return
    line = LineString(p)
    dense = flatten_chain_reference(b, tol / 50)
    dist = max(line.distance(Point(q)) for q in dense[:: max(1, len(dense) // 400)])
    assert dist <= tol * 1.001 + 1e-9


strokes = st.lists(
    st.tuples(
        st.lists(st.tuples(st.floats(0, 150), st.floats(0, 100)), min_size=1, max_size=12),
        st.booleans(),
    ),
    min_size=1,
    max_size=5,
)


@settings(max_examples=30, deadline=None)
@given(strokes, st.sampled_from(["generic-z", "marlin-servo", "grbl-servo"]))
def test_random_polylines_round_trip(spec, name):
    layer = Layer(Pen("k", "#000000"), [Stroke(np.array(p), closed=c) for p, c in spec])
    d = Drawing(150, 100, [layer])
    prof = load_profile(name)
    out = parse(drawing_to_gcode(d, profile=prof), prof)
    assert out["drawn"] == pytest.approx(
        drawing_length(d), rel=1e-4, abs=2e-3 * sum(len(p) for p, _ in spec)
    )
    assert out["events"].count("down") == len(spec)
    # every drawn vertex is a drawing vertex, y flipped (machine y up)
    want = np.vstack([np.array(p) for p, _ in spec]) * [1, -1] + [0, 100]
    got = np.vstack(out["lines"])
    assert np.abs(got[:, None, :] - want[None]).max(axis=2).min(axis=1).max() <= 6e-4
