"""Progress lines and the terminal bar with the time remaining (issue 20)."""

from __future__ import annotations

import io
import time

from tspbot.progress import ArtEstimate, Rates, TerminalProgress


class _Ev:
    def __init__(self, stage, pen=None, counts=None, sep=None):
        self.stage, self.pen, self.counts, self.separation = stage, pen, counts, sep


class _Pen:
    def __init__(self, name):
        self.name = name


class _Sep:
    def __init__(self):
        self.pens = [_Pen("cyan"), _Pen("black")]


def _feed(bar):
    bar("colour    cmyk: 2 pen(s) [cyan, black] in 0.1 s")
    bar.on_stage(_Ev("colour", counts=[6000, 4000], sep=_Sep()))
    bar("stipple   cyan: 6,000 points in 1.0 s")
    bar.on_stage(_Ev("stipple", _Pen("cyan")))
    bar("tour      cyan: 3.1 m in 2.0 s")
    bar.on_stage(_Ev("tour", _Pen("cyan")))


def test_estimate_counts_down_as_stages_finish():
    est = ArtEstimate(Rates(), points_hint=10_000)
    first = est.remaining_s()
    est.line("colour    cmyk: 2 pen(s) in 0.1 s")
    est.stage_event(_Ev("colour", counts=[6000, 4000], sep=_Sep()))
    est.line("stipple   cyan: 6,000 points")
    est.stage_event(_Ev("stipple", _Pen("cyan")))
    est.stage_event(_Ev("tour", _Pen("cyan")))
    est.line("tour      cyan: 3.1 m")
    after = est.remaining_s()
    assert 0 < after < first
    assert est.next_stage("tour") == ("path cyan", 6000 * Rates().rate("path"))
    f = est.fraction
    est.line("path      cyan: 6,000 -> 5,800 points")
    assert est.fraction >= f  # never goes back


def test_plain_lines_when_not_a_terminal():
    out = io.StringIO()
    bar = TerminalProgress(points_hint=10_000, stream=out, tty=False)
    _feed(bar)
    bar.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 3
    assert all(line.startswith("[") for line in lines)
    assert all("left)" in line for line in lines)
    assert "\r" not in out.getvalue()


def test_bar_redrawn_in_place_on_a_terminal():
    out = io.StringIO()
    bar = TerminalProgress(points_hint=10_000, stream=out, tty=True)
    _feed(bar)
    time.sleep(0.7)  # the bar is redrawn twice a second between stages
    bar.close()
    text = out.getvalue()
    assert text.count("\r[") >= 4
    assert " left" in text
    assert "%" in text
    assert text.endswith("\r\x1b[2K")  # closed: the bar is wiped, the stage lines stay
    assert "tour      cyan: 3.1 m in 2.0 s\n" in text


def test_cli_progress_is_silent_when_quiet(capsys):
    from tspbot.cli import _progress

    with _progress(True) as say:
        assert say is None
    with _progress(False, art_points=1000, estimate=True) as say:
        say("colour    cmyk: 1 pen(s) in 0.1 s")
    err = capsys.readouterr().err
    assert "colour    cmyk" in err
    assert "left" in err


def test_plan_estimate_sizes_the_work_and_follows_the_planner():
    from tspbot.progress import PLAN_RATES, PlanEstimate

    est = PlanEstimate()
    est.line("place     dual-ur5e: canvas 200 x 200 mm, 1 region(s), 100,000 poses in 1.08 s")
    r = PLAN_RATES
    after_place = est.remaining_s()
    # motion, then the gates, replay and files for a plan of 100k poses x the per-pose duration
    plan_s = 100_000 * r["plan_s_per_pose"]
    expect = 100_000 * r["motion_per_pose"] + sum(r[f"{k}_s"] + plan_s * r[f"{k}_per_plan_s"]
                                                 for k in ("validate", "simulate", "write"))
    assert abs(after_place - expect) < 0.5
    est.motion_fraction(0.5)
    assert est.remaining_s() < after_place - 0.4 * 100_000 * r["motion_per_pose"]
    f = est.fraction
    est.motion_fraction(0.2)  # a late, smaller share does not move the estimate back
    assert est.fraction >= f
    est.line("motion    2 arm(s), 10.0 min of drawing, planned in 7.17 s")
    assert abs(est.remaining_s() - sum(r[f"{k}_s"] + 600 * r[f"{k}_per_plan_s"]
                                       for k in ("validate", "simulate", "write"))) < 0.5
    for msg in ("validate  ok: limits", "simulate  max deviation 0.036 mm", "wrote     /tmp/x"):
        est.line(msg)
    assert est.remaining_s() == 0.0
    assert est.stage == "wrote"


def test_plan_progress_lines_say_the_time_left():
    out = io.StringIO()
    bar = TerminalProgress(stream=out, tty=False, estimate="plan")
    bar("place     dual-ur5e: canvas 200 x 200 mm, 1 region(s), 28,610 poses in 1.52 s")
    bar.on_fraction(0.5)
    bar("motion    2 arm(s), 4.6 min of drawing, planned in 7.17 s")
    bar.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert all("left)" in line for line in lines)
