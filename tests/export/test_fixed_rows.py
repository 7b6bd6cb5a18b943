"""The formatter of the trajectory CSV and the goals files writes what ``%`` writes.

:func:`fixed_rows` writes with numba kernels (:mod:`tspbot.export._numfmt_kernels`); its first,
numpy-only implementation is kept as :func:`_fixed_rows_reference`. The kernels must give the same
bytes as it, and both the bytes of ``%``, for every table the reference answers, and None or the
same exception everywhere else (two deliberate differences: integers beyond int64, noted below).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.export import _numfmt
from tspbot.export._numfmt import _fixed_rows_reference, fixed_rows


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


# --- the kernels against the reference and against % ------------------------------------------


def _by_percent(fields, n):
    """The rows as ``%`` writes them, one value at a time (the definition both must meet)."""
    out = []
    for r in range(n):
        for f in fields:
            if isinstance(f, str):
                out.append(f)
            elif isinstance(f[1], list):
                out.append((f[1] or [""])[int(np.asarray(f[0])[r])])  # no texts: one empty
            elif f[1] is None:
                out.append("%d" % np.asarray(f[0]).reshape(-1)[r])  # noqa: UP031 - % is the point
            else:
                out.append(f"%.{f[1]}f" % np.asarray(f[0]).reshape(-1)[r])
    return "".join(out).encode()


def _agree(fields, n):
    """fixed_rows == the reference, and == % whenever it writes: returns what it wrote."""
    got = fixed_rows(fields, n)
    assert got == _fixed_rows_reference(fields, n)
    if got is not None:
        assert got == _by_percent(fields, n)
    return got


def _edges(d: int) -> np.ndarray:
    """Values already rounded to d decimals that exercise every digit path."""
    s = 10.0**d
    lim = 2**50 - 1  # the largest scaled value written
    k = [0, 1, 9, 10, 11, 99, 100, 101, 999, 10**d - 1, 10**d, 10**d + 1, 10**(d + 1) - 1,
         10**(d + 1), 123456789, 10**8 - 1, 10**8, 10**9 - 1, 10**12 + 7, 10**15 - 1, lim - 1, lim]
    k = np.array([v for v in k if v <= lim], dtype=np.int64)
    x = np.concatenate([k, -k]) / s
    return np.concatenate([x, [-0.0, 0.0]])


@pytest.mark.parametrize("d", [*range(0, 13), 15, 16, 18])
def test_every_digit_count_and_rounding_boundary_like_percent(d):
    x = _edges(d)
    ks = np.rint(x * 10.0**d)
    ok = (ks / 10.0**d == x) & (np.abs(ks) < 2**50)  # what it takes (all, but for large d)
    assert ok.sum() > len(x) // 2
    assert _agree([(x[ok], d), ";"], int(ok.sum())) is not None
    # 9.9995-type values rounded by numpy to d decimals either way round, and every neighbour
    rng = np.random.default_rng(d)
    y = np.round(rng.choice([9.9995, 0.0005, 1.5, 2.5, 999.9995, 0.05], 200)
                 * rng.choice([1.0, -1.0, 1e-3, 1e3], 200), d) + 0.0
    y = y[np.abs(y) * 10.0**d < 2**50]
    assert _agree([(y, d), "|"], len(y)) is not None


def test_the_largest_values_are_written_and_one_step_more_is_left_to_percent():
    big = (2**50 - 1) / 1e9  # the largest |x| * 1e9 written: 1125899.906842623
    assert fixed_rows([(np.array([big, -big]), 9), ","], 2) == b"%.9f,%.9f," % (big, -big)
    assert _agree([(np.array([0.5, (2**50) / 1e9]), 9)], 2) is None
    assert _agree([(np.array([2.0**50 - 1, -(2.0**50 - 1)]), None), ","], 2) is not None
    assert _agree([(np.array([2.0**50]), None)], 1) is None
    assert _agree([(np.array([2**62, -(2**62), 0]), None), ","], 3) is not None
    assert _agree([(np.array([2**62 + 1]), None)], 1) is None
    assert _agree([(np.array([-(2**62) - 1]), None)], 1) is None


def test_values_percent_must_round_or_cannot_write_give_none():
    for bad, d in [(np.nan, 9), (np.inf, 9), (-np.inf, 9), (0.1234567891, 9), (1e12, 9),
                   (9.9995, 3), (-9.9995, 3), (0.0005, 3), (5e-10, 9), (2.5, 0)]:
        assert _agree([(np.array([0.5, bad, 1.0]), d), ";"], 3) is None
    assert _agree([(np.array([1.0, 2.5]), None)], 2) is None  # %d would truncate 2.5
    assert _agree([(np.array([1, 2]), 3)], 2) is None  # integers with decimals: left to %
    assert _agree([(np.array([np.nan]), None)], 1) is None


def test_negative_zero_and_whole_floats():
    x = np.array([-0.0, 0.0, -1.0, 1.0, -1e-9])
    assert _agree([(x, 9), ";"], 5) == b"-0.000000000;0.000000000;-1.000000000;1.000000000;-0.000000001;"
    assert _agree([(x[:4], None), ";"], 4) == b"0;0;-1;1;"  # %d writes -0.0 as 0
    assert _agree([(x[:4], 0), ";"], 4) == b"-0;0;-1;1;"  # %.0f keeps the sign


@pytest.mark.parametrize("dtype", [np.int8, np.uint8, np.int16, np.int32, np.int64, np.uint64,
                                   np.bool_, np.float32, np.float16])
def test_column_dtypes(dtype):
    rng = np.random.default_rng(3)
    if np.dtype(dtype).kind == "f":
        v = (rng.integers(-2000, 2000, 300) / 8).astype(dtype)  # eighths: exact in float16 too
        fields = [(v, 3), ",", (v, None if dtype == np.float16 else 4), "\n"]
        if dtype == np.float16:
            fields[2] = (np.round(v), None)
    else:
        info = np.iinfo(dtype) if dtype != np.bool_ else None
        lo, hi = (0, 2) if info is None else (max(info.min, -(2**62)), min(info.max, 2**62))
        v = np.concatenate([rng.integers(lo, hi, 296, dtype=np.int64 if hi <= 2**62 else None),
                            [lo, hi - 1, 0, 1]]).astype(dtype)
        fields = [(v, None), "\n"]
    assert _agree(fields, 300) is not None


def test_integers_beyond_int64_are_left_to_percent():
    # the two inputs where the kernels differ from the reference on purpose: the reference's int64
    # cast wraps uint64 values above 2**63 round to negative numbers and writes int64's minimum as
    # "-2"; % writes both right, so fixed_rows leaves them to it
    u = np.array([2**64 - 1, 5], dtype=np.uint64)
    assert fixed_rows([(u, None), ","], 2) is None
    assert _fixed_rows_reference([(u, None), ","], 2) == b"-1,5,"  # the reference's wrong text
    m = np.array([np.iinfo(np.int64).min, 0])
    assert fixed_rows([(m, None), ","], 2) is None
    assert _fixed_rows_reference([(m, None), ","], 2) != b"%d,%d," % (m[0], m[1])
    assert _agree([(np.array([2**62, 7], np.uint64), None), ","], 2) == b"%d,7," % 2**62


def test_codes_count_from_the_end_and_bad_codes_raise_as_numpy_does():
    texts = ["a", "bb", ""]
    codes = np.array([0, 1, 2, -1, -3, 2])
    assert _agree([(codes, texts), "|"], 6) == b"a|bb|||a||"
    with pytest.raises(IndexError):
        fixed_rows([(np.array([0, 3]), texts)], 2)
    with pytest.raises(IndexError):
        fixed_rows([(np.array([-4]), texts)], 1)
    assert _agree([(np.array([0, -1]), []), "x"], 2) == b"xx"  # no texts: one empty entry


def test_the_first_field_that_fails_decides_as_before():
    none_first = [(np.array([np.nan]), 3), "a\x00b"]
    assert fixed_rows(none_first, 1) is None  # the reference returns before it sees the NUL
    with pytest.raises(ValueError, match="NUL"):
        fixed_rows(["a\x00b", (np.array([np.nan]), 3)], 1)
    with pytest.raises(IndexError):
        fixed_rows([(np.array([5]), ["x"]), (np.array([np.nan]), 3)], 1)
    assert fixed_rows([(np.array([np.nan]), 3), (np.array([5]), ["x"])], 1) is None
    with pytest.raises(ValueError, match="NUL"):
        fixed_rows([(np.array([0]), ["ok", "a\x00"])], 1)


def test_odd_inputs_go_to_the_reference_and_fare_exactly_as_there():
    x = np.array([0.5, 1.25])
    z = np.zeros(2)
    cases = [([(x, 9), "x"], 0), ([(np.empty(0), 9), "x"], 0),  # no rows
             ([(x, 9)], 2), ([(x, 9), (x[:1], 9)], 2),  # lengths that do not match n
             ([(x.reshape(2, 1), 3), ";"], 2), ([(list(x), 2)], 2),  # any array-like
             ([(np.array(["1.5", "2"]), 2)], 2), ([], 2)]  # neither numbers nor codes; nothing
    # decimals the reference cannot take (10**19 overflows int64, negative ones index past its
    # columns) or answers None for
    cases += [([(v, d)], 2) for v in (x, z) for d in (19, 40, -1, -3)]
    raised = 0
    for fields, n in cases:
        try:
            want = _fixed_rows_reference(fields, n)
        except Exception as e:  # whatever the reference raises, fixed_rows must raise too
            raised += 1
            with pytest.raises(type(e)):
                fixed_rows(fields, n)
        else:
            assert fixed_rows(fields, n) == want
    assert raised >= 5


def test_the_streams_tables_are_written_by_the_kernels(monkeypatch):
    # the kernels answer a stream's table themselves; the reference is only a fallback
    def no(*_):
        raise AssertionError("fell back to the numpy formatter")

    monkeypatch.setattr(_numfmt, "_fixed_rows_reference", no)
    rng = np.random.default_rng(5)
    q = np.round(rng.normal(0, 2, (500, 6)), 9) + 0.0
    ns = rng.integers(0, 10**10, 500)
    fields = [(q[:, j], 9) for j in range(6)] + [",", (ns // 10**9, None), (ns % 10**9, None), "\n"]
    assert fixed_rows(fields, 500) == _by_percent(fields, 500)
    assert fixed_rows([(np.array([np.nan]), 3)], 1) is None  # None without the fallback too


def test_tables_longer_than_the_kernels_block_of_rows():
    from tspbot.export._numfmt_kernels import _BLOCK

    n = 2 * _BLOCK + 37  # whole blocks and a part of one
    rng = np.random.default_rng(11)
    q = np.round(rng.normal(0, 3, (n, 2)), 9) + 0.0
    fields = [(np.round(np.cumsum(rng.random(n)), 6), 6), ",", (q[:, 0], 9), ",", (q[:, 1], 9),
              ",", (rng.integers(-1, 2, n).astype(np.int8), None), (rng.integers(0, 2, n), [",a\n", "\n"])]
    assert _agree(fields, n) is not None


_KINDS = st.sampled_from(["text", "fix", "whole", "int", "code"])


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 120), st.lists(_KINDS, min_size=1, max_size=8),
       st.sampled_from([1e-6, 1e-2, 1.0, 3e3, 1e6]), st.booleans())
def test_random_tables_agree_with_the_reference_and_percent(seed, n, kinds, spread, spoil):
    rng = np.random.default_rng(seed)
    fields = []
    for k in kinds:
        d = int(rng.integers(0, 13))
        if k == "text":
            fields.append(["", ",", '", "', "é", "\n"][int(rng.integers(0, 5))])
        elif k == "fix":
            x = np.round(rng.normal(0, spread, n), d) + rng.choice([0.0, -0.0])
            fields.append((np.where(np.abs(x) * 10.0**d < 2**50, x, 0.0), d))
        elif k == "whole":
            fields.append((np.round(rng.normal(0, spread, n)).clip(-(2**49), 2**49), None))
        elif k == "int":
            fields.append((rng.integers(-(10 ** int(rng.integers(1, 19))), 10**18, n), None))
        else:
            fields.append((rng.integers(-3, 3, n), ["cyan", "", '"a, b"']))
    nums = [i for i, f in enumerate(fields) if isinstance(f, tuple) and isinstance(f[1], int)]
    spoilt = spoil and bool(nums)
    if spoilt:  # one value % must round itself: the whole table is None
        i = nums[int(rng.integers(0, len(nums)))]
        x = fields[i][0].copy()
        x[int(rng.integers(0, n))] = 0.3 * 10.0 ** -fields[i][1]
        fields[i] = (x, fields[i][1])
    assert (_agree(fields, n) is None) == spoilt
