"""Compact, fast number formatting: SVG path data, G-code, and the tables of the robot streams
(trajectory CSV, goals JSON) written digit for digit as ``%`` would, by numpy."""

from __future__ import annotations

import re

import numpy as np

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

# Largest |value| * 10**decimals written: the double nearest to K / 10**d then lies well within
# half a unit of the last decimal of K, so ``%.{d}f`` prints exactly the digits of K.
_MAX_SCALED = float(2**50)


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
    digit, about ten times faster: the numbers must already be rounded to their decimals (as every
    exported stream is), else None is returned and the caller formats with ``%`` itself.
    """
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
