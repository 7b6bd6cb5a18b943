"""The numpy formatter of the trajectory CSV and the goals files writes what ``%`` writes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.export._numfmt import fixed_rows


def _percent(t, q, pen, codes, ends):
    fmt = ",".join(["%.6f"] + ["%.9f"] * q.shape[1] + ["%d"])
    return "".join(fmt % (t[i], *q[i], pen[i]) + ends[codes[i]] for i in range(len(t))).encode()


def _fields(t, q, pen, codes, ends):
    fields = [(t, 6)]
    for j in range(q.shape[1]):
        fields += [",", (q[:, j], 9)]
    return [*fields, ",", (pen, None), (codes, ends)]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 300), st.sampled_from([1e-3, 1.0, 4.0, 1e5]))
def test_rounded_rows_are_written_digit_for_digit_like_percent(seed, n, spread):
    rng = np.random.default_rng(seed)
    q = np.round(rng.normal(0.0, spread, (n, 3)), 9) + 0.0
    if n >= 4:  # the corner cases: zeros, the smallest step either side, a whole number
        q[:4, 0] = [0.0, 1e-9, -1e-9, -7.0]
    t = np.round(np.cumsum(rng.random(n) * spread), 6)
    pen = rng.integers(-1, 2, n).astype(np.int8)
    ends = [",cyan\n", ',"a, b"\n', ",\n"]
    codes = rng.integers(0, 3, n)
    assert fixed_rows(_fields(t, q, pen, codes, ends), n) == _percent(t, q, pen, codes, ends)


def test_negative_zero_is_written_as_percent_writes_it():
    x = np.array([-0.0, 0.0])
    assert fixed_rows([(x, 3), ";"], 2) == b"%.3f;%.3f;" % (-0.0, 0.0)  # "-0.000;0.000;"
    assert fixed_rows([(x, None), ";"], 2) == b"%d;%d;" % (-0.0, 0.0)  # "0;0;"


@pytest.mark.parametrize("bad", [np.nan, np.inf, 0.1234567891, 1e12])
def test_a_value_it_cannot_write_exactly_is_left_to_percent(bad):
    # not finite, not rounded to the decimals (% would round it), or too large for exact digits
    assert fixed_rows([(np.array([0.5, bad]), 9)], 2) is None


def test_whole_floats_as_integers_and_empty_tables():
    assert fixed_rows([(np.array([3.0, -12.0]), None), "|"], 2) == b"3|-12|"
    assert fixed_rows([(np.array([2.5]), None)], 1) is None  # %d would truncate
    assert fixed_rows([(np.empty(0), 9), "x"], 0) == b""


def test_text_with_nul_is_refused():
    with pytest.raises(ValueError, match="NUL"):
        fixed_rows(["a\x00b"], 1)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 4), st.sampled_from([1e-3, 1.0, 300.0]),
       st.sampled_from([" ", "\n", ";", "", "a"]))
def test_svg_pairs_are_the_percent_text_compacted(seed, decimals, spread, sep):
    from tspbot.export._numfmt import compact, pairs

    rng = np.random.default_rng(seed)
    p = rng.normal(0.0, spread, (200, 2))
    p[:3] = [[0.0, -0.0], [-4e-5, 5e-5], [10.0, -2.5]]  # -0 after rounding, whole numbers
    q = np.round(p, decimals) + 0.0
    f = f"%.{decimals}f,%.{decimals}f"
    assert pairs(p, decimals, sep) == compact(sep.join([f] * len(q)) % tuple(q.ravel()))
