"""Progress and time remaining of long runs, for the terminal (``tspbot art``, ``plan``, ``demo``)
and the web app alike.

:func:`tspbot.pipeline.art` reports each finished stage as a line (``colour ...``, ``stipple ...``,
``tour <pen> ...``, ``path <pen> ...``) and through its ``on_stage`` hook; :class:`ArtEstimate`
turns those into the share of the work done and the seconds left, from per-point rates of each
stage (defaults measured on a 2-core machine, refined by :class:`Rates` from finished runs).
:class:`TerminalProgress` shows it: a bar redrawn in place with the time remaining on a terminal,
plain time-stamped lines otherwise, nothing with ``--quiet``.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from typing import Any, TextIO

__all__ = ["ArtEstimate", "PlanEstimate", "Rates", "TerminalProgress", "drawn_pens"]

#: Seconds per stipple of each stage on the 2-core reference machine (``tspbot demo``-sized runs).
DEFAULT_RATES = {"stipple": 2.5e-4, "tour": 1.3e-3, "path": 1.1e-4}
DEFAULT_COLOUR_S = 2.0
DEFAULT_FINISH_S = 10.0

_STAGE_LINE = re.compile(r"^(colour|stipple|tour|path|wrote)\s")


class Rates:
    """Seconds per stipple of each stage, learnt from finished runs (median of the last few)."""

    def __init__(self) -> None:
        self._seen: dict[str, list[float]] = {k: [] for k in DEFAULT_RATES}
        self.colour_s = DEFAULT_COLOUR_S
        self.finish_s = DEFAULT_FINISH_S
        self._lock = threading.Lock()

    def rate(self, stage: str) -> float:
        """Seconds per point of ``stage`` (``stipple``, ``tour``, ``path``)."""
        with self._lock:
            seen = sorted(self._seen[stage][-5:])
        return seen[len(seen) // 2] if seen else DEFAULT_RATES[stage]

    def learn(self, report: dict[str, Any], finish_s: float) -> None:
        """Take the rates of a finished run's ``report.json`` and its writing time."""
        t = report.get("totals", {})
        n = max(1, int(t.get("points") or 0))
        with self._lock:
            if n >= 500:
                self._seen["stipple"].append(float(t.get("stipple_wall_s", 0.0)) / n)
                self._seen["tour"].append(float(t.get("tsp_s", 0.0)) / n)
                path_s = sum(float(la.get("path_s", 0.0)) for la in report.get("layers", []))
                self._seen["path"].append(path_s / n)
            self.colour_s = float(t.get("colour_s", self.colour_s))
            self.finish_s = finish_s


def drawn_pens(sep: Any, counts: Any) -> list[int]:
    """Indices of the pens that get points (those art() stipples and tours, in order)."""
    if counts is None:
        return list(range(len(sep.pens)))
    return [k for k, c in enumerate(counts) if int(c) > 0]


