"""numba kernels of :func:`tspbot.export._numfmt.fixed_rows`: rows of fixed-point numbers, literal
text and per-row text written straight into one byte buffer.

A table is described field by field (``kind``, ``arg``, ``dec``, ...; see :func:`rows_size`).
:func:`rows_size` checks every number and measures every row, :func:`rows_write` writes the rows
into a buffer of exactly that size. Both give the text of ``%.{d}f`` / ``%d`` digit for digit for
the numbers that :func:`fixed_rows` accepts: already rounded to their decimals and below 2**50
scaled, so that the digits are those of one integer, ``|x| * 10**d``.

Written for speed on a plain CPU (a mural's goals are tens of millions of numbers):

- field by field over blocks of rows (a cursor per row), one tight loop per column;
- unsigned arithmetic only, and divisions by constants (multiply and shift; numba's signed ``//``
  and ``%`` add Python's rounding fix-ups, and mixing int64 with uint64 would go through floats);
- two digits per division from a table, eight at a time as two independent halves;
- no array is handed to an inlined helper inside a loop (numba would count references per row);
- indices masked to what they are, non-negative, so that numba drops its wraparound checks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# field kinds
LIT = 0  # literal text: arg = its text entry
FIX = 1  # float column, %.{dec}f: arg = row of fcols
FLT_INT = 2  # float column, %d (whole numbers only): arg = row of fcols
INT = 3  # integer column, %d: arg = row of icols
CODE = 4  # per-row text: arg = row of ccols, texts are entries tab0[i] .. tab0[i] + ntab[i] - 1
NONE = 5  # a field the caller already knows cannot be written: the table gives None here

# why :func:`rows_size` stopped at a field
OK = 0
BAD_NUMBER = 1  # a number % must write itself: the whole table is None
BAD_CODE = 2  # a code outside its table (numpy's indexing raises IndexError)

MAX_SCALED = float(2**50)  # largest |x| * 10**d written (see _numfmt)
MAX_INT = 2**62  # |k| above this: left to %
MAX_DECIMALS = 18  # 10**19 is the largest power of ten a uint64 holds (thresholds go one above)

# Masks an index known to be >= 0 (a byte offset below 1 TiB): numba checks every index for being
# negative (Python's wraparound) unless the compiler can prove it is not; those checks, one per
# byte written, took a quarter of the writer's time.
_IDX = (1 << 40) - 1

_PAIRS = np.frombuffer("".join(f"{k:02d}" for k in range(100)).encode(), dtype=np.uint8).copy()

# the number's modes in the column loops
_M_FIX = 0
_M_FLT_INT = 1
_M_INT = 2


def threshold(d: int) -> int:
    """``10**(d + 1)``: the smallest value scaled by ``10**d`` whose whole part has two digits
    (see :func:`_whole_digits`); the kernels take it per field."""
    return 10 ** (d + 1)


@njit(cache=True, nogil=True, inline="always")
def _whole_digits(u: np.uint64, t1: np.uint64) -> int:
    """Digits of the whole part of ``u / 10**d`` (1 for 0), where ``t1 = 10**(d + 1)``.

    No division: the whole part has ``k + 1`` digits or more exactly when ``u >= 10**(d + k)``.
    ``u < 2**62 < 10**19`` ends the loop before the threshold would leave the uint64 range.
    """
    nd = 1
    t = t1
    while u >= t:
        nd += 1
        t *= np.uint64(10)
    return nd


@njit(cache=True, nogil=True, inline="always")
def _sign_mag(x, s: float, mode: int) -> tuple[bool, bool, np.uint64]:
    """(ok, negative, ``|x| * s`` as an integer) of one value, as ``_numfmt._number_bytes``
    decides: not ok when ``%`` must write it itself (not finite, too large, not already rounded
    to its decimals, or a float ``%d`` would truncate)."""
    if mode == _M_INT:  # x is an int64
        if x > MAX_INT or x < -MAX_INT:  # also int64's minimum, which has no positive twin
            return False, False, np.uint64(0)
        return True, x < 0, np.uint64(abs(x))
    ks = np.rint(x * s)
    if not abs(ks) < MAX_SCALED:  # also NaN and inf
        return False, False, np.uint64(0)
    if mode == _M_FLT_INT:
        if ks != x:  # %d truncates: only whole numbers are taken
            return False, False, np.uint64(0)
        neg = math.copysign(1.0, x) < 0.0 and ks != 0.0  # %d writes -0.0 as "0"
    else:
        if ks / s != x:  # not rounded to its decimals: % must round it
            return False, False, np.uint64(0)
        neg = math.copysign(1.0, x) < 0.0  # %f writes -0.0 as "-0.000"
    return True, neg, np.uint64(abs(ks))


@njit(cache=True, nogil=True)
def _size_numbers(size: np.ndarray, col: np.ndarray, s: float, d: int, t1: np.uint64,
                  mode: int) -> bool:
    """Add each row's bytes of one numeric column to ``size``; False where a value fails."""
    tail = 1 + d if d > 0 else 0
    for r in range(len(col)):
        ok, neg, u = _sign_mag(col[r], s, mode)
        if not ok:
            return False
        size[r] += neg + _whole_digits(u, t1) + tail
    return True


