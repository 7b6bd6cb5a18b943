"""Pictures of the art stages for the report: input, colour channels, stipples, tours.

The smoothed paths are the preview (:func:`tspbot.sim.render_drawing`); the reachability map comes from
the cell stage and the simulated result from :func:`tspbot.sim.simulate`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tspbot.drawing import Pen
from tspbot.errors import ParameterError
from tspbot.sim.render import render_traces, write_png

__all__ = ["channel_tiles", "stage_images", "write_stage_images"]


def _to_uint8(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype == np.uint8:
        return a
    return np.clip(np.rint(np.asarray(a, dtype=np.float64) * 255.0), 0, 255).astype(np.uint8)


def _fit(shape_hw: tuple[int, int], max_px: int) -> float:
    """Pixels per source unit so that the longer side is at most ``max_px``."""
    return min(1.0, max_px / max(shape_hw)) if max(shape_hw) > 0 else 1.0


def channel_tiles(
    channels: np.ndarray, pens: Sequence[Any], *, max_px: int = 420, gap_px: int = 6
) -> np.ndarray:
    """The colour channels side by side, each tinted in its pen's colour, (H, W, 3) uint8.

    Parameters
    ----------
    channels : ndarray, shape (K, H, W)
        Coverage per pen in [0, 1].
    pens : sequence of Pen (or objects with ``rgb`` / ``color``)
        One per channel.
    max_px : int
        Longer side of each tile.
    gap_px : int
        White space between tiles.
    """
    from skimage.transform import resize

    c = np.asarray(channels, dtype=np.float64)
    if c.ndim != 3 or len(c) != len(pens):
        raise ParameterError(
            f"channels must be (K, H, W) with one pen each; got {c.shape} and {len(pens)} pen(s)"
        )
    s = _fit(c.shape[1:], max_px)
    h, w = max(1, round(c.shape[1] * s)), max(1, round(c.shape[2] * s))
    tiles = []
    for ch, pen in zip(c, pens, strict=True):
        rgb = np.asarray(pen.rgb if hasattr(pen, "rgb") else Pen("p", pen.color).rgb)
        cov = np.clip(resize(ch, (h, w), order=1, anti_aliasing=True), 0, 1)
        tiles.append(1.0 - cov[..., None] * (1.0 - rgb))
        tiles.append(np.ones((h, gap_px, 3)))
    return _to_uint8(np.hstack(tiles[:-1]))


def stage_images(
    *,
    image: np.ndarray | None = None,
    separation: Any = None,
    stipples_px: Sequence[np.ndarray] | None = None,
    tours_mm: Sequence[np.ndarray] | None = None,
    drawing: Any = None,
    stipple_pens: Sequence[Any] | None = None,
    max_px: int = 900,
) -> list[tuple[str, np.ndarray]]:
    """Captioned (H, W, 3) uint8 pictures of whichever art stages are given.

    Parameters
    ----------
    image : ndarray (H, W, 3), optional
        The input (float in [0, 1] or uint8).
    separation : Separation, optional
        ``pens`` and ``channels (K, H, W)``.
    stipples_px : sequence of ndarray (N_k, 2), optional
        Stipple points per pen in image pixels (x right, y down); needs ``separation`` (pens, size).
    tours_mm : sequence of ndarray (N_k, 2), optional
        Tour vertices per pen in canvas mm, in tour order; needs ``drawing`` (canvas, pens).
    drawing : Drawing, optional
        Canvas size and pens for the tours.
    stipple_pens : sequence of Pen, optional
        The pen of each of ``stipples_px`` (default: the separation's pens, one each); the art
        stage stipples only the pens it draws.
    max_px : int
        Longer side of each picture.
    """
    out: list[tuple[str, np.ndarray]] = []
    if image is not None:
        from skimage.transform import resize

        a = np.asarray(image)
        s = _fit(a.shape[:2], max_px)
        if s < 1:
            a = resize(
                a.astype(np.float64) / (255.0 if a.dtype == np.uint8 else 1.0),
                (round(a.shape[0] * s), round(a.shape[1] * s)),
                order=1,
                anti_aliasing=True,
            )
        out.append(("input", _to_uint8(a[..., :3])))
    pens = list(getattr(separation, "pens", []) or [])
    if separation is not None and getattr(separation, "channels", None) is not None:
        out.append(
            ("channels", channel_tiles(separation.channels, pens, max_px=max(120, max_px // 2)))
        )
    if stipples_px is not None:
        if separation is None or getattr(separation, "channels", None) is None:
            raise ParameterError("stipple pictures need the separation (pens and image size)")
        h, w = np.asarray(separation.channels).shape[1:]
        ppu = _fit((h, w), max_px)  # output px per image px
        n = max(1, sum(len(np.asarray(p).reshape(-1, 2)) for p in stipples_px))
        # dots of a quarter of the mean spacing, at least 1.5 output px (image px units)
        dot = max(1.5 / ppu, 0.25 * float(np.sqrt(h * w / n)))
        # each pen's points as one (N, 1, 2) array of one-point polylines: dots, drawn at once
        items = [
            (Pen(p.name, p.color, dot), np.asarray(pts, dtype=np.float64).reshape(-1, 1, 2))
            for p, pts in zip(pens if stipple_pens is None else stipple_pens, stipples_px,
                              strict=True)
        ]
        out.append(("stipples", render_traces(items, float(w), float(h), px_per_mm=ppu)))
    if tours_mm is not None:
        if drawing is None:
            raise ParameterError("tour pictures need the drawing (canvas size and pens)")
        ppm = max_px / max(drawing.height_mm, drawing.width_mm)  # output px per mm
        items = [
            (Pen(layer.pen.name, layer.pen.color, max(0.8 / ppm, 0.05)), [np.asarray(t)])
            for layer, t in zip(drawing.layers, tours_mm, strict=True)
            if len(t)
        ]
        out.append(
            ("tours", render_traces(items, drawing.width_mm, drawing.height_mm, px_per_mm=ppm))
        )
    return out


def write_stage_images(out_dir: str | Path, **stages: Any) -> dict[str, Path]:
    """Write :func:`stage_images` as ``input.png``, ``channels.png``, ``stipples.png``, ``tours.png``.

    Keyword arguments are those of :func:`stage_images`. Returns the paths by caption. The report page
    (:func:`tspbot.sim.report_from_dir`) shows them in pipeline order.
    """
    return {
        cap: write_png(img, Path(out_dir) / f"{cap}.png") for cap, img in stage_images(**stages)
    }
