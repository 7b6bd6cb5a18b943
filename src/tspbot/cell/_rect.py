"""Largest all-true rectangles in a boolean grid (compiled kernel + numpy reference).

Both return, for every rectangle height ``h`` (in cells), the widest all-true rectangle of height at
least ``h`` and where it is, from which the absolute largest and any fixed-aspect largest follow.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["widest_by_height", "widest_by_height_ref"]


@numba.njit(cache=True, nogil=True)
def _widest_by_height_nb(mask):
    rows, cols = mask.shape
    best_w = np.zeros(rows + 1, np.int64)
    best_top = np.zeros(rows + 1, np.int64)
    best_left = np.zeros(rows + 1, np.int64)
    hist = np.zeros(cols + 1, np.int64)  # hist[cols] = 0 is the sentinel that empties the stack
    stack = np.empty(cols + 1, np.int64)
    for i in range(rows):
        for j in range(cols):
            hist[j] = hist[j] + 1 if mask[i, j] else 0
        top = 0
        for j in range(cols + 1):
            hj = hist[j]
            while top > 0 and hist[stack[top - 1]] >= hj:
                k = stack[top - 1]
                top -= 1
                h = hist[k]
                left = stack[top - 1] + 1 if top > 0 else 0
                w = j - left
                # Each pop is a maximal rectangle of height h spanning columns left..j-1.
                if h > 0 and w > best_w[h]:
                    best_w[h] = w
                    best_top[h] = i - h + 1
                    best_left[h] = left
            stack[top] = j
            top += 1
    # Widest rectangle of height >= h: suffix maximum over heights.
    for h in range(rows - 1, 0, -1):
        if best_w[h + 1] > best_w[h]:
            best_w[h] = best_w[h + 1]
            best_top[h] = best_top[h + 1]
            best_left[h] = best_left[h + 1]
    return best_w, best_top, best_left


def widest_by_height(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Widest all-true rectangle of height at least ``h``, for each ``h``.

    Row-histogram stack method, O(rows × cols).

    Parameters
    ----------
    mask : ndarray of bool, shape (rows, cols)

    Returns
    -------
    width, top, left : ndarray of int64, shape (rows + 1,)
        ``width[h]`` cells wide (0 when none), its top row and left column; a rectangle of height
        ``h`` starting at (``top[h]``, ``left[h]``) and ``width[h]`` wide is all true. Index 0 unused.
    """
    m = np.ascontiguousarray(mask, dtype=np.bool_)
    if m.ndim != 2:
        raise ValueError("mask must be 2-D")
    return _widest_by_height_nb(m)


def widest_by_height_ref(mask: np.ndarray) -> np.ndarray:
    """Plain numpy reference for the widths of :func:`widest_by_height` (O(rows² × cols))."""
    m = np.asarray(mask, dtype=bool)
    rows, cols = m.shape
    hist = np.zeros((rows, cols), np.int64)
    run = np.zeros(cols, np.int64)
    for i in range(rows):
        run = np.where(m[i], run + 1, 0)
        hist[i] = run
    out = np.zeros(rows + 1, np.int64)
    for h in range(1, rows + 1):
        ok = hist >= h
        # Longest run of True per row: positions of False as breakpoints.
        padded = np.zeros((rows, cols + 2), bool)
        padded[:, 1:-1] = ok
        d = np.diff(padded.astype(np.int8), axis=1)
        best = 0
        for r in range(rows):
            starts = np.flatnonzero(d[r] == 1)
            ends = np.flatnonzero(d[r] == -1)
            if len(starts):
                best = max(best, int((ends - starts).max()))
        out[h] = best
    return out
