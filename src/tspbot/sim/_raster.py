"""Rasterising pen strokes: anti-aliased round-capped lines per layer, multiplied like inks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tspbot.errors import ParameterError


def lines_to_coverage(
    polylines: Sequence[np.ndarray], width_px: float, shape: tuple[int, int], px_per_mm: float
) -> np.ndarray:
    """Ink coverage in [0, 1], shape (H, W) float32, of polylines (mm) drawn ``width_px`` wide.

    ``polylines`` may be one (N, 1, 2) array: N dots (stipples), drawn as the same N one-point
    polylines would be, without a Python object per point. Agg releases the GIL while it draws, so
    several layers can be rasterised on threads at once (:func:`tspbot.sim.render.render_traces`).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    h, w = shape
    # dpi 72: one point is one pixel, so linewidth (points) = width in pixels.
    fig = Figure(figsize=(w / 72.0, h / 72.0), dpi=72)
    canvas = FigureCanvasAgg(fig)
    fig.patch.set_alpha(0.0)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    ax.patch.set_alpha(0.0)
    # data units are mm (the axes span w x h pixels of px_per_mm): the polylines go in as they are,
    # not as scaled copies (a mural's layer has millions of vertices)
    ax.set_xlim(0, w / px_per_mm)
    ax.set_ylim(h / px_per_mm, 0)
    if isinstance(polylines, np.ndarray) and polylines.ndim == 3 and polylines.shape[1:] == (1, 2):
        # N one-point polylines as one (N, 1, 2) array (stipples): all dots, no per-point loop
        dots = np.asarray(polylines[:, 0], dtype=np.float64)
        lines: list[np.ndarray] = []
    else:
        lines = [np.asarray(p, dtype=np.float64) for p in polylines if len(p)]
        # Agg draws nothing for zero-length lines: dots (a point, or all points equal) become discs
        is_dot = [len(p) == 1 or not (p != p[0]).any() for p in lines]
        dots = np.array([p[0] for p, d in zip(lines, is_dot, strict=True) if d]).reshape(-1, 2)
        lines = [p for p, d in zip(lines, is_dot, strict=True) if not d]
    if len(dots):
        ax.scatter(
            dots[:, 0], dots[:, 1], s=max(width_px, 0.5) ** 2, c="k", marker="o", linewidths=0
        )
    if lines:
        lc = LineCollection(
            lines,
            linewidths=max(width_px, 0.5),
            colors="k",
            capstyle="round",
            joinstyle="round",
            antialiaseds=True,
        )
        ax.add_collection(lc)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    if rgba.shape[:2] != (h, w):  # figure sizes round to whole pixels; pad/crop to be exact
        out = np.zeros((h, w, 4), dtype=np.uint8)
        hh, ww = min(h, rgba.shape[0]), min(w, rgba.shape[1])
        out[:hh, :ww] = rgba[:hh, :ww]
        rgba = out
    cov = rgba[..., 3].astype(np.float32)
    cov *= np.float32(1.0 / 255.0)  # in place: a mural's layer is tens of megapixels
    return cov


def multiply_layers(
    coverages: Sequence[np.ndarray],
    colors: Sequence[tuple[float, float, float]],
    background: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> np.ndarray:
    """Subtractive composite: paper × Π (1 - a_k (1 - c_k)), shape (H, W, 3) float32 in [0, 1]."""
    if len(coverages) != len(colors):
        raise ParameterError("one colour per coverage layer is needed")
    if not coverages:
        raise ParameterError("no layers to composite")
    out = np.empty((*coverages[0].shape, 3), dtype=np.float32)
    out[:] = np.asarray(background, dtype=np.float32)
    for a, c in zip(coverages, colors, strict=True):
        multiply_layer(out, a, c)
    return out


def multiply_layer(out: np.ndarray, coverage: np.ndarray, color: tuple[float, float, float]) -> None:
    """Lay one ink over ``out`` (H, W, 3) float32 in place: ``out *= 1 - a (1 - c)``, row band by row
    band so that no full-size temporary is made (a layer at a time keeps a mural's render small)."""
    absorb = 1.0 - np.asarray(color, dtype=np.float32)
    band = max(1, (1 << 20) // max(1, coverage.shape[1]))
    for r in range(0, coverage.shape[0], band):
        a = coverage[r : r + band, :, None]
        out[r : r + band] *= 1.0 - a * absorb
