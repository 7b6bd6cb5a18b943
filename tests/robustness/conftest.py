"""Fixtures of the robustness suite."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from robust_helpers import png_bytes, sample_image


@pytest.fixture
def image_file(tmp_path: Path) -> Path:
    """A valid 24 x 20 colour PNG."""
    p = tmp_path / "img.png"
    p.write_bytes(png_bytes(sample_image()))
    return p
