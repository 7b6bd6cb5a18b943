"""Compiled Bézier and box kernels against plain numpy references."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.path import bezier_curvature, max_curvature
from tspbot.path._bezier_kernels import seg_eval
from tspbot.path._geom import (
    control_boxes,
    cubic_chords,
    grow_group_boxes,
    points_to_cubic_groups,
    polyline_segments,
)


def _cubics(seed: int, m: int, spread: float) -> np.ndarray:
    """Random cubics, with degenerate ones mixed in: straights at thirds, points, coincident handles."""
    rng = np.random.default_rng(seed)
    bz = rng.normal(scale=spread, size=(m, 4, 2)) + rng.uniform(0, 10, size=(m, 1, 2))
    if m >= 3:
        a, b = bz[0, 0], bz[0, 3]
        bz[0] = [a, a + (b - a) / 3, a + 2 * (b - a) / 3, b]  # a straight: curvature 0
        bz[1] = bz[1, :1]  # a point
        bz[2, 1] = bz[2, 0]  # a zero first handle (stationary start)
    return np.ascontiguousarray(bz)


def _point(bz: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.asarray(t)[None, :, None]
    s = 1 - t
    b = bz[:, None]
    return s**3 * b[:, :, 0] + 3 * s * s * t * b[:, :, 1] + 3 * s * t * t * b[:, :, 2] + t**3 * b[:, :, 3]


def _dist_to_polyline(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    seg = polyline_segments(poly)
    a, d = seg[None, :, :2], seg[None, :, 2:] - seg[None, :, :2]
    t = np.clip(((pts[:, None] - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
    return np.hypot(*(pts[:, None] - a - t[..., None] * d).transpose(2, 0, 1)).min(axis=1)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), spread=st.floats(0.01, 5.0), samples=st.integers(1, 300))
def test_max_curvature_matches_the_numpy_closed_form(seed, spread, samples):
    bz = _cubics(seed, 12, spread)
    got = max_curvature(bz, samples=samples)
    ref = bezier_curvature(bz, np.arange(samples + 1) / samples).max(axis=1)
    fin = np.isfinite(ref)
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-7, atol=1e-12)
    assert np.all(np.isinf(got[~fin]))
    # the straight and the point
    assert got[0] < 1e-9
    assert got[1] == 0.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), spread=st.floats(0.05, 3.0), nsamp=st.integers(1, 40))
def test_seg_eval_matches_the_reference_and_stops_early(seed, spread, nsamp):
    bz = _cubics(seed, 6, spread)[3:]  # regular cubics
    ref_poly = np.random.default_rng(seed).uniform(0, 10, size=(3, 2))
    t = np.arange(nsamp + 1) / nsamp
    for b in bz:
        k_ref = bezier_curvature(b[None], t)[0]
        d_ref = _dist_to_polyline(_point(b[None], t)[0], ref_poly)
        km, dm = seg_eval(*b.ravel(), ref_poly, nsamp, np.inf, np.inf)
        assert abs(km - k_ref.max()) <= 1e-7 * k_ref.max()
        assert abs(dm - d_ref.max()) <= 1e-9
        # early stop: once over a limit, the returned figure is over it too
        lim = 0.5 * float(d_ref.max())
        _, dm2 = seg_eval(*b.ravel(), ref_poly, nsamp, np.inf, lim)
        assert dm2 > lim or d_ref.max() == 0


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 9), pad=st.floats(0.0, 1.0))
def test_boxes_and_chords_match_numpy(seed, n, pad):
    bz = _cubics(seed, 7, 1.5)
    box = control_boxes(bz, pad)
    np.testing.assert_array_equal(box[:, :2], bz.min(axis=1) - pad)
    np.testing.assert_array_equal(box[:, 2:], bz.max(axis=1) + pad)
    ch = cubic_chords(bz, n).reshape(len(bz), n, 4)
    pts = _point(bz, np.linspace(0, 1, n + 1))
    np.testing.assert_allclose(ch[:, :, :2], pts[:, :-1], atol=1e-12)
    np.testing.assert_allclose(ch[:, :, 2:], pts[:, 1:], atol=1e-12)
    np.testing.assert_array_equal(ch[:, 0, :2], bz[:, 0])  # exact joints
    np.testing.assert_array_equal(ch[:, -1, 2:], bz[:, 3])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), nsub=st.integers(1, 8))
def test_group_kernels_match_numpy(seed, nsub):
    rng = np.random.default_rng(seed)
    groups, per = 4, 5
    cnt = rng.integers(0, per + 1, size=groups)
    pieces = np.zeros((groups, per, 4, 2))
    for g in range(groups):
        pieces[g, : cnt[g]] = _cubics(seed + g, per, 1.0)[: cnt[g]]
    pts = rng.uniform(0, 10, size=(9, 2))
    group = rng.integers(0, groups, size=9)
    group = group[cnt[group] > 0]  # points of groups without pieces are covered below
    pts = np.ascontiguousarray(pts[: len(group)])
    got = points_to_cubic_groups(pts, group, pieces, cnt, nsub)
    t = np.linspace(0, 1, nsub + 1)
    for g in range(groups):
        mine = group == g
        if not mine.any():
            assert got[g] == 0.0
            continue
        chords = _point(pieces[g, : cnt[g]], t)  # (c, nsub + 1, 2): each cubic's chord polyline
        d = np.min([_dist_to_polyline(pts[mine], c) for c in chords], axis=0)
        assert abs(got[g] - d.max()) <= 1e-12
    empty = int(np.argmin(cnt))
    if cnt[empty] == 0:
        far = points_to_cubic_groups(np.zeros((1, 2)), np.array([empty]), pieces, cnt, nsub)
        assert far[empty] == np.inf
    boxes = np.tile([np.inf, np.inf, -np.inf, -np.inf], (groups, 1))
    grow_group_boxes(boxes, pieces, cnt)
    for g in range(groups):
        if cnt[g]:
            c = pieces[g, : cnt[g]].reshape(-1, 2)
            np.testing.assert_array_equal(boxes[g], np.concatenate([c.min(0), c.max(0)]))
        else:
            assert np.isinf(boxes[g]).all()
