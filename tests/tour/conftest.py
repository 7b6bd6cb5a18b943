"""Shared point sets for the tour tests (small, so that the suite stays fast)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def shared_dir() -> Path | None:
    """The ../shared data folder next to the repository, or $TSPBOT_SHARED; None when absent."""
    env = os.environ.get("TSPBOT_SHARED")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared"
    return root if root.is_dir() else None


@pytest.fixture
def tsp_data() -> Path:
    root = shared_dir()
    if root is None or not (root / "data" / "tsp").is_dir():
        pytest.skip("../shared/data/tsp is absent (set TSPBOT_SHARED to run the TSPLIB data tests)")
    return root / "data" / "tsp"