@njit(cache=True, nogil=True)
def rows_size(kind: np.ndarray, arg: np.ndarray, dec: np.ndarray, scale: np.ndarray,
              thr: np.ndarray, fcols: np.ndarray, icols: np.ndarray, ccols: np.ndarray,
              tlen: np.ndarray, tab0: np.ndarray, ntab: np.ndarray,
              starts: np.ndarray) -> tuple[int, int]:
    """Where each row starts in the text (``starts``, shape (n + 1,), filled: ``starts[n]`` is
    the size), or where the rows cannot be written: returns ``(field, why)``.

    Fields are checked in order and the first that fails stops (``why`` BAD_NUMBER or BAD_CODE
    at ``field``; ``(-1, OK)`` when all pass), as :func:`_numfmt._fixed_rows_reference` stops at
    it. Codes below zero count from the table's end (numpy indexing).

    Parameters
    ----------
    kind, arg, dec, scale, thr, tab0, ntab : ndarray, shape (F,)
        Per field: its kind (LIT, FIX, ...), its text entry or row of ``fcols`` / ``icols`` /
        ``ccols``, its decimals, ``10.0**decimals`` and :func:`threshold` (uint64) of them (0 for
        ``%d``), its table's first text entry and size (CODE).
    fcols, icols, ccols : ndarray, shape (Nf, n), (Ni, n), (Nc, n)
        float64 and int64 columns, int64 codes.
    tlen : ndarray, shape (T,)
        Bytes of each text entry.
    """
    n = len(starts) - 1
    size = starts[1:]  # each row's bytes first, then the running sum
    size[:] = 0
    starts[0] = 0
    for i in range(len(kind)):
        k = kind[i]
        a = arg[i]
        if k == LIT:
            m = tlen[a]
            for r in range(n):
                size[r] += m
        elif k in (FIX, FLT_INT):
            mode = _M_FIX if k == FIX else _M_FLT_INT
            if not _size_numbers(size, fcols[a], scale[i], dec[i], thr[i], mode):
                return i, BAD_NUMBER
        elif k == INT:
            if not _size_numbers(size, icols[a], 1.0, 0, thr[i], _M_INT):
                return i, BAD_NUMBER
        elif k == CODE:
            col = ccols[a]
            t0 = tab0[i]
            m = ntab[i]
            for r in range(n):
                c = col[r]
                if c < 0:
                    c += m
                if c < 0 or c >= m:
                    return i, BAD_CODE
                size[r] += tlen[t0 + c]
        else:
            return i, BAD_NUMBER
    for r in range(n):
        starts[r + 1] += starts[r]
    return -1, OK


