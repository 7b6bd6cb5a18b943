"""Shared fixtures: the location of ../shared (optional) and small test images."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# CI must not fail on a draw that the previous run did not make: by default the property tests run a
# fixed (derandomized) sequence of examples. `HYPOTHESIS_PROFILE=explore` draws fresh examples each
# run (with more of them) to hunt for new failures; pin what it finds with `@example`.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", max_examples=400, database=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# CLI tests must not spawn compile-ahead children (tspbot._jit); tests/test_jit.py tests that part.
os.environ.setdefault("TSPBOT_NO_PREWARM", "1")

REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path | None:
    """``../shared`` beside the checkout, or ``$TSPBOT_SHARED``; ``None`` when absent."""
    env = os.environ.get("TSPBOT_SHARED")
    cand = Path(env) if env else REPO.parent / "shared"
    return cand if cand.is_dir() else None


@pytest.fixture
def shared() -> Path:
    d = shared_dir()
    if d is None:
        pytest.skip("../shared (the project's reference data) is not present beside the checkout")
    return d


@pytest.fixture
def small_rgb() -> np.ndarray:
    """A 48 x 64 colour test image: a dark-to-light ramp with a coloured disc."""
    h, w = 48, 64
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.ones((h, w, 3))
    img *= (0.2 + 0.8 * xx / (w - 1))[..., None]
    disc = (yy - 24) ** 2 + (xx - 20) ** 2 < 12**2
    img[disc] = [0.9, 0.2, 0.1]
    return img
