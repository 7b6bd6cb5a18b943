"""Separation of an image onto pens, and sharing the point budget between them."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tspbot.colour.cmyk import rgb_to_cmyk
from tspbot.colour.ink import check_rgb, ink_coverages
from tspbot.colour.kmeans import kmeans_palette
from tspbot.colour.palette import Palette, load_palette, palette_to_toml, preset_path
from tspbot.drawing import Pen
from tspbot.errors import ParameterError

__all__ = ["DROP_MIN_POINTS", "DROP_SHARE", "Separation", "allocate_points", "separate"]

#: A pen gets no points when its share of the budget would be below this fraction of N ...
DROP_SHARE = 0.01
#: ... or below this many points.
DROP_MIN_POINTS = 50
#: A pen whose total coverage is below this fraction of all ink is reported as unused by the image.
_UNUSED_INK = 1e-4


@dataclass
class Separation:
    """An image split into one coverage map per pen.

    Attributes
    ----------
    pens : list of Pen
        Length K, in drawing order.
    channels : ndarray, shape (K, H, W)
        Coverage (darkness) of each pen in [0, 1], in image pixels.
    overrides : dict of str to int
        Per-pen point counts from the palette file.
    pen_lengths : dict of str to float
        Metres of ink each pen lasts, from the palette file (``max_length_m``).
    dropped : list of dict
        Pens too light to matter: ``{"pen": name, "reason": str, "ink_share": float}``.
        :func:`allocate_points` adds the pens it gives no points.
    palette_toml : str or None
        The palette chosen by ``kmeans:K``, in the palette-file format; ``None`` otherwise.
    mode : str
        ``"cmyk-gcr"``, ``"ink"`` (subtractive ink model) or ``"kmeans"``.
    paper : str
        Paper colour ``"#rrggbb"``.
    stats : dict
        ``seconds`` (wall), ``cpu_seconds`` and ``ink`` (total coverage per pen, in pixels).
    """

    pens: list[Pen]
    channels: np.ndarray
    overrides: dict[str, int] = field(default_factory=dict)
    dropped: list[dict[str, Any]] = field(default_factory=list)
    palette_toml: str | None = None
    mode: str = "ink"
    paper: str = "#ffffff"
    stats: dict[str, Any] = field(default_factory=dict)
    pen_lengths: dict[str, float] = field(default_factory=dict)

    @property
    def ink(self) -> np.ndarray:
        """Ink mass per pen (sum of coverage over pixels), shape (K,)."""
        return self.channels.reshape(len(self.pens), -1).sum(axis=1)


def _resolve(palette: str | Path | Sequence[Pen]) -> tuple[str, Palette | int]:
    if isinstance(palette, (str, Path)):
        s = str(palette)
        if s.strip().lower() == "cmyk" and not Path(s).is_file():
            return "cmyk-gcr", load_palette(preset_path("cmyk"))
        if s.lower().startswith("kmeans:"):
            try:
                k = int(s.split(":", 1)[1])
            except ValueError:
                raise ParameterError(f"palette {s!r}: write kmeans:K with K a whole number, "
                                     "e.g. kmeans:6") from None
            return "kmeans", k
        return "ink", load_palette(palette)
    pens = list(palette)
    if not pens or not all(isinstance(p, Pen) for p in pens):
        raise ParameterError("palette must be 'cmyk', 'kmeans:K', a palette file, a preset name or a "
                             "non-empty sequence of tspbot.drawing.Pen")
    names = [p.name for p in pens]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ParameterError(f"duplicate pen name(s): {', '.join(dup)}")
    return "ink", Palette(pens=pens, source="<pens>")


def separate(rgb: np.ndarray, palette: str | Path | Sequence[Pen] = "cmyk", *,
             rng: int | np.random.Generator | None = None, gcr: float = 1.0) -> Separation:
    """Split an sRGB image into one coverage map per pen.

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3)
        sRGB in [0, 1] (see :func:`tspbot.imageio.load_image`).
    palette : str, Path or sequence of Pen
        ``"cmyk"``: sRGB -> CMYK with grey-component replacement (:func:`rgb_to_cmyk`).
        ``"kmeans:K"``: K pens clustered from the image (:func:`kmeans_palette`), then the ink model.
        A palette ``.toml`` path, a preset name (:func:`preset_names`) or a list of pens: the ink model
        (:func:`ink_coverages`).
    rng : int or Generator, optional
        Seed for ``kmeans:K``; same seed, same separation.
    gcr : float
        Grey-component replacement strength for ``"cmyk"`` (1 full, 0 none).

    Returns
    -------
    Separation

    Raises
    ------
    ParameterError, InputError
        Unknown palette, bad palette file (the message names the file and the pen), bad image array.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    rgb = check_rgb(rgb)
    mode, pal = _resolve(palette)
    palette_toml = None
    if mode == "cmyk-gcr":
        assert isinstance(pal, Palette)
        pens, overrides, paper = pal.pens, pal.overrides, pal.paper
        channels = rgb_to_cmyk(rgb, gcr=gcr)
    elif mode == "kmeans":
        assert isinstance(pal, int)
        pens, shares = kmeans_palette(rgb, pal, rng=rng)
        overrides, paper = {}, "#ffffff"
        palette_toml = palette_to_toml(
            pens, paper=paper,
            comments=[f"palette clustered from the image (kmeans:{pal}); pick pens of these colours",
                      "and use this file with --palette palette.toml"],
            pen_comments={p.name: f"{100 * s:.1f}% of the inked pixels" for p, s in zip(pens, shares, strict=True)})
        channels = ink_coverages(rgb, pens, paper=paper)
    else:
        assert isinstance(pal, Palette)
        pens, overrides, paper = pal.pens, pal.overrides, pal.paper
        channels = ink_coverages(rgb, pens, paper=paper)
    lengths = dict(pal.pen_lengths) if isinstance(pal, Palette) else {}
    sep = Separation(pens=list(pens), channels=channels, overrides=dict(overrides),
                     palette_toml=palette_toml, mode=mode, paper=paper, pen_lengths=lengths)
    ink = sep.ink
    total = float(ink.sum())
    for pen, m in zip(sep.pens, ink, strict=True):
        share = float(m) / total if total > 0 else 0.0
        if share < _UNUSED_INK and pen.name not in sep.overrides:
            sep.dropped.append({"pen": pen.name, "reason": "the image needs (almost) none of this ink",
                                "ink_share": share})
    sep.stats = {"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
                 "ink": {p.name: float(m) for p, m in zip(sep.pens, ink, strict=True)}}
    return sep