class _Estimate:
    """Share done and seconds left of a run, from a model of the work left (:meth:`_remaining`),
    renewed at each piece of news (:meth:`_update`) and counted down between them."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.fraction = 0.0
        self.stage: str | None = None
        self._left_at = (self.t0, self._remaining())

    def _remaining(self) -> float:
        raise NotImplementedError

    def _update(self) -> None:
        left = max(0.0, self._remaining())
        self._left_at = (time.perf_counter(), left)
        elapsed = self.elapsed_s()
        frac = elapsed / (elapsed + left) if left > 0 else 0.99
        self.fraction = max(self.fraction, min(0.99, frac))  # the bar never goes back

    def remaining_s(self) -> float:
        """Seconds left: the estimate at the last news, less the time since (not below 0)."""
        at, left = self._left_at
        return max(0.0, left - (time.perf_counter() - at))

    def elapsed_s(self) -> float:
        return time.perf_counter() - self.t0

    def live_fraction(self) -> float:
        """:attr:`fraction` moved on by the time spent since the last news (below 0.99)."""
        e, left = self.elapsed_s(), self.remaining_s()
        return max(self.fraction, min(0.99, e / (e + left) if left > 0 else 0.99))


class ArtEstimate(_Estimate):
    """The state of one art run: which stages are done, and what is left.

    Feed it :func:`~tspbot.pipeline.art`'s progress lines (:meth:`line`) and stage events
    (:meth:`stage`); read :attr:`fraction` (never decreasing), :meth:`remaining_s` and
    :meth:`next_stage`.
    """

    def __init__(self, rates: Rates | None = None, points_hint: int | None = None) -> None:
        self.rates = rates or Rates()
        self.n = points_hint
        self.counts: dict[str, int] = {}  # points per drawn pen, in drawing order
        self.done: dict[str, set[str]] = {"stipple": set(), "tour": set(), "path": set()}
        super().__init__()

    def _n(self) -> int:
        return sum(self.counts.values()) or self.n or 20_000

    def _remaining(self) -> float:
        r, n = self.rates, self._n()
        if not self.counts:  # before the colour stage has reported
            return (r.colour_s + n * (r.rate("stipple") + r.rate("tour") + r.rate("path"))
                    + r.finish_s)
        left = r.finish_s
        if not self.done["stipple"]:
            left += n * r.rate("stipple")
        for pen, c in self.counts.items():
            left += c * ((pen not in self.done["tour"]) * r.rate("tour")
                         + (pen not in self.done["path"]) * r.rate("path"))
        return left

    def line(self, msg: str) -> str | None:
        """Take a progress line; returns its stage name (None for other lines)."""
        m = _STAGE_LINE.match(msg)
        stage = m.group(1) if m else None
        if stage:
            self.stage = stage
        self._update()
        return stage

    def next_stage(self, stage: str | None) -> tuple[str | None, float | None]:
        """The stage after ``stage`` and its estimated seconds."""
        r = self.rates
        if stage == "colour":
            return "stipple every pen", self._n() * r.rate("stipple")
        if stage not in ("stipple", "tour", "path"):
            return None, None
        for pen, c in self.counts.items():  # the first pen whose tour or path is still to do
            if pen not in self.done["tour"]:
                return f"tour {pen}", c * r.rate("tour")
            if pen not in self.done["path"]:
                return f"path {pen}", c * r.rate("path")
        return "fidelity and files", r.finish_s

    def stage_event(self, ev: Any) -> None:
        """``art()``'s stage hook (:class:`tspbot.pipeline.StageEvent`): counts and done stages."""
        if ev.stage == "colour":
            drawn = drawn_pens(ev.separation, ev.counts)
            self.counts = {ev.separation.pens[k].name: int(ev.counts[k]) if ev.counts is not None
                           else 0 for k in drawn}
        elif ev.pen is not None and ev.stage in self.done:
            self.done[ev.stage].add(ev.pen.name)


#: Seconds of each robot-planning stage on the 2-core reference machine: per placed pose (placing,
#: the motion), and a fixed part plus a part per second of the plan's own duration (gates, replay,
#: writing the outputs); fitted to ``tspbot plan`` on dual-ur5e of a 3,000-point drawing (28.6k
#: poses, 4.6 and 12.2 min plans), with issue 26's stage times of the 81k-point Starry Night
#: (41 min: validation 15.5 s, replay 11.6 s, writing 50 s) for the larger plans.
PLAN_RATES = {"place_per_pose": 4e-5, "motion_per_pose": 1.5e-4, "plan_s_per_pose": 0.012,
              "validate_s": 0.5, "validate_per_plan_s": 6e-3, "simulate_s": 2.0,
              "simulate_per_plan_s": 4e-3, "write_s": 3.0, "write_per_plan_s": 1.8e-2}
_PLAN_LINE = re.compile(r"^(split|place|motion|validate|simulate|wrote)\s")
_POSES = re.compile(r"([\d,]+) poses")
_PLAN_MIN = re.compile(r"([\d.]+) min of drawing")


