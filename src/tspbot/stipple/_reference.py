"""Plain numpy/scipy versions of the raster kernels: the test oracle and the benchmark baseline.

Same conventions as :mod:`tspbot.stipple._raster`, but every sub-sample is materialised and assigned
with ``scipy.spatial.cKDTree``; moments come from ``numpy.bincount``. Clear rather than fast.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def samples(darkness: np.ndarray, sub: int) -> tuple[np.ndarray, np.ndarray]:
    """Sub-sample positions (M, 2) in pixels and their masses (M,) for the pixels with darkness >
    0."""
    d = np.asarray(darkness, dtype=np.float64)
    i, j = np.nonzero(d > 0)
    off = (np.arange(sub) + 0.5) / sub
    oy, ox = np.meshgrid(off, off, indexing="ij")
    x = (j[:, None] + ox.ravel()[None, :]).ravel()
    y = (i[:, None] + oy.ravel()[None, :]).ravel()
    m = np.repeat(d[i, j] / (sub * sub), sub * sub)
    return np.column_stack((x, y)), m


def moments(darkness: np.ndarray, sites: np.ndarray, sub: int = 1) -> np.ndarray:
    """Moments (n, 6) of every site's raster cell, columns as in :mod:`tspbot.stipple._raster`."""
    q, m = samples(darkness, sub)
    n = sites.shape[0]
    _, owner = cKDTree(sites).query(q)
    dx = q[:, 0] - sites[owner, 0]
    dy = q[:, 1] - sites[owner, 1]
    cols = (m, m * dx, m * dy, m * dx * dx, m * dx * dy, m * dy * dy)
    return np.column_stack([np.bincount(owner, weights=c, minlength=n) for c in cols])


def lbg(
    darkness: np.ndarray,
    start: np.ndarray,
    n_points: int,
    *,
    sub: int = 1,
    max_iterations: int = 60,
    hysteresis: float = 0.3,
    hysteresis_step: float = 0.02,
    tol: float = 1e-3,
    target_bias: float = 1.0,
) -> tuple[np.ndarray, int]:
    """Weighted LBG with cKDTree assignment and the same split/remove rule; returns ``(points,
    iterations)``.

    The target cell mass is ``target_bias * total mass / n_points``.
    """
    d = np.asarray(darkness, dtype=np.float64)
    q, m = samples(d, sub)
    target = target_bias * m.sum() / n_points
    pts = np.asarray(start, dtype=np.float64)
    h = hysteresis
    it = 0
    while it < max_iterations and pts.shape[0] > 0:
        _, owner = cKDTree(pts).query(q)
        n = pts.shape[0]
        dx = q[:, 0] - pts[owner, 0]
        dy = q[:, 1] - pts[owner, 1]
        cols = (m, m * dx, m * dy, m * dx * dx, m * dx * dy, m * dy * dy)
        acc = np.column_stack([np.bincount(owner, weights=c, minlength=n) for c in cols])
        pts, ns, nr = _split_remove(pts, acc, target, h, sub, d.shape[1], d.shape[0])
        it += 1
        h += hysteresis_step
        if ns + nr <= tol * n_points:
            break
    return pts, it


def _split_remove(pts, acc, target, h, sub, width, height):  # type: ignore[no-untyped-def]
    m = acc[:, 0]
    lo = (1 - h / 2) * target
    hi = (1 + h / 2) * target
    keep = m >= lo
    split = m > hi
    with np.errstate(invalid="ignore", divide="ignore"):
        mx = acc[:, 1] / m
        my = acc[:, 2] / m
        cov = np.empty((len(m), 2, 2))
        cov[:, 0, 0] = acc[:, 3] / m - mx * mx
        cov[:, 0, 1] = cov[:, 1, 0] = acc[:, 4] / m - mx * my
        cov[:, 1, 1] = acc[:, 5] / m - my * my
    c = pts + np.column_stack((mx, my))
    moved = c[keep & ~split]
    s_idx = np.nonzero(split)[0]
    if s_idx.size:
        lam, vec = np.linalg.eigh(cov[s_idx])
        e = vec[:, :, 1]
        off = 0.8488263631567751 * np.sqrt(np.maximum(lam[:, 1], 1.0 / (12.0 * sub * sub)))
        a = c[s_idx] + off[:, None] * e
        b = c[s_idx] - off[:, None] * e
        new = np.concatenate([moved, a, b])
    else:
        new = moved
    new[:, 0] = np.clip(new[:, 0], 0, width)
    new[:, 1] = np.clip(new[:, 1], 0, height)
    return new, int(split.sum()), int((~keep).sum())
