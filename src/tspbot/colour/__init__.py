"""Colour separation: an image split into one coverage map per real pen.

Three ways to choose the pens:

- ``"cmyk"``: sRGB -> CMYK with grey-component replacement (:func:`rgb_to_cmyk`);
- a palette file or preset (:func:`load_palette`, :func:`preset_names`): the pens one owns, separated
  with a subtractive ink model in which optical densities add (:func:`ink_coverages`);
- ``"kmeans:K"``: K pens clustered from the image's colours (:func:`kmeans_palette`), written back as a
  palette file (:attr:`Separation.palette_toml`).

:func:`allocate_points` shares a point budget by ink; :func:`reconstruct` rebuilds the image from the
channels and :func:`color_fidelity` measures CIEDE2000 at the stipple spacing.
"""

from __future__ import annotations

from tspbot.colour.cmyk import rgb_to_cmyk
from tspbot.colour.fidelity import color_fidelity, separation_fidelity, stipple_spacing
from tspbot.colour.ink import ink_coverages, reconstruct
from tspbot.colour.kmeans import kmeans_palette
from tspbot.colour.palette import (
    Palette,
    list_palettes,
    load_palette,
    palette_to_toml,
    parse_palette,
    preset_names,
)
from tspbot.colour.separate import Separation, allocate_points, separate

__all__ = [
    "Palette",
    "Separation",
    "allocate_points",
    "color_fidelity",
    "ink_coverages",
    "kmeans_palette",
    "list_palettes",
    "load_palette",
    "palette_to_toml",
    "parse_palette",
    "preset_names",
    "reconstruct",
    "rgb_to_cmyk",
    "separate",
    "separation_fidelity",
    "stipple_spacing",
]
