"""Cutting strokes into runs of bounded length, at their joints (the drawn curve is unchanged).

A TSP tour is one stroke per pen, often many metres long. Some consumers need it in pieces: robot
programs loaded on a pendant must end at rest every few thousand targets, and a pen runs dry after
so many metres. :func:`split_drawing` cuts every stroke at Bézier joints (or polyline vertices) so
that no run is longer than a given length; consecutive runs share their cut point, so the union
of the runs is exactly the original curve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tspbot.drawing import Drawing, Layer, Stroke
from tspbot.errors import ParameterError

__all__ = [
    "DrawPosition",
    "cut_stroke",
    "drawing_from",
    "drawing_until",
    "pen_run_pieces",
    "pen_runs",
    "segment_lengths",
    "split_drawing",
    "split_stroke",
    "stroke_pieces",
]

# Points per Bézier segment for its arc length (a 16-chord estimate is within 0.1 % on the short,
# gently curved segments the path stage makes).
_CHORDS = 16


def segment_lengths(beziers: np.ndarray) -> np.ndarray:
    """Arc length of each Bézier segment of a chain (M, 4, 2), mm, shape (M,)."""
    t = np.linspace(0.0, 1.0, _CHORDS + 1)[:, None]
    b = (1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3  # (K, 1) each
    pts = sum(w[None] * beziers[:, i, None, :] for i, w in enumerate(b))  # (M, K, 2)
    return np.hypot(*np.diff(pts, axis=1).transpose(2, 0, 1)).sum(axis=1)


def _cuts(lengths: np.ndarray, max_mm: float) -> list[tuple[int, int]]:
    """Ranges ``[a, b)`` of consecutive pieces whose summed length stays within ``max_mm`` (a single
    piece longer than that is a run of its own)."""
    out, a, run = [], 0, 0.0
    for i, ln in enumerate(lengths):
        if i > a and run + ln > max_mm:
            out.append((a, i))
            a, run = i, 0.0
        run += float(ln)
    out.append((a, len(lengths)))
    return out


def split_stroke(stroke: Stroke, max_length_mm: float) -> list[Stroke]:
    """``stroke`` as open runs of at most ``max_length_mm`` each, cut at joints.

    A closed stroke's closing edge belongs to its last run. With a Bézier chain, each run holds its
    segments and the vertices of their joints; otherwise the polyline is cut at vertices.

    Raises
    ------
    ParameterError
        ``max_length_mm`` is not a positive length.
    """
    if not (np.isfinite(max_length_mm) and max_length_mm > 0):
        raise ParameterError(f"run length must be a positive number of mm, got {max_length_mm!r}")
    bz = stroke.beziers
    if bz is not None and len(bz):
        ranges = _cuts(segment_lengths(bz), max_length_mm)
        if len(ranges) == 1:
            return [stroke]
        return [Stroke(np.vstack([bz[a:b, 0], bz[b - 1 : b, 3]]), bz[a:b].copy(), closed=False)
                for a, b in ranges]
    pts = stroke.polyline()  # a closed polyline comes with its first vertex repeated at the end
    if len(pts) < 2:
        return [stroke]
    ranges = _cuts(np.hypot(*np.diff(pts, axis=0).T), max_length_mm)
    if len(ranges) == 1:
        return [stroke]
    return [Stroke(pts[a : b + 1].copy(), None, closed=False) for a, b in ranges]


def split_drawing(drawing: Drawing, max_length_mm: float) -> Drawing:
    """A copy of ``drawing`` whose strokes are runs of at most ``max_length_mm`` (see
    :func:`split_stroke`); pens, order and metadata are kept."""
    layers = [Layer(layer.pen, [r for s in layer.strokes for r in split_stroke(s, max_length_mm)])
              for layer in drawing.layers]
    meta = dict(drawing.metadata, max_run_mm=float(max_length_mm))
    return Drawing(drawing.width_mm, drawing.height_mm, layers, meta)


# --- pens that run dry ---------------------------------------------------------------------------
def stroke_pieces(stroke: Stroke) -> tuple[np.ndarray, np.ndarray]:
    """What ``stroke`` draws as pieces: (lengths (M,), geometry), the geometry being its Bézier chain
    (M, 4, 2), a closed stroke's closing edge appended as a straight cubic, or its polyline (M + 1, 2)."""
    bz = stroke.beziers
    if bz is not None and len(bz):
        if stroke.closed and np.any(bz[0, 0] != bz[-1, 3]):
            a, b = bz[-1, 3], bz[0, 0]
            bz = np.vstack([bz, np.array([[a, a + (b - a) / 3, a + 2 * (b - a) / 3, b]])])
        return segment_lengths(bz), bz
    pts = stroke.polyline()
    return np.hypot(*np.diff(pts, axis=0).T), pts


