"""How long a plotter takes to draw a drawing: a motion-planner model with acceleration.

A plotter's firmware (GRBL, Marlin) does not move at the programmed feed: it plans each straight
block with a trapezoidal speed profile under the machine's acceleration, slows down at corners to
the speed its junction-deviation rule allows, and can only look ahead a fixed number of blocks, so
that it must always be able to stop at the end of the blocks it holds. A TSP tour flattened for
G-code is hundreds of thousands of short blocks with corners between them, so ``length / feed``
is optimistic; :func:`plot_time` replays the same model the firmware uses:

* per block: the top speed is the feed, capped per axis by ``max_rate_mm_min``; the acceleration is
  the largest along the block that keeps every axis within its own ``accel_mm_s2``;
* at a joint between blocks: GRBL's junction-deviation limit
  ``v² = a δ sin(θ/2) / (1 − sin(θ/2))`` (θ the angle between the blocks' directions, δ
  ``junction_deviation_mm``), and never faster than either block;
* look-ahead: the entry speed of a block lets the machine stop within the next ``planner_blocks``
  blocks (0: unlimited look-ahead);
* a pen-down run starts and ends at rest; travel (``G0`` at ``rapid_mm_min``, or ``G1`` at
  ``feed_travel``) is one block from rest to rest; each pen move costs ``pen_move_s`` plus the
  profile's dwell.

Jerk (Marlin's junction jerk, S-curves) is not modelled: it changes corner speeds by a few per cent
on the gentle corners of a smoothed tour. :class:`PlotTime` also carries the naive ``length /
feed`` figure so the two can be compared.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np

from tspbot.drawing import Drawing
from tspbot.geometry import stroke_polyline

__all__ = ["PenTime", "PlotTime", "format_duration", "plot_time", "polyline_time", "stroke_times"]


@dataclass(frozen=True)
class PenTime:
    """Time and length figures of one pen's layer (seconds, mm)."""

    pen: str
    strokes: int
    draw_mm: float
    travel_mm: float
    draw_s: float
    travel_s: float
    pen_moves_s: float
    naive_s: float

    @property
    def total_s(self) -> float:
        """Drawing, travel and pen moves."""
        return self.draw_s + self.travel_s + self.pen_moves_s


