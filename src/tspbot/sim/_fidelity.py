"""Tone and colour fidelity of a rendered result against a reference image.

The figures themselves are defined once, in :func:`tspbot.colour.fidelity.fidelity` (blur in linear
light at the stipple spacing, ΔE00, grey PSNR/SSIM, tone curve); this module only brings a render and
its reference onto one pixel grid first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tspbot.colour import _inkmodel as _ink
from tspbot.colour.fidelity import fidelity as _fidelity
from tspbot.errors import ParameterError

__all__ = ["art_fidelity", "drawing_fidelity", "fidelity", "render_on_image_grid", "tone_curve_image"]


def _as_float_rgb(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] < 3:
        raise ParameterError(f"expected an (H, W, 3) image, got shape {a.shape}")
    a = a[..., :3]
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    a = a.astype(np.float64)
    if a.min() < -1e-6 or a.max() > 1 + 1e-6:
        raise ParameterError("float images must hold sRGB values in [0, 1]")
    return np.clip(a, 0.0, 1.0)


def fidelity(reference: np.ndarray, result: np.ndarray, *, sigma_px: float) -> dict[str, Any]:
    """Compare ``result`` with ``reference`` seen at ``sigma_px`` (see :func:`tspbot.colour.fidelity`).

    The reference is resized (bilinear) to the result's size. Returns the figures of
    :func:`tspbot.colour.fidelity.fidelity`, with ``psnr_tone``/``ssim_tone`` as other names of
    ``psnr_grey``/``ssim_grey``.
    """
    from skimage.transform import resize

    if not (np.isfinite(sigma_px) and sigma_px > 0):
        raise ParameterError(f"sigma_px must be positive, got {sigma_px!r}")
    res = _as_float_rgb(result)
    ref = _as_float_rgb(reference)
    if ref.shape[:2] != res.shape[:2]:
        ref = np.clip(resize(ref, (*res.shape[:2], 3), order=1, anti_aliasing=True), 0, 1)
    out = _fidelity(ref, res, sigma_px=sigma_px)
    out["psnr_tone"] = out["psnr_grey"]
    out["ssim_tone"] = out["ssim_grey"]
    return out


def render_on_image_grid(preview: np.ndarray, canvas_mm: tuple[float, float], image_hw: tuple[int, int],
                         scale_mm_per_px: float, offset_mm: tuple[float, float]) -> np.ndarray:
    """The image area of a canvas render, box-averaged onto the image's own pixel grid.

    Parameters
    ----------
    preview : ndarray, shape (Hp, Wp, 3) uint8
        The drawing rendered on its whole canvas (:func:`tspbot.sim.render.render_drawing`).
    canvas_mm : (float, float)
        Canvas width and height, mm.
    image_hw : (int, int)
        The work image's height and width, pixels.
    scale_mm_per_px : float
        Size of an image pixel on the canvas, mm.
    offset_mm : (float, float)
        Canvas position of the image's top-left corner, mm.

    Returns
    -------
    ndarray, shape (H, W, 3) float64
        sRGB in [0, 1].
    """
    from PIL import Image

    h, w = image_hw
    ph, pw = preview.shape[:2]
    sx, sy = pw / canvas_mm[0], ph / canvas_mm[1]
    x0, y0 = offset_mm
    c0, r0 = round(x0 * sx), round(y0 * sy)
    c1 = round((x0 + w * scale_mm_per_px) * sx)
    r1 = round((y0 + h * scale_mm_per_px) * sy)
    crop = preview[max(0, r0):max(r0 + 1, r1), max(0, c0):max(c0 + 1, c1)]
    # a box filter in linear light: the light each image pixel reflects (averaging the encoded values
    # instead would count a line's anti-aliased edge as darker than it is)
    lin = _ink.srgb_to_linear(crop.astype(np.float64) / 255.0).astype(np.float32)
    out = np.empty((h, w, 3))
    for c in range(3):
        ch = Image.fromarray(np.ascontiguousarray(lin[..., c]), mode="F")
        out[..., c] = np.asarray(ch.resize((w, h), Image.Resampling.BOX), dtype=np.float64)
    return _ink.linear_to_srgb(out)


def drawing_fidelity(image: np.ndarray, preview: np.ndarray, canvas_mm: tuple[float, float],
                     scale_mm_per_px: float, offset_mm: tuple[float, float],
                     sigma_px: float) -> dict[str, Any]:
    """Fidelity figures of a rendered drawing against its input image, on the image's pixel grid.

    The one measurement of ``report.json``'s ``fidelity`` block and of ``python -m benchmarks
    fidelity``: :func:`render_on_image_grid`, then :func:`tspbot.colour.fidelity.fidelity` at
    ``sigma_px`` (the stipple spacing ``sqrt(H W / N)`` in image pixels).
    """
    img = _as_float_rgb(image)
    test = render_on_image_grid(preview, canvas_mm, img.shape[:2], scale_mm_per_px, offset_mm)
    return _fidelity(img, test, sigma_px=sigma_px)


def tone_curve_image(fid: dict[str, Any], *, title: str = "tone curve") -> np.ndarray:
    """A small plot (uint8 RGB) of a fidelity block's tone curve: drawn against input darkness per bin.

    The diagonal is a tone-true drawing; the bars at the bottom are the share of the image in each bin.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    curve = fid.get("tone_curve") or []
    fig = Figure(figsize=(4.0, 3.2), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1], [0, 1], color="0.7", lw=1, label="tone-true")
    if curve:
        x = [b["input"] for b in curve]
        ax.plot(x, [b["drawn"] for b in curve], marker="o", color="k", lw=1.5, label="drawing")
        ax.bar([0.5 * (b["lo"] + b["hi"]) for b in curve], [0.3 * b["share"] for b in curve],
               width=0.08, color="0.85", zorder=0)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("input darkness")
    ax.set_ylabel("drawn darkness")
    de = fid.get("delta_e_mean")
    ax.set_title(title + (f" (ΔE00 mean {de:.1f})" if isinstance(de, float) else ""), fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def art_fidelity(result: Any, preview: np.ndarray | None = None) -> dict[str, Any]:
    """The fidelity figures of an :class:`~tspbot.pipeline.ArtResult` (``report.json``'s
    ``color_fidelity.drawing``): :func:`drawing_fidelity` of its preview (rendered here at 150 dpi
    unless given) at the stipple spacing ``sqrt(H W / N)`` of its points."""
    from tspbot.colour.fidelity import stipple_spacing
    from tspbot.sim.render import render_drawing

    img = preview if preview is not None else render_drawing(result.drawing)
    n = max(1, int(result.report["totals"]["points"]))
    return drawing_fidelity(result.image, img, result.drawing.size_mm, result.scale_mm_per_px,
                            result.offset_mm, stipple_spacing(result.image.shape, n))
