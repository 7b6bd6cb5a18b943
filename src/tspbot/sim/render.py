"""Ink on paper: render a drawing (or replayed pen traces) to an RGB image.

Each pen's strokes are drawn anti-aliased in its width into a coverage mask; the masks are then combined
subtractively (each ink multiplies the light left by the paper and the inks under it), so that cyan over
yellow gives green as it does with transparent inks on paper.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tspbot import fsutil
from tspbot.drawing import Drawing, Pen
from tspbot.errors import ParameterError
from tspbot.geometry import stroke_polyline
from tspbot.sim._raster import lines_to_coverage, multiply_layer

__all__ = ["image_size", "render_drawing", "render_traces", "write_png"]

_MM_PER_INCH = 25.4

#: zlib level of the PNGs written here. 3, not Pillow's 6: on the Starry Night job's preview and
#: stage pictures it writes in half the time, and the files together come out no larger (the
#: pixels are the same; PNG is lossless).
PNG_COMPRESS_LEVEL = 3


def resolution(dpi: float | None, px_per_mm: float | None) -> float:
    """Pixels per mm from ``dpi`` or ``px_per_mm`` (one of them; default 150 dpi)."""
    if px_per_mm is not None and dpi is not None:
        raise ParameterError("give either dpi or px_per_mm, not both")
    v = px_per_mm if px_per_mm is not None else (150.0 if dpi is None else dpi) / _MM_PER_INCH
    if not (np.isfinite(v) and v > 0):
        raise ParameterError(f"resolution must be positive, got {v!r} px/mm")
    return float(v)


def image_size(width_mm: float, height_mm: float, px_per_mm: float) -> tuple[int, int]:
    """(H, W) in pixels of a canvas rendered at ``px_per_mm``."""
    h, w = int(round(height_mm * px_per_mm)), int(round(width_mm * px_per_mm))  # noqa: RUF046
    if h < 1 or w < 1:
        raise ParameterError(
            f"a {width_mm} x {height_mm} mm canvas at {px_per_mm:g} px/mm is empty"
        )
    if h * w > 200e6:
        raise ParameterError(f"rendering {w} x {h} px is too large; lower dpi / px_per_mm")
    return h, w


def render_traces(
    traces: Mapping[Pen, Sequence[np.ndarray]] | Sequence[tuple[Pen, Sequence[np.ndarray]]],
    width_mm: float,
    height_mm: float,
    *,
    dpi: float | None = None,
    px_per_mm: float | None = None,
    background: str | tuple[float, float, float] = "#ffffff",
) -> np.ndarray:
    """Render polylines per pen (canvas mm, y down) as ink on paper.

    Parameters
    ----------
    traces : mapping or sequence of (Pen, list of ndarray (K, 2))
        Per pen, in drawing order, the polylines it draws in mm.
    width_mm, height_mm : float
        Canvas size, mm.
    dpi, px_per_mm : float, optional
        Resolution (one of them; default 150 dpi).
    background : str or tuple
        Paper colour ``"#rrggbb"`` or sRGB floats in [0, 1].

    Returns
    -------
    ndarray, shape (H, W, 3) uint8
        sRGB image, row 0 at the top of the canvas.
    """
    ppm = resolution(dpi, px_per_mm)
    shape = image_size(width_mm, height_mm, ppm)
    items = list(traces.items()) if isinstance(traces, Mapping) else list(traces)
    bg = (
        Pen("paper", background).rgb
        if isinstance(background, str)
        else tuple(map(float, background))
    )
    out = np.empty((*shape, 3), dtype=np.float32)
    out[:] = bg
    coverages = _coverages(items, shape, ppm)
    for pen, _lines in items:
        # not zip(): it holds the last coverage while it fetches the next (a mural's layer at a time)
        cov = next(coverages)
        multiply_layer(out, cov, pen.rgb)  # in the layers' order: the same float32 products
        del cov
    coverages.close()  # its threads' pool, now rather than when it is collected
    out *= 255.0
    np.rint(out, out=out)
    np.clip(out, 0, 255, out=out)
    return out.astype(np.uint8)


#: Bytes of the layers rasterised at once (each a float32 coverage and Agg's RGBA buffer, about
#: 12 bytes a pixel while it is made): a preview's layers go side by side, a mural's one at a time.
_LAYER_BUDGET = 512 << 20


def _layer_threads(n_layers: int, shape: tuple[int, int]) -> int:
    """How many layers to rasterise at once: the threads tspbot uses, within :data:`_LAYER_BUDGET`."""
    from tspbot._threads import thread_count

    per_layer = 12 * shape[0] * shape[1]
    # n in flight and the one being composited
    return max(1, min(n_layers, thread_count(), _LAYER_BUDGET // max(1, per_layer) - 1))


def _coverages(
    items: Sequence[tuple[Pen, Sequence[np.ndarray]]], shape: tuple[int, int], ppm: float
) -> Iterator[np.ndarray]:
    """Each layer's coverage (:func:`lines_to_coverage`), in the layers' order.

    Agg releases the GIL while it draws, so layers are rasterised on threads, the next ones while
    the caller composites this one; at most :func:`_layer_threads` + 1 coverages are alive at
    once, and each is the one a single thread would make.
    """
    def one(item: tuple[Pen, Sequence[np.ndarray]]) -> np.ndarray:
        pen, lines = item
        return lines_to_coverage(lines, pen.width_mm * ppm, shape, ppm)

    n = _layer_threads(len(items), shape)
    if n == 1:
        for item in items:  # one layer's coverage at a time: a mural's layers are large
            yield one(item)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="tspbot-render") as pool:
        pending = deque(pool.submit(one, item) for item in items[:n])
        for k in range(n, len(items) + n):
            cov = pending.popleft().result()
            if k < len(items):  # the next layer is drawn while the caller composites this one
                pending.append(pool.submit(one, items[k]))
            yield cov
            del cov


def render_drawing(
    drawing: Drawing,
    *,
    dpi: float | None = None,
    px_per_mm: float | None = None,
    background: str | tuple[float, float, float] = "#ffffff",
    tolerance_mm: float | None = None,
) -> np.ndarray:
    """Render a :class:`~tspbot.drawing.Drawing` as ink on paper (the preview).

    Parameters
    ----------
    drawing : Drawing
        Strokes in canvas mm.
    dpi, px_per_mm : float, optional
        Resolution (one of them; default 150 dpi).
    background : str or tuple
        Paper colour.
    tolerance_mm : float, optional
        Bézier flattening tolerance, mm; default a quarter pixel.

    Returns
    -------
    ndarray, shape (H, W, 3) uint8
        H = round(height_mm · px/mm), W = round(width_mm · px/mm).
    """
    ppm = resolution(dpi, px_per_mm)
    tol = 0.25 / ppm if tolerance_mm is None else tolerance_mm
    traces = [
        (layer.pen, [stroke_polyline(s, tol) for s in layer.strokes]) for layer in drawing.layers
    ]
    return render_traces(
        traces, drawing.width_mm, drawing.height_mm, px_per_mm=ppm, background=background
    )


def write_png(image: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) or (H, W) uint8 image to ``path`` as PNG, atomically."""
    import io

    from PIL import Image

    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise ParameterError(
            f"write_png needs an (H, W[, 3|4]) uint8 array, got {a.dtype} {a.shape}"
        )
    buf = io.BytesIO()
    Image.fromarray(a).save(buf, format="PNG", optimize=False, compress_level=PNG_COMPRESS_LEVEL)
    return fsutil.write_bytes(path, buf.getvalue())