def _largest_remainder(weights: np.ndarray, total: int) -> np.ndarray:
    raw = weights / weights.sum() * total
    out = np.floor(raw).astype(np.int64)
    rest = total - int(out.sum())
    if rest > 0:
        out[np.argsort(-(raw - out), kind="stable")[:rest]] += 1
    return out


def allocate_points(separation: Separation, n_points: int | None = None, *,
                    spacing: float | None = None, min_share: float = DROP_SHARE,
                    min_points: int = DROP_MIN_POINTS) -> list[int]:
    """Share the point budget between the pens in proportion to their ink.

    Pens with a ``points`` override in the palette get exactly that many. The rest of ``n_points`` is
    shared in proportion to ink mass (sum of coverage); a pen whose share would fall below
    ``max(min_share * n_points, min_points)`` gets none and is appended to ``separation.dropped``
    (its points go to the other pens, so the counts still sum to ``n_points``); the pen with the most
    ink is never dropped.

    Parameters
    ----------
    separation : Separation
    n_points : int, optional
        Total points over all pens.
    spacing : float, optional
        Instead of ``n_points``: mean point spacing in pixels where a pen's coverage is 1, so that a pen
        gets ``ink / spacing**2`` points.
    min_share : float
        Smallest share of ``n_points`` worth drawing.
    min_points : int
        Smallest point count worth drawing.

    Returns
    -------
    list of int
        Points per pen, aligned with ``separation.pens``.
    """
    if (n_points is None) == (spacing is None):
        raise ParameterError("give exactly one of n_points or spacing")
    ink = separation.ink
    if spacing is not None:
        if not np.isfinite(spacing) or spacing <= 0:
            raise ParameterError(f"spacing must be a positive number of pixels, got {spacing!r}")
        free_ink = sum(float(m) for p, m in zip(separation.pens, ink, strict=True) if p.name not in separation.overrides)
        n_points = round(free_ink / spacing**2) + sum(separation.overrides.values())
    if isinstance(n_points, bool) or int(n_points) != n_points or n_points < 0:
        raise ParameterError(f"the number of points must be a non-negative integer, got {n_points!r}")
    n_points = int(n_points)
    counts = np.zeros(len(separation.pens), dtype=np.int64)
    fixed = 0
    for i, pen in enumerate(separation.pens):
        if pen.name in separation.overrides:
            counts[i] = separation.overrides[pen.name]
            fixed += int(counts[i])
    if fixed > n_points:
        raise ParameterError(f"the palette's per-pen points add up to {fixed}, more than the {n_points} "
                             "points asked for; raise --points or lower the overrides")
    rest = n_points - fixed
    already = {d["pen"] for d in separation.dropped}
    cand = [i for i, p in enumerate(separation.pens)
            if p.name not in separation.overrides and p.name not in already and ink[i] > 0]
    threshold = max(min_share * n_points, float(min_points))
    new_drops: list[dict[str, Any]] = []
    while len(cand) > 1:  # the pen with the most ink always keeps the budget
        w = ink[cand]
        shares = w / w.sum() * rest
        j = int(np.argmin(shares))
        if shares[j] >= threshold:
            break
        i = cand.pop(j)
        new_drops.append({
            "pen": separation.pens[i].name,
            "reason": f"too light to matter: its ink would earn {shares[j]:.0f} of {n_points} points, "
                      f"under the minimum of {threshold:.0f}",
            "ink_share": float(ink[i] / ink.sum()),
        })
    if cand and rest > 0:
        counts[cand] = _largest_remainder(ink[cand], rest)
    separation.dropped.extend(new_drops)
    return [int(c) for c in counts]