@njit(cache=True, nogil=True)
def _write_numbers(out: np.ndarray, cur: np.ndarray, col: np.ndarray, row0: int, s: float,
                   d: int, t1: np.uint64, mode: int) -> None:
    """Write rows ``row0 .. row0 + len(cur) - 1`` of one numeric column, row ``row0 + r`` at ``cur[r]``
    (moved past it): the decimals first, from the right; what is left of the integer is the whole
    part. (Whole columns and offsets, not slices: numba would compile every helper once more for
    a slice's array type.)"""
    pairs = _PAIRS
    hundred = np.uint64(100)
    ten = np.uint64(10)
    e8 = np.uint64(100_000_000)
    e4 = np.uint64(10_000)
    for r in range(len(cur)):
        _, neg, u = _sign_mag(col[row0 + r], s, mode)
        nw = _whole_digits(u, t1)
        p = cur[r] & _IDX
        out[p] = 45  # "-", kept only when neg (no branch: a sign is as good as random in a stream)
        p += neg
        end = p + nw + (1 + d if d > 0 else 0)
        if d > 0:
            out[p + nw] = 46  # "."
        for seg in range(2):  # the d decimals ending at end, then the nw whole digits
            nd = d if seg == 0 else nw
            j = end if seg == 0 else p + nw
            while nd >= 8:  # two independent halves of two pairs each
                qt = u // e8
                v = u - qt * e8
                hi = v // e4
                lo = v - hi * e4
                h1 = hi // hundred
                l1 = lo // hundred
                r0 = np.intp(lo - l1 * hundred) * 2
                r1 = np.intp(l1) * 2
                r2 = np.intp(hi - h1 * hundred) * 2
                r3 = np.intp(h1) * 2
                b = (j - 8) & _IDX
                out[b + 6] = pairs[r0]
                out[b + 7] = pairs[r0 + 1]
                out[b + 4] = pairs[r1]
                out[b + 5] = pairs[r1 + 1]
                out[b + 2] = pairs[r2]
                out[b + 3] = pairs[r2 + 1]
                out[b] = pairs[r3]
                out[b + 1] = pairs[r3 + 1]
                u = qt
                j -= 8
                nd -= 8
            while nd >= 2:
                qt = u // hundred
                r2 = np.intp(u - qt * hundred) * 2
                b = (j - 2) & _IDX
                out[b] = pairs[r2]
                out[b + 1] = pairs[r2 + 1]
                u = qt
                j -= 2
                nd -= 2
            if nd:
                qt = u // ten
                out[(j - 1) & _IDX] = np.uint8(u - qt * ten) + np.uint8(48)
                u = qt
        cur[r] = end


@njit(cache=True, nogil=True)
def _write_texts(out: np.ndarray, cur: np.ndarray, codes: np.ndarray, row0: int, t0: int,
                 nt: int, blob: np.ndarray, tstart: np.ndarray, tlen: np.ndarray) -> None:
    """Write text entry ``t0 + codes[row0 + r]`` (codes below zero from the table's end) at
    ``cur[r]``."""
    for r in range(len(cur)):
        c = codes[row0 + r]
        if c < 0:
            c += nt
        e = t0 + c
        s0 = tstart[e] & _IDX
        m = tlen[e]
        p = cur[r] & _IDX
        for j in range(m):
            out[p + j] = blob[s0 + j]
        cur[r] = p + m


_BLOCK = 512  # rows written field by field at a time (their text stays in the L1/L2 cache)


@njit(cache=True, nogil=True)
def rows_write(kind: np.ndarray, arg: np.ndarray, dec: np.ndarray, scale: np.ndarray,
               thr: np.ndarray, fcols: np.ndarray, icols: np.ndarray, ccols: np.ndarray,
               blob: np.ndarray, tstart: np.ndarray, tlen: np.ndarray, tab0: np.ndarray,
               ntab: np.ndarray, starts: np.ndarray, out: np.ndarray) -> None:
    """Write the rows that :func:`rows_size` measured (``starts``) into ``out`` (``starts[-1]``
    bytes). Every number and code must have passed :func:`rows_size`.

    ``blob`` holds every text entry's bytes (entry ``e`` at ``tstart[e]``, ``tlen[e]`` bytes);
    the other arguments as :func:`rows_size`.
    """
    n = len(starts) - 1
    lit = np.zeros(n, np.int64)  # code 0 of a literal's one-entry table
    for b0 in range(0, n, _BLOCK):
        b1 = min(n, b0 + _BLOCK)
        cur = starts[b0:b1].copy()
        for i in range(len(kind)):
            k = kind[i]
            a = arg[i]
            if k == FIX:
                _write_numbers(out, cur, fcols[a], b0, scale[i], dec[i], thr[i], _M_FIX)
            elif k == FLT_INT:
                _write_numbers(out, cur, fcols[a], b0, 1.0, 0, thr[i], _M_FLT_INT)
            elif k == INT:
                _write_numbers(out, cur, icols[a], b0, 1.0, 0, thr[i], _M_INT)
            elif k == LIT:
                _write_texts(out, cur, lit, b0, a, 1, blob, tstart, tlen)
            else:  # CODE
                _write_texts(out, cur, ccols[a], b0, tab0[i], ntab[i], blob, tstart, tlen)