def render(
    source: Any,
    *,
    drawing: Drawing | None = None,
    dpi: float | None = None,
    px_per_mm: float | None = None,
    background: str | tuple[float, float, float] = "#ffffff",
) -> np.ndarray:
    """Render a :class:`~tspbot.drawing.Drawing`, or replayed traces with the pens of ``drawing``.

    ``source`` is a Drawing (see :func:`render_drawing`) or a replay result (anything with ``traces``:
    pen name -> polylines in the drawing's mm), in which case ``drawing`` gives the pens and the canvas.
    Returns an (H, W, 3) uint8 image.
    """
    if isinstance(source, Drawing):
        return render_drawing(source, dpi=dpi, px_per_mm=px_per_mm, background=background)
    traces = getattr(source, "traces", source)
    if drawing is None or not isinstance(traces, Mapping):
        raise ParameterError(
            "render needs a Drawing, or traces (pen name -> polylines) and the drawing"
        )
    pens = {layer.pen.name: layer.pen for layer in drawing.layers}
    unknown = sorted(set(traces) - set(pens))
    if unknown:
        raise ParameterError(
            f"traces of pen(s) {', '.join(unknown)} that the drawing does not have"
        )
    items = [(pens[n], traces[n]) for n in pens if n in traces]
    return render_traces(
        items,
        drawing.width_mm,
        drawing.height_mm,
        dpi=dpi,
        px_per_mm=px_per_mm,
        background=background,
    )