def _dense_cut(lengths: np.ndarray, start: int, budget: float, window: float) -> int:
    """End (exclusive) of the run that starts at piece ``start``: the joint within the last
    ``window`` share of ``budget`` where pieces are shortest (the densest tone, where a restart
    hides best). At least one piece."""
    csum = np.cumsum(lengths[start:])
    last = int(np.searchsorted(csum, budget, side="right"))  # pieces that fit
    if last >= len(csum):
        return len(lengths)
    if last == 0:
        return start + 1
    first = int(np.searchsorted(csum, budget * (1.0 - window), side="left")) + 1
    first = min(max(first, 1), last)
    # joint j (after piece start + j - 1): its neighbours' mean length, smaller is denser
    j = np.arange(first, last + 1)
    before = lengths[start + j - 1]
    after = lengths[np.minimum(start + j, len(lengths) - 1)]
    return start + int(j[np.argmin(before + after)])


def pen_runs(strokes: list[Stroke], max_length_mm: float, *, window: float = 0.25) -> list[list[Stroke]]:
    """Group ``strokes`` (one pen's, in drawing order) into runs of at most ``max_length_mm`` of ink
    each, cutting a stroke where a run's budget ends.

    A stroke is cut at a joint inside the last ``window`` share of the budget, the one between the
    shortest pieces: dense tone, where the restart of a fresh pen is least visible (not across a
    highlight, where pieces are long). Joined in order, the runs draw exactly ``strokes`` (a cut
    stroke's parts share their cut point). A single piece longer than the budget is a run of its
    own. :func:`pen_run_pieces` also says where each part came from.

    Raises
    ------
    ParameterError
        ``max_length_mm`` is not a positive length.
    """
    return [[st for _, _, st in run] for run in pen_run_pieces(strokes, max_length_mm, window=window)]


def pen_run_pieces(strokes: list[Stroke], max_length_mm: float, *, window: float = 0.25
                   ) -> list[list[tuple[int, float, Stroke]]]:
    """:func:`pen_runs` with, for each part, the index of the stroke it comes from and the length
    (mm) along that stroke where it starts."""
    if not (np.isfinite(max_length_mm) and max_length_mm > 0):
        raise ParameterError(f"pen length must be a positive number of mm, got {max_length_mm!r}")
    runs: list[list[tuple[int, float, Stroke]]] = [[]]
    left = float(max_length_mm)
    for si, s in enumerate(strokes):
        lengths, geom = stroke_pieces(s)
        total = float(lengths.sum())
        if total <= left or len(lengths) == 0:
            runs[-1].append((si, 0.0, s))
            left -= total
            continue
        a = 0
        done = 0.0
        while a < len(lengths):
            rest = float(lengths[a:].sum())
            if rest <= left:
                b = len(lengths)
            elif left < max_length_mm and float(lengths[a]) > left:
                runs.append([])  # not even the next piece fits this pen: a fresh one
                left = float(max_length_mm)
                continue
            else:
                b = _dense_cut(lengths, a, left, window)
            part = _piece_stroke(geom, a, b, whole=(a == 0 and b == len(lengths)), src=s)
            runs[-1].append((si, done, part))
            used = float(lengths[a:b].sum())
            left -= used
            done += used
            a = b
            if a < len(lengths):
                runs.append([])
                left = float(max_length_mm)
    return [r for r in runs if r]


def _piece_stroke(geom: np.ndarray, a: int, b: int, *, whole: bool, src: Stroke) -> Stroke:
    if whole:
        return src
    if geom.ndim == 3:
        bz = geom[a:b].copy()
        return Stroke(np.vstack([bz[:, 0], bz[-1:, 3]]), bz, closed=False)
    return Stroke(geom[a : b + 1].copy(), None, closed=False)


# --- resuming part-way ---------------------------------------------------------------------------
@dataclass(frozen=True)
class DrawPosition:
    """A place in a drawing's pen-down path: ``offset_mm`` along stroke ``stroke`` of layer
    ``layer`` (indices from 0, in drawing order)."""

    layer: int
    stroke: int
    offset_mm: float = 0.0


