"""Compact, fast number formatting: SVG path data, G-code, and the tables of the robot streams
(trajectory CSV, goals JSON) written digit for digit as ``%`` would, by numpy."""

from __future__ import annotations

import operator
import re
from typing import NamedTuple

import numpy as np

from tspbot.export import _numfmt_kernels as K

_TRAIL = re.compile(r"(\.\d*?[1-9])0+\b|\.0+\b")
_NEGZERO = re.compile(r"(?<![\d.])-0(?![\d.])")
_SEP_OK = re.compile(r"[^\w.\-]+")


def compact(text: str) -> str:
    """Strip trailing zeros (``1.500`` -> ``1.5``, ``2.000`` -> ``2``) and ``-0`` from formatted numbers."""
    return _NEGZERO.sub("0", _TRAIL.sub(r"\1", text))


def pairs(points: np.ndarray, decimals: int = 3, sep: str = " ") -> str:
    """``"x,y x,y ..."`` for points of shape (N, 2), ``decimals`` digits, compacted."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) == 0:
        return ""
    p = np.round(p, decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
    # the same text, several times faster than % and the regular expressions; only where the
    # separator keeps numbers apart as those expressions see them (non-word characters)
    if len(p) >= 64 and _SEP_OK.fullmatch(sep):
        fast = _pairs_fast(p, decimals, sep)
        if fast is not None:
            return fast
    f = f"%.{decimals}f,%.{decimals}f"
    return compact(sep.join([f] * len(p)) % tuple(p.ravel()))


def number(x: float, decimals: int = 3) -> str:
    """One number, compacted."""
    return compact(f"{round(float(x), decimals) + 0.0:.{decimals}f}")


# --- whole tables of fixed-point numbers, formatted by numpy instead of one ``%`` per number ----

#: A field of :func:`fixed_rows`: text that every row has, a numeric column ``(values (n,), decimals)``
#: (``decimals`` None: an integer, ``%d``), or per-row text ``(codes (n,) int, texts)``.
Field = str | tuple[np.ndarray, int | None] | tuple[np.ndarray, list[str]]

# Largest |value| * 10**decimals written: the double nearest to k / 10**d then lies well within
# half a unit of the last decimal of k, so ``%.{d}f`` prints exactly the digits of k. One value
# for the numpy reference and the kernels.
_MAX_SCALED = K.MAX_SCALED


def _text_bytes(text: str) -> np.ndarray:
    b = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    if (b == 0).any():
        raise ValueError("fixed_rows texts must not contain NUL")  # NUL marks padding below
    return b


def _number_bytes(values: np.ndarray, decimals: int | None, *, compact: bool = False
                  ) -> np.ndarray | None:
    """``%.{decimals}f`` (``%d`` for None) of each value as rows of bytes, NUL-padded; None if
    some value cannot be written exactly this way (not finite, too large, or not already rounded
    to ``decimals``: then ``%`` must do its own rounding). ``compact``: as :func:`compact` leaves
    it (no trailing zeros, no point without decimals, ``0`` for ``-0``)."""
    d = 0 if decimals is None else int(decimals)
    if values.dtype.kind in "iub":
        if decimals is not None:
            return None
        k = values.astype(np.int64)
        neg = k < 0
        mag = np.abs(k)
        if (mag > 2**62).any():
            return None
    else:
        x = np.asarray(values, dtype=np.float64)
        scale = 10.0**d
        ks = np.rint(x * scale)
        if not (np.isfinite(ks).all() and (np.abs(ks) < _MAX_SCALED).all()):
            return None
        if decimals is None:
            if not np.array_equal(ks, x):  # %d truncates; only whole numbers are taken here
                return None
        elif not np.array_equal(ks / scale, x):  # not rounded to d decimals: leave it to %
            return None
        neg = np.signbit(x)  # %f writes -0.0 as "-0.000"
        if decimals is None:
            neg &= ks != 0  # but %d writes it as "0"
        mag = np.abs(ks).astype(np.int64)
    whole = mag // (10**d)
    frac = mag - whole * (10**d)
    nd = 1
    while (whole >= 10**nd).any():
        nd += 1
    n = len(mag)
    width = 1 + nd + (1 + d if d else 0)
    out = np.zeros((n, width), dtype=np.uint8)
    if compact:
        neg = neg & (mag != 0)
    out[:, 0] = np.where(neg, ord("-"), 0)
    digits = np.ones(n, dtype=np.int64)  # digits of the whole part: "0" has one
    for p in range(1, nd):
        digits += whole >= 10**p
    for p in range(nd):  # p-th digit from the right of the whole part
        col = 1 + nd - 1 - p
        out[:, col] = np.where(p < digits, ord("0") + (whole // 10**p) % 10, 0)
    if d:
        out[:, 1 + nd] = ord(".")
        zeros = np.ones(n, dtype=bool)  # compact: the digits after it so far all zero
        for p in range(d):
            digit = (frac // 10**p) % 10
            zeros &= digit == 0
            out[:, 1 + nd + d - p] = np.where(compact & zeros, 0, ord("0") + digit)
        if compact:
            out[:, 1 + nd] = np.where(frac == 0, 0, ord("."))
    return out


def _pairs_fast(p: np.ndarray, decimals: int, sep: str) -> str | None:
    """:func:`pairs` formatted by numpy (None where :func:`_number_bytes` cannot)."""
    x = _number_bytes(p[:, 0], decimals, compact=True)
    y = _number_bytes(p[:, 1], decimals, compact=True)
    if x is None or y is None:
        return None
    gaps = [np.broadcast_to(_text_bytes(t), (len(p), len(t.encode("utf-8")))) for t in (",", sep)]
    m = np.concatenate([x, gaps[0], y, gaps[1]], axis=1)
    text = m[m != 0].tobytes().decode("utf-8")
    return text[: len(text) - len(sep)]


def fixed_rows(fields: list[Field], n: int) -> bytes | None:
    """``n`` rows of text, each the concatenation of ``fields`` (see :data:`Field`), as bytes.

    What ``"".join(fmt % row)`` gives with ``%.{d}f`` / ``%d`` for the numeric fields, digit for
    digit: the numbers must already be rounded to their decimals (as every exported stream is),
    else None is returned and the caller formats with ``%`` itself. Written by two numba kernels
    (:mod:`tspbot.export._numfmt_kernels`: measure every row, then write the rows into one buffer
    of exactly their size), 4-7 times less CPU than numpy's column-by-column digits
    (:func:`_fixed_rows_reference`) on the paper-size job's CSV and goals.

    Raises
    ------
    ValueError
        A text contains NUL.
    IndexError
        A code lies outside its texts (negative codes count from the end, as numpy indexes).
    """
    try:
        packed = _pack(fields, n)
    except Exception:
        # an input the old formatter refused (NUL in a text, decimals it cannot take, a code it
        # cannot index): it raises, or answers None for an earlier field, exactly as it did
        return _fixed_rows_reference(fields, n)
    if packed is None:  # outside the kernels' domain (n == 0, odd dtypes or decimals)
        return _fixed_rows_reference(fields, n)
    starts = np.empty(n + 1, dtype=np.int64)
    _, why = K.rows_size(packed.kind, packed.arg, packed.dec, packed.scale, packed.thr,
                         packed.fcols, packed.icols, packed.ccols, packed.tlen, packed.tab0,
                         packed.ntab, starts)
    if why == K.BAD_CODE:
        return _fixed_rows_reference(fields, n)  # raises numpy's IndexError for it
    if why != K.OK:
        return None
    out = np.empty(int(starts[n]), dtype=np.uint8)
    K.rows_write(packed.kind, packed.arg, packed.dec, packed.scale, packed.thr, packed.fcols,
                 packed.icols, packed.ccols, packed.blob, packed.tstart, packed.tlen, packed.tab0,
                 packed.ntab, starts, out)
    return out.tobytes()


def warm_up() -> None:
    """Load (or compile, once after an install) the :func:`fixed_rows` kernels: every column type
    they take, on a two-row table (about 8 s of one core when numba's cache is cold, a few
    milliseconds from the cache)."""
    x = np.array([-1.5, 0.25])
    fixed_rows([(x, 3), ",", (x * 4.0, None), ",", (np.array([-2, 7]), None),
                (np.array([0, 1]), [",a\n", "\n"])], 2)


class _Packed(NamedTuple):
    """The fields of a :func:`fixed_rows` table as the kernels take them (one row per field)."""

    kind: np.ndarray  # (F,) int64, the kernels' LIT, FIX, FLT_INT, INT, CODE or NONE
    arg: np.ndarray  # (F,) int64: text entry (LIT) or row of fcols / icols / ccols
    dec: np.ndarray  # (F,) int64 decimals of FIX fields
    scale: np.ndarray  # (F,) float64: 10.0**dec, as Python computes it
    thr: np.ndarray  # (F,) uint64: 10**(dec + 1), the kernels' first two-digit threshold
    fcols: np.ndarray  # (Nf, n) float64 columns
    icols: np.ndarray  # (Ni, n) int64 columns
    ccols: np.ndarray  # (Nc, n) int64 codes
    blob: np.ndarray  # every text's UTF-8 bytes, one after the other
    tstart: np.ndarray  # (T,) int64 start of each text entry in blob
    tlen: np.ndarray  # (T,) int64 bytes of each text entry
    tab0: np.ndarray  # (F,) int64: first text entry of a CODE field's table
    ntab: np.ndarray  # (F,) int64: entries of a CODE field's table


def _pack(fields: list[Field], n: int) -> _Packed | None:
    """The kernels' view of ``fields``; None where only :func:`_fixed_rows_reference` knows the
    answer. Raises where that would raise (the caller then lets it)."""
    n = operator.index(n)
    if n <= 0 or not fields:
        return None
    # per field: kind, arg, decimals, scale, threshold, table start, table size
    meta: list[tuple[int, int, int, float, int, int, int]] = []
    texts: list[bytes] = []
    fc: list[np.ndarray] = []
    ic: list[np.ndarray] = []
    cc: list[np.ndarray] = []
    for f in fields:
        if isinstance(f, str):
            raw = f.encode("utf-8")
            if b"\0" in raw:
                raise ValueError("fixed_rows texts must not contain NUL")
            meta.append((K.LIT, len(texts), 0, 1.0, 10, 0, 0))
            texts.append(raw)
        elif isinstance(f[1], list):
            codes, strs = f
            enc = [s.encode("utf-8") for s in strs]
            if any(b"\0" in e for e in enc):
                raise ValueError("fixed_rows texts must not contain NUL")
            c = np.asarray(codes, np.int64)
            if c.ndim != 1 or len(c) != n:
                return None
            meta.append((K.CODE, len(cc), 0, 1.0, 10, len(texts), max(1, len(enc))))
            texts += enc or [b""]  # no texts: numpy's one-row table of nothing
            cc.append(c)
        else:
            values = np.asarray(f[0]).reshape(-1)
            d = 0 if f[1] is None else int(f[1])
            if len(values) != n:
                return None
            if values.dtype.kind in "iub":
                if f[1] is not None:
                    meta.append((K.NONE, 0, 0, 1.0, 10, 0, 0))
                elif values.dtype == np.uint64 and int(values.max()) > K.MAX_INT:
                    meta.append((K.NONE, 0, 0, 1.0, 10, 0, 0))  # beyond int64: % writes it
                else:
                    meta.append((K.INT, len(ic), 0, 1.0, 10, 0, 0))
                    ic.append(values)
            elif values.dtype.kind == "f":
                if not 0 <= d <= K.MAX_DECIMALS:
                    return None
                kind = K.FLT_INT if f[1] is None else K.FIX
                meta.append((kind, len(fc), d, 10.0**d, K.threshold(d), 0, 0))
                fc.append(values)
            else:
                return None
    cols = []
    for group, dtype in ((fc, np.float64), (ic, np.int64), (cc, np.int64)):
        m = np.empty((len(group), n), dtype)
        for k, v in enumerate(group):
            m[k] = v
        cols.append(m)
    kind, arg, dec, _, _, tab0, ntab = (np.array(c, dtype=np.int64) for c in zip(*meta, strict=True))
    scale = np.array([m[3] for m in meta], dtype=np.float64)
    thr = np.array([m[4] for m in meta], dtype=np.uint64)
    tlen = np.array([len(t) for t in texts], dtype=np.int64)
    tstart = np.zeros(len(texts), np.int64)
    np.cumsum(tlen[:-1], out=tstart[1:])
    blob = np.frombuffer(b"".join(texts), dtype=np.uint8)
    return _Packed(kind, arg, dec, scale, thr, *cols, blob, tstart, tlen, tab0, ntab)


def _fixed_rows_reference(fields: list[Field], n: int) -> bytes | None:
    """:func:`fixed_rows` by numpy alone (its first implementation): the kernels' reference in the
    tests and the benchmark, and what :func:`fixed_rows` falls back to for inputs outside the
    kernels' domain (which it then answers, or raises for, exactly as before)."""
    parts = []
    for f in fields:
        if isinstance(f, str):
            parts.append(np.broadcast_to(_text_bytes(f), (n, len(f.encode("utf-8")))))
        elif isinstance(f[1], list):
            codes, texts = f
            enc = [_text_bytes(s) for s in texts]
            table = np.zeros((max(1, len(enc)), max([len(e) for e in enc] + [1])), np.uint8)
            for i, e in enumerate(enc):
                table[i, : len(e)] = e
            parts.append(table[np.asarray(codes, np.int64)])
        else:
            b = _number_bytes(np.asarray(f[0]).reshape(-1), f[1])
            if b is None:
                return None
            parts.append(b)
    if n == 0:
        return b""
    m = np.concatenate(parts, axis=1)
    return m[m != 0].tobytes()
