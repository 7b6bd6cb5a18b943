"""sRGB -> CMYK with grey-component replacement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.colour import rgb_to_cmyk, separate
from tspbot.errors import ParameterError


def test_grey_ramp_is_black_alone_under_full_gcr():
    v = np.linspace(0, 1, 33)
    ramp = np.repeat(np.repeat(v[None, :, None], 3, axis=2), 4, axis=0)
    sep = separate(ramp, "cmyk")
    assert [p.name for p in sep.pens] == ["cyan", "magenta", "yellow", "black"]
    assert sep.mode == "cmyk-gcr"
    np.testing.assert_allclose(sep.channels[:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(sep.channels[3], 1.0 - ramp[..., 0], atol=1e-12)


def test_no_gcr_is_plain_cmy():
    rgb = np.random.default_rng(0).random((4, 5, 3))
    c = rgb_to_cmyk(rgb, gcr=0.0)
    np.testing.assert_allclose(c[:3], 1.0 - np.moveaxis(rgb, 2, 0))
    assert c[3].max() == 0.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), gcr=st.floats(0.0, 1.0))
def test_gcr_keeps_the_colour(seed, gcr):
    rgb = np.random.default_rng(seed).random((3, 4, 3))
    c = rgb_to_cmyk(rgb, gcr=gcr)
    assert c.min() >= 0.0
    assert c.max() <= 1.0
    # (1 - C)(1 - K) = R, and likewise for M, Y
    np.testing.assert_allclose((1 - c[:3]) * (1 - c[3]), np.moveaxis(rgb, 2, 0), atol=1e-9)
    # more GCR, more black
    assert np.all(rgb_to_cmyk(rgb, gcr=1.0)[3] >= c[3] - 1e-12)


def test_bad_gcr():
    with pytest.raises(ParameterError, match="gcr"):
        rgb_to_cmyk(np.zeros((1, 1, 3)), gcr=1.5)