def _split_bezier(b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """De Casteljau: the cubic ``b`` (4, 2) as its parts over [0, t] and [t, 1]."""
    p01, p12, p23 = b[0] + t * (b[1] - b[0]), b[1] + t * (b[2] - b[1]), b[2] + t * (b[3] - b[2])
    q0, q1 = p01 + t * (p12 - p01), p12 + t * (p23 - p12)
    m = q0 + t * (q1 - q0)
    return np.array([b[0], p01, q0, m]), np.array([m, q1, p23, b[3]])


def cut_stroke(stroke: Stroke, offset_mm: float) -> tuple[Stroke | None, Stroke | None]:
    """``stroke`` cut ``offset_mm`` along what it draws: (the part before, the part after), open
    strokes meeting at the cut point; ``None`` for an empty part. Bézier segments are split exactly
    (de Casteljau), so the two parts draw the same curve as the whole."""
    lengths, geom = stroke_pieces(stroke)
    total = float(lengths.sum())
    if offset_mm <= 0 or len(lengths) == 0:
        return None, stroke
    if offset_mm >= total:
        return stroke, None
    csum = np.concatenate([[0.0], np.cumsum(lengths)])
    i = int(np.clip(np.searchsorted(csum, offset_mm, side="right") - 1, 0, len(lengths) - 1))
    t = (offset_mm - csum[i]) / lengths[i] if lengths[i] > 0 else 0.0
    if geom.ndim == 3:
        # arc length along a segment ~ its parameter on the short, gently curved segments we make
        left, right = _split_bezier(geom[i], float(t))
        head = np.vstack([geom[:i], left[None]])
        tail = np.vstack([right[None], geom[i + 1 :]])
        return _chain_stroke(head), _chain_stroke(tail)
    m = geom[i] + t * (geom[i + 1] - geom[i])
    return (Stroke(np.vstack([geom[: i + 1], m]), None, closed=False),
            Stroke(np.vstack([m, geom[i + 1 :]]), None, closed=False))


def _chain_stroke(bz: np.ndarray) -> Stroke:
    return Stroke(np.vstack([bz[:, 0], bz[-1:, 3]]), bz, closed=False)


def _check_position(drawing: Drawing, pos: DrawPosition) -> None:
    if not 0 <= pos.layer < len(drawing.layers):
        raise ParameterError(f"no layer {pos.layer} in a drawing of {len(drawing.layers)} layer(s)")
    n = len(drawing.layers[pos.layer].strokes)
    if not 0 <= pos.stroke <= n:
        raise ParameterError(f"no stroke {pos.stroke} in layer {pos.layer} ({n} strokes)")


def drawing_from(drawing: Drawing, pos: DrawPosition) -> Drawing:
    """What is left to draw from ``pos`` on: earlier layers and strokes dropped, the stroke at
    ``pos`` starting at its offset. Pens, order and canvas are kept (a layer emptied is dropped);
    ``metadata["resumed_from"]`` says where it starts."""
    _check_position(drawing, pos)
    layers = []
    for li, layer in enumerate(drawing.layers):
        if li < pos.layer:
            continue
        strokes = list(layer.strokes)
        if li == pos.layer:
            strokes = strokes[pos.stroke :]
            if strokes and pos.offset_mm > 0:
                _, tail = cut_stroke(strokes[0], pos.offset_mm)
                strokes = ([tail] if tail is not None else []) + strokes[1:]
        if strokes:
            layers.append(Layer(layer.pen, strokes))
    prev = drawing.metadata.get("resumed_from")
    pen = drawing.layers[pos.layer].pen.name
    stroke, offset = pos.stroke, float(pos.offset_mm)
    if prev and prev.get("pen") == pen:  # a resumed drawing resumed again: count from the original
        offset += float(prev["offset_mm"]) if stroke == 0 else 0.0
        stroke += int(prev["stroke"])
    meta = dict(drawing.metadata, resumed_from={"pen": pen, "layer": pos.layer, "stroke": stroke,
                                                "offset_mm": offset})
    return Drawing(drawing.width_mm, drawing.height_mm, layers, meta)


def drawing_until(drawing: Drawing, pos: DrawPosition) -> Drawing:
    """What is drawn before ``pos``: the complement of :func:`drawing_from` (joined, the two draw
    the whole drawing)."""
    _check_position(drawing, pos)
    layers = []
    for li, layer in enumerate(drawing.layers):
        if li > pos.layer:
            break
        strokes = list(layer.strokes)
        if li == pos.layer:
            head = None
            if pos.stroke < len(strokes) and pos.offset_mm > 0:
                head, _ = cut_stroke(strokes[pos.stroke], pos.offset_mm)
            strokes = strokes[: pos.stroke] + ([head] if head is not None else [])
        if strokes:
            layers.append(Layer(layer.pen, strokes))
    return Drawing(drawing.width_mm, drawing.height_mm, layers, dict(drawing.metadata))
