"""Arc-length sampling of cubic Bézier chains (canvas mm)."""

from __future__ import annotations

import numpy as np

from tspbot.errors import InputError, ParameterError
from tspbot.path import _bezier

__all__ = ["sample_chain"]


def sample_chain(beziers: np.ndarray, step_mm: float) -> np.ndarray:
    """Points along a cubic Bézier chain, about ``step_mm`` apart in arc length.

    Each segment is divided into ``ceil(length / step_mm)`` equal arc-length pieces (lengths from a fine
    chord table), so consecutive samples are never more than ``step_mm`` apart; both ends of the chain
    and every joint are included.

    Parameters
    ----------
    beziers : ndarray, shape (M, 4, 2)
        Control points in mm; segment ``i`` ends where ``i + 1`` starts.
    step_mm : float
        Largest spacing between samples in mm (> 0).

    Returns
    -------
    ndarray, shape (K, 2)
        Samples in mm, K >= M + 1 (empty for M = 0).

    Raises
    ------
    ParameterError
        If ``step_mm`` is not a positive finite number.
    InputError
        If ``beziers`` is not a finite (M, 4, 2) array.
    """
    if not np.isfinite(step_mm) or step_mm <= 0:
        raise ParameterError(f"step_mm must be a positive distance in mm, got {step_mm!r}")
    try:
        b = np.ascontiguousarray(beziers, dtype=np.float64).reshape(-1, 4, 2)
    except (TypeError, ValueError):
        raise InputError("beziers must be an (M, 4, 2) array of control points in mm") from None
    if len(b) == 0:
        return np.zeros((0, 2))
    if not np.all(np.isfinite(b)):
        raise InputError("beziers contain NaN or infinite control points")
    return _bezier.sample_chain_kernel(b, float(step_mm))