class PlanEstimate(_Estimate):
    """The state of one robot plan (``tspbot plan``): the stages done and the seconds left.

    Same interface as :class:`ArtEstimate` (:meth:`line`, :meth:`remaining_s`, :meth:`live_fraction`,
    :attr:`stage`) for :class:`TerminalProgress`. The work is sized by the placed poses (from the
    ``place`` line) and the plan's duration (from the ``motion`` line); :meth:`motion_fraction`
    (the planner's share of strokes done) moves the estimate on while the motion is planned.
    """

    def __init__(self, rates: dict[str, float] | None = None) -> None:
        self.r = dict(PLAN_RATES, **(rates or {}))
        self.poses: int | None = None
        self.plan_s: float | None = None
        self.done: set[str] = set()
        self.motion_done = 0.0
        super().__init__()

    def _remaining(self) -> float:
        r = self.r
        n = self.poses or 20_000
        plan_s = self.plan_s if self.plan_s is not None else n * r["plan_s_per_pose"]
        left = 0.0
        if "place" not in self.done:
            left += n * r["place_per_pose"]
        if "motion" not in self.done:
            left += n * r["motion_per_pose"] * (1.0 - self.motion_done)
        for stage in ("validate", "simulate", "write"):
            if stage not in self.done:
                left += r[f"{stage}_s"] + plan_s * r[f"{stage}_per_plan_s"]
        return left

    def line(self, msg: str) -> str | None:
        """Take a progress line of :func:`tspbot.pipeline.plan`; returns its stage (or None)."""
        m = _PLAN_LINE.match(msg)
        stage = m.group(1) if m else None
        if stage == "place":
            p = _POSES.search(msg)
            if p:
                self.poses = int(p.group(1).replace(",", ""))
        elif stage == "motion":
            p = _PLAN_MIN.search(msg)
            if p:
                self.plan_s = 60.0 * float(p.group(1))
            self.motion_done = 1.0
        if stage:
            self.stage = {"place": "motion", "motion": "validate", "validate": "simulate",
                          "simulate": "write"}.get(stage, stage)
            self.done.add("write" if stage == "wrote" else stage)
        self._update()
        return stage

    def motion_fraction(self, f: float) -> None:
        """The motion planner's share of its strokes done (0..1)."""
        self.motion_done = min(max(float(f), self.motion_done), 1.0)
        self._update()


def _clock(s: float) -> str:
    s = max(0, round(s))
    return f"{s // 60}:{s % 60:02d}" if s < 3600 else f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class TerminalProgress:
    """The progress of a CLI run on standard error.

    On a terminal: a bar with the share done, the current stage and the time remaining, redrawn
    in place twice a second, with each stage's line printed above it. Elsewhere (a log file, CI):
    one plain line per stage with the elapsed time and the time remaining. Use it as the
    ``progress`` callback, ``on_stage`` as art()'s stage hook, and :meth:`close` at the end.
    """

    def __init__(self, *, points_hint: int | None = None, stream: TextIO | None = None,
                 tty: bool | None = None, estimate: bool | str = True) -> None:
        self.out = stream or sys.stderr
        self.tty = self.out.isatty() if tty is None else tty
        self.est: ArtEstimate | PlanEstimate | None = (
            PlanEstimate() if estimate == "plan" else ArtEstimate(points_hint=points_hint) if estimate else None)
        self.t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._bar_shown = False
        self._thread = None
        if self.tty:
            self._thread = threading.Thread(target=self._tick, daemon=True, name="tspbot-progress")
            self._thread.start()

    def __call__(self, msg: str) -> None:
        stage = self.est.line(msg) if self.est is not None else None
        elapsed = time.perf_counter() - self.t0
        with self._lock:
            if self.tty:
                self._clear()
                self.out.write(f"[{elapsed:7.1f} s] {msg}\n")
                self._draw()
            else:
                left = ""
                if self.est is not None and stage and stage != "wrote":
                    left = f"  (about {_clock(self.est.remaining_s())} left)"
                self.out.write(f"[{elapsed:7.1f} s] {msg}{left}\n")
            self.out.flush()

    def on_stage(self, ev: Any) -> None:
        if isinstance(self.est, ArtEstimate):
            self.est.stage_event(ev)

    def on_fraction(self, f: float) -> None:
        """The robot planner's share of its strokes done (``tspbot plan``)."""
        if isinstance(self.est, PlanEstimate):
            self.est.motion_fraction(f)

    def _clear(self) -> None:
        if self._bar_shown:
            self.out.write("\r\x1b[2K")
            self._bar_shown = False

    def _draw(self) -> None:
        if self.est is None:
            return
        frac = self.est.live_fraction()
        n = int(24 * frac)
        left = self.est.remaining_s()
        self.out.write(f"\r[{'#' * n}{'.' * (24 - n)}] {100 * frac:3.0f} %  "
                       f"{self.est.stage or 'starting':<8s} about {_clock(left)} left")
        self._bar_shown = True

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            with self._lock:
                self._clear()
                self._draw()
                self.out.flush()

    def close(self) -> None:
        """Stop redrawing and remove the bar."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with self._lock:
            self._clear()
            self.out.flush()
