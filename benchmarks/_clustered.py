"""Generated clustered instances for the tour benchmark (issue 27).

Tone-true drawings put their points in the darks and leave the highlights empty, so their TSP sets
are clustered: dense regions with empty space between them. Two families, both deterministic:

- ``blobs-<spread>``: ``n`` points in Gaussian blobs whose centres are uniform in a 10^6 square;
  ``spread`` is the blob standard deviation as a fraction of the square side (0.005 tight,
  0.02 medium, 0.05 loose). Blob weights vary (Dirichlet), coordinates are rounded to integers and
  duplicates dropped, so ``n`` is approximate.
- ``stipple-dark2``: LBG stipples of a high-contrast image (the bundled Starry Night, contrast
  stretched) at a density proportional to darkness squared, which empties the light areas.

Lengths are Euclidean on the coordinates (no TSPLIB rounding); there is no known optimum, so the
benchmark measures gaps against the best tour found by any method in the run.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

SIDE = 1_000_000.0
SPREADS = {"blobs-0.005": 0.005, "blobs-0.02": 0.02, "blobs-0.05": 0.05}
NAMES = (*SPREADS, "stipple-dark2")


def blobs(
    n: int = 20_000, spread: float = 0.02, *, clusters: int = 60, seed: int = 27
) -> np.ndarray:
    """Gaussian blobs, (about ``n``, 2) float64, integer-valued, distinct."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.1 * SIDE, 0.9 * SIDE, size=(clusters, 2))
    weights = rng.dirichlet(np.full(clusters, 1.5))
    which = rng.choice(clusters, size=n, p=weights)
    # each blob gets its own scale around ``spread`` so the set has several densities
    scale = spread * SIDE * rng.uniform(0.5, 1.5, size=clusters)
    pts = centres[which] + rng.standard_normal((n, 2)) * scale[which, None]
    pts = np.clip(np.rint(pts), 0, SIDE)
    return np.unique(pts, axis=0)


def _image_darkness() -> np.ndarray:
    from PIL import Image

    path = (
        Path(__file__).resolve().parents[1] / "src" / "tspbot" / "data" / "starry_night_576x448.jpg"
    )
    grey = np.asarray(Image.open(path).convert("L"), dtype=np.float64) / 255.0
    dark = 1.0 - grey
    # contrast stretch (2nd-98th percentile), then density proportional to darkness squared
    lo, hi = np.percentile(dark, [2, 98])
    dark = np.clip((dark - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    return dark**2


def stipple_dark2(n: int = 20_000, *, seed: int = 27, iterations: int = 15) -> np.ndarray:
    """LBG stipples of the bundled image at density ∝ darkness², scaled to pixel units × 100."""
    from tspbot.stipple import stipple

    res = stipple(_image_darkness(), n, rng=seed, max_iterations=iterations)
    pts = np.asarray(res.points, dtype=np.float64) * 100.0
    return np.unique(np.rint(pts), axis=0)


@lru_cache(maxsize=8)
def instance(name: str, n: int = 20_000) -> np.ndarray:
    """Points of the named generated instance (cached per process)."""
    if name in SPREADS:
        return blobs(n, SPREADS[name])
    if name == "stipple-dark2":
        return stipple_dark2(n)
    raise KeyError(f"unknown generated instance {name!r}; choose from {', '.join(NAMES)}")
