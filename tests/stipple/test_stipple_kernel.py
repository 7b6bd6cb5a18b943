"""The compiled raster kernel against the cKDTree/bincount reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tspbot.stipple import _raster
from tspbot.stipple import _reference as ref
from tspbot.stipple._core import _MomentPass


def _moments(d: np.ndarray, sites: np.ndarray, sub: int, threads: int = 1):
    mp = _MomentPass(d, sub, threads)
    try:
        return mp(sites)
    finally:
        mp.close()


@pytest.mark.parametrize("sub", [1, 2, 3])
def test_moments_match_reference(sub: int) -> None:
    rng = np.random.default_rng(sub)
    d = rng.random((41, 67))
    d[d < 0.3] = 0.0  # white pixels carry no mass and are skipped
    sites = rng.random((80, 2)) * [67, 41]
    sorted_sites, acc = _moments(d, sites, sub)
    # the pass sorts sites by bucket but keeps the same set
    assert sorted(map(tuple, sorted_sites)) == sorted(map(tuple, sites))
    expect = ref.moments(d, sorted_sites, sub)
    np.testing.assert_allclose(acc[:, 0], expect[:, 0], rtol=1e-12, atol=1e-12)
    mass = acc[:, 0]
    has = mass > 0
    cen = sorted_sites[has] + acc[has, 1:3] / mass[has, None]
    cen_ref = sorted_sites[has] + expect[has, 1:3] / expect[has, 0:1]
    np.testing.assert_allclose(cen, cen_ref, atol=1e-9)
    np.testing.assert_allclose(acc[:, 3:], expect[:, 3:], rtol=1e-9, atol=1e-9)
    assert np.isclose(mass.sum(), d.sum())


@settings(max_examples=25, deadline=None)
@given(
    h=st.integers(1, 30),
    w=st.integers(1, 30),
    n=st.integers(1, 40),
    sub=st.integers(1, 2),
    seed=st.integers(0, 2**31),
    clustered=st.booleans(),
)
def test_moments_match_reference_property(
    h: int, w: int, n: int, sub: int, seed: int, clustered: bool
) -> None:
    rng = np.random.default_rng(seed)
    d = rng.random((h, w)) * (rng.random((h, w)) < 0.7)
    if clustered:  # all sites in one corner: long ring searches from the far side
        sites = rng.random((n, 2)) * [max(w / 5, 0.1), max(h / 5, 0.1)]
    else:
        sites = rng.random((n, 2)) * [w, h]
    s, acc = _moments(d, sites, sub, threads=2)
    expect = ref.moments(d, s, sub)
    np.testing.assert_allclose(acc, expect, rtol=1e-9, atol=1e-9)


def test_threads_do_not_change_moments() -> None:
    rng = np.random.default_rng(7)
    d = rng.random((300, 90))
    sites = rng.random((500, 2)) * [90, 300]
    s1, a1 = _moments(d, sites, 2, threads=1)
    s2, a2 = _moments(d, sites, 2, threads=2)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(a1, a2)


def test_lbg_update_matches_reference_rule() -> None:
    rng = np.random.default_rng(11)
    d = rng.random((60, 60))
    sites = rng.random((90, 2)) * 60
    s, acc = _moments(d, sites, 1)
    target = d.sum() / 90
    new, ns, nr = _raster.lbg_update(s, acc, target, 0.3, 1, 60.0, 60.0)
    new_ref, ns_ref, nr_ref = ref._split_remove(s, acc, target, 0.3, 1, 60, 60)
    assert (ns, nr) == (ns_ref, nr_ref)
    # the case exercises both branches
    assert ns > 0
    assert nr > 0
    assert new.shape[0] == 90 - nr + ns
    # same multiset of points (split pairs may come out in either order)

    def key(p: np.ndarray) -> np.ndarray:
        return np.lexsort((p[:, 1].round(9), p[:, 0].round(9)))

    np.testing.assert_allclose(new[key(new)], new_ref[key(new_ref)], atol=1e-9)
    assert np.all((new >= 0) & (new <= 60))


def test_lloyd_update_moves_to_centroids() -> None:
    rng = np.random.default_rng(5)
    d = rng.random((40, 40))
    sites = rng.random((30, 2)) * 40
    s, acc = _moments(d, sites, 1)
    new, shift = _raster.lloyd_update(s, acc)
    expect = s + acc[:, 1:3] / acc[:, 0:1]
    np.testing.assert_allclose(new, expect, atol=1e-12)
    assert np.isclose(shift, np.sqrt(np.mean(np.sum((expect - s) ** 2, axis=1))))