@dataclass(frozen=True)
class PlotTime:
    """The estimate of a whole program: per pen and in total.

    Attributes
    ----------
    pens : list of PenTime
        In drawing order.
    model : dict
        The machine figures the estimate used (acceleration, junction deviation, look-ahead).
    """

    pens: list[PenTime] = field(default_factory=list)
    model: dict[str, float] = field(default_factory=dict)

    @property
    def total_s(self) -> float:
        """Whole program, seconds (pen changes by the operator not counted)."""
        return float(sum(p.total_s for p in self.pens))

    def subset(self, pens: Sequence[str]) -> PlotTime:
        """The estimate of only ``pens`` (those of one per-pen file)."""
        return PlotTime([p for p in self.pens if p.pen in set(pens)], dict(self.model))

    @property
    def naive_s(self) -> float:
        """``length / feed`` for drawing and travel plus the dwells: what a simple estimate says."""
        return float(sum(p.naive_s for p in self.pens))

    def as_dict(self) -> dict[str, object]:
        """Plain figures for ``report.json`` (minutes as ``plotter_min``)."""
        return {
            "plotter_min": round(self.total_s / 60.0, 2),
            "naive_min": round(self.naive_s / 60.0, 2),
            "model": dict(self.model),
            "pens": [
                {
                    "pen": p.pen,
                    "strokes": p.strokes,
                    "ink_m": round(p.draw_mm / 1000.0, 3),
                    "travel_m": round(p.travel_mm / 1000.0, 3),
                    "draw_min": round(p.draw_s / 60.0, 2),
                    "travel_min": round(p.travel_s / 60.0, 2),
                    "pen_moves_min": round(p.pen_moves_s / 60.0, 2),
                    "plotter_min": round(p.total_s / 60.0, 2),
                    "naive_min": round(p.naive_s / 60.0, 2),
                }
                for p in self.pens
            ],
        }


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` (or ``m:ss`` under an hour)."""
    s = max(0, round(float(seconds)))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


@numba.njit(cache=True, nogil=True)
def _block_time(length: float, v0: float, v1: float, vmax: float, a: float) -> float:
    # trapezoid when there is room to cruise, else a triangle with its peak below vmax
    da = (vmax * vmax - v0 * v0) / (2.0 * a)
    dd = (vmax * vmax - v1 * v1) / (2.0 * a)
    if da + dd <= length:
        return (vmax - v0) / a + (vmax - v1) / a + (length - da - dd) / vmax
    vp = np.sqrt(max((2.0 * a * length + v0 * v0 + v1 * v1) / 2.0, 0.0))
    return max(vp - v0, 0.0) / a + max(vp - v1, 0.0) / a


@numba.njit(cache=True, nogil=True)
def _polyline_times(
    p: np.ndarray, feed: float, ax: float, ay: float, rx: float, ry: float, delta: float, blocks: int
) -> np.ndarray:  # pragma: no cover - compiled
    """Time (s) at which the machine passes each vertex of ``p``, from rest at ``p[0]``."""
    n = p.shape[0]
    out = np.zeros(max(n, 1))
    m = n - 1
    if m < 1:
        return out
    length = np.empty(m)
    ux = np.empty(m)
    uy = np.empty(m)
    vmax = np.empty(m)
    acc = np.empty(m)
    vertex = np.empty(m, np.int64)  # block k ends at vertex[k]
    k = 0
    for i in range(m):
        dx = p[i + 1, 0] - p[i, 0]
        dy = p[i + 1, 1] - p[i, 1]
        ln = np.sqrt(dx * dx + dy * dy)
        if ln <= 1e-9:  # firmware drops zero-length blocks
            continue
        cx = abs(dx) / ln
        cy = abs(dy) / ln
        length[k] = ln
        ux[k] = dx / ln
        uy[k] = dy / ln
        v = feed
        a = 1e300
        if cx > 1e-12:
            v = min(v, rx / cx)
            a = min(a, ax / cx)
        if cy > 1e-12:
            v = min(v, ry / cy)
            a = min(a, ay / cy)
        vmax[k] = v
        acc[k] = a
        vertex[k] = i + 1
        k += 1
    m = k
    if m == 0:
        return out
    # vj[i]: largest speed at the joint before block i (vj[0] = vj[m] = 0: from and to rest)
    vj = np.zeros(m + 1)
    for i in range(1, m):
        cos_t = -(ux[i - 1] * ux[i] + uy[i - 1] * uy[i])
        lim = min(vmax[i - 1], vmax[i])
        if cos_t > -0.999999:
            if cos_t >= 0.999999:
                lim = 0.0  # a full reversal stops
            else:
                s = np.sqrt(0.5 * (1.0 - cos_t))
                lim = min(lim, np.sqrt(min(acc[i - 1], acc[i]) * delta * s / (1.0 - s)))
        vj[i] = lim
    if blocks > 0:  # look-ahead: able to stop within the next `blocks` blocks
        csum = np.zeros(m + 1)
        for i in range(m):
            csum[i + 1] = csum[i] + length[i]
        for i in range(1, m):
            j = min(m, i + blocks)
            vj[i] = min(vj[i], np.sqrt(2.0 * acc[i] * (csum[j] - csum[i])))
    for i in range(m - 1, -1, -1):  # backward: decelerate in time for the next joint
        vj[i] = min(vj[i], np.sqrt(vj[i + 1] * vj[i + 1] + 2.0 * acc[i] * length[i]))
    for i in range(m):  # forward: the speed reachable from the previous joint
        vj[i + 1] = min(vj[i + 1], np.sqrt(vj[i] * vj[i] + 2.0 * acc[i] * length[i]))
    t = 0.0
    last = 0
    for i in range(m):
        t += _block_time(length[i], vj[i], vj[i + 1], vmax[i], acc[i])
        e = vertex[i]
        for q in range(last + 1, e + 1):  # vertices of dropped blocks share the time
            out[q] = t
        last = e
    for q in range(last + 1, n):
        out[q] = t
    return out


@dataclass(frozen=True)
class _Machine:
    feed_draw: float  # mm/s
    feed_travel: float  # mm/s
    accel: tuple[float, float]  # mm/s² per axis
    max_rate: tuple[float, float]  # mm/s per axis
    delta: float
    blocks: int
    pen_move_s: float
    tolerance_mm: float

    @classmethod
    def of(cls, profile: object) -> _Machine:
        def pair(v: float | Sequence[float]) -> tuple[float, float]:
            return (float(v), float(v)) if np.isscalar(v) else (float(v[0]), float(v[1]))  # type: ignore[index]

        travel = profile.rapid_mm_min if profile.travel_rapid else profile.feed_travel  # type: ignore[attr-defined]
        return cls(
            feed_draw=profile.feed_draw / 60.0,  # type: ignore[attr-defined]
            feed_travel=travel / 60.0,
            accel=pair(profile.accel_mm_s2),  # type: ignore[attr-defined]
            max_rate=tuple(r / 60.0 for r in pair(profile.max_rate_mm_min)),  # type: ignore[attr-defined, arg-type]
            delta=float(profile.junction_deviation_mm),  # type: ignore[attr-defined]
            blocks=int(profile.planner_blocks),  # type: ignore[attr-defined]
            pen_move_s=float(profile.pen_move_s) + float(profile.dwell_s),  # type: ignore[attr-defined]
            tolerance_mm=float(profile.tolerance_mm),  # type: ignore[attr-defined]
        )

    def times(self, p: np.ndarray, feed: float) -> np.ndarray:
        q = np.ascontiguousarray(p, dtype=np.float64).reshape(-1, 2)
        return _polyline_times(q, feed, *self.accel, *self.max_rate, self.delta, self.blocks)

    def line(self, p: np.ndarray, feed: float) -> float:
        return float(self.times(p, feed)[-1])


def polyline_time(points: np.ndarray, profile: object, *, travel: bool = False) -> float:
    """Seconds to move along ``points`` (mm, (N, 2)) from rest to rest with ``profile``'s machine
    figures: at the drawing feed, or at the travel rate with ``travel``."""
    m = _Machine.of(profile)
    return m.line(points, m.feed_travel if travel else m.feed_draw)


def stroke_times(drawing: Drawing, profile: object, *,
                 origin_mm: Sequence[float] | None = None) -> list[list[tuple[float, np.ndarray]]]:
    """When the pen passes each vertex: per layer, per stroke, (time the stroke's travel starts,
    times at the vertices of its flattened polyline), seconds from the program's start, in the
    model of :func:`plot_time` (layers follow one another; pen changes take no time)."""
    m = _Machine.of(profile)
    home = _start(drawing, profile, origin_mm)
    out = []
    t = 0.0
    for layer in drawing.layers:
        here = home
        rows = []
        for s in layer.strokes:
            p = stroke_polyline(s, m.tolerance_mm)
            t0 = t
            if len(p):
                t += m.line(np.vstack([here, p[0]]), m.feed_travel) + 2 * m.pen_move_s
                vt = t + m.times(p, m.feed_draw)
                t = float(vt[-1])
                here = p[-1]
            else:
                vt = np.zeros(0)
            rows.append((t0, vt))
        t += m.line(np.vstack([here, home]), m.feed_travel)
        out.append(rows)
    return out


def _start(drawing: Drawing, profile: object, origin_mm: Sequence[float] | None) -> np.ndarray:
    """``origin_mm``, or where the profile's machine origin lies on the page (the page's
    bottom-left corner with ``flip_y``, where the footer parks the pen)."""
    if origin_mm is None:
        flip = bool(getattr(profile, "flip_y", True))
        origin_mm = (0.0, float(drawing.height_mm) if flip else 0.0)
    return np.asarray(origin_mm, dtype=np.float64)


def plot_time(drawing: Drawing, profile: object, *, origin_mm: Sequence[float] | None = None) -> PlotTime:
    """Estimate how long ``profile``'s plotter takes for ``drawing`` (see the module docstring).

    Parameters
    ----------
    drawing : Drawing
        Strokes in mm; Bézier chains are flattened at the profile's tolerance, as in the G-code.
    profile : GcodeProfile
        Feeds, acceleration, junction deviation, look-ahead, pen-move time and dwell.
    origin_mm : pair of float, optional
        Where the pen starts (drawing mm); each pen's layer returns there at its end. Default: the
        profile's machine origin (the page's bottom-left corner with ``flip_y``).

    Returns
    -------
    PlotTime
        Per pen: drawing, travel and pen-move seconds, and the ``length / feed`` estimate.
    """
    m = _Machine.of(profile)
    home = _start(drawing, profile, origin_mm)
    pens = []
    for layer in drawing.layers:
        here = home
        draw_mm = travel_mm = draw_s = travel_s = 0.0
        n = 0
        for s in layer.strokes:
            p = stroke_polyline(s, m.tolerance_mm)
            if len(p) == 0:
                continue
            n += 1
            hop = np.vstack([here, p[0]])
            travel_mm += float(np.hypot(*(p[0] - here)))
            travel_s += m.line(hop, m.feed_travel)
            draw_mm += float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
            draw_s += m.line(p, m.feed_draw)
            here = p[-1]
        travel_mm += float(np.hypot(*(home - here)))
        travel_s += m.line(np.vstack([here, home]), m.feed_travel)
        moves = 2 * n * m.pen_move_s
        naive = draw_mm / m.feed_draw + travel_mm / m.feed_travel + moves
        pens.append(PenTime(layer.pen.name, n, draw_mm, travel_mm, draw_s, travel_s, moves, naive))
    model = {
        "accel_mm_s2": list(m.accel),
        "junction_deviation_mm": m.delta,
        "planner_blocks": m.blocks,
        "feed_draw_mm_min": m.feed_draw * 60.0,
        "travel_mm_min": m.feed_travel * 60.0,
        "pen_move_s": m.pen_move_s,
    }
    return PlotTime(pens, model)  # type: ignore[arg-type]
