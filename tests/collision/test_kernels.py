"""Compiled capsule and box distance kernels against numpy references and python-fcl."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from tspbot.collision._kernels import (
    boxes_min,
    boxes_min_ref,
    pairs_min,
    pairs_min_noprune,
    pairs_min_ref,
    segment_box,
    segment_box_ref,
    segment_segment,
    segment_segment_ref,
    sets_min,
    sets_min_ref,
)

# -------------------------------------------------------------------------------- helpers


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _segment_cases(seed: int) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Random segment pairs, with the awkward configurations mixed in, labelled by kind."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(150):
        p0, p1, q0, q1 = rng.normal(scale=0.5, size=(4, 3)) + rng.uniform(-1, 1, 3)
        out.append(("random", p0, p1, q0, q1))
    for _ in range(20):
        a, b, c = rng.normal(size=(3, 3))
        out.append(("point-point", a, a.copy(), b, b.copy()))
        out.append(("point-segment", a, a.copy(), b, c))
        out.append(("segment-point", b, c, a, a.copy()))
    for _ in range(20):
        o, u = rng.normal(size=3), _unit(rng)
        n = np.cross(u, _unit(rng))
        n /= np.linalg.norm(n)
        off = rng.uniform(0.0, 0.3) * n
        (l0, l1), (m0, m1) = np.sort(rng.uniform(-1, 1, (2, 2)), axis=1)
        out.append(("parallel", o + l0 * u, o + l1 * u, o + off + m0 * u, o + off + m1 * u))
        out.append(("antiparallel", o + l0 * u, o + l1 * u, o + off + m1 * u, o + off + m0 * u))
        out.append(("collinear-overlap", o - u, o + 0.5 * u, o + 0.2 * u, o + 1.5 * u))
        out.append(("collinear-disjoint", o - u, o, o + 0.3 * u, o + 1.5 * u))
        out.append(("collinear-inside", o - u, o + u, o + 0.2 * u, o - 0.3 * u))
    for _ in range(20):
        x, u, v = rng.normal(size=3), _unit(rng), _unit(rng)
        s, t = rng.uniform(0.05, 0.95, 2)
        la, lb = rng.uniform(0.1, 1.0, 2)
        out.append(("crossing", x - s * la * u, x + (1 - s) * la * u, x - t * lb * v,
                    x + (1 - t) * lb * v))
        # an endpoint of one segment on the other
        out.append(("touching", x - s * la * u, x + (1 - s) * la * u, x, x + lb * v))
        out.append(("endpoint-endpoint", x - la * u, x, x, x + lb * v))
    for eps in (1e-3, 1e-5, 1e-7, 1e-10, 1e-13):
        for _ in range(6):
            o, u = rng.normal(size=3), _unit(rng)
            w = _unit(rng)
            u2 = u + eps * (w - (w @ u) * u)
            u2 /= np.linalg.norm(u2)
            off = rng.uniform(0.0, 0.1) * _unit(rng)
            a, b, c, d = rng.uniform(-1, 1, 4)
            out.append((f"near-parallel {eps:g}", o + a * u, o + b * u, o + off + c * u2,
                        o + off + d * u2))
    for _ in range(10):
        a, u, v = rng.normal(size=3), _unit(rng), _unit(rng)
        out.append(("tiny", a, a + 1e-13 * u, a + 0.1 * v, a + 0.5 * v))
    return out


def _arm(rng: np.random.Generator, T: int, L: int, base: np.ndarray, *,
         reach: float = 0.9) -> np.ndarray:
    """A chain of L capsule cores wandering smoothly over T samples: (T, L, 2, 3) m."""
    lengths = rng.uniform(0.5, 1.5, L)
    lengths *= reach / lengths.sum()
    tt = np.linspace(0.0, 1.0, T)[:, None]
    f = rng.uniform(0.5, 3.0, (2, L))
    ph = rng.uniform(0, 2 * np.pi, (2, L))
    theta = 0.5 * np.pi + 1.2 * np.sin(2 * np.pi * f[0] * tt + ph[0])
    phi = 1.5 * np.sin(2 * np.pi * f[1] * tt + ph[1])
    dirs = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    ends = base + np.cumsum(dirs * lengths[:, None], axis=1)
    starts = np.concatenate([np.broadcast_to(base, (T, 1, 3)), ends[:, :-1]], axis=1)
    return np.ascontiguousarray(np.stack([starts, ends], axis=2))


def _all_pairs(la: int, lb: int) -> np.ndarray:
    return np.array([(a, b) for a in range(la) for b in range(lb)], np.int64).reshape(-1, 2)


def _boxes(rng: np.random.Generator, m: int):
    C = rng.uniform(-0.8, 0.8, (m, 3))
    R = np.stack([_rotation(rng) for _ in range(m)])
    H = rng.uniform(0.02, 0.3, (m, 3))
    return C, R, H


# -------------------------------------------------------------------------------- segments


@pytest.mark.parametrize("seed", [0, 1])
def test_segment_segment_matches_reference(seed):
    for kind, p0, p1, q0, q1 in _segment_cases(seed):
        d, s, t = segment_segment(p0, p1, q0, q1)
        dr, _, _ = segment_segment_ref(p0, p1, q0, q1)
        assert abs(d - dr) <= 1e-9, (kind, d, dr)
        assert 0.0 <= s <= 1.0, kind
        assert 0.0 <= t <= 1.0, kind
        # the parameters name the closest points
        gap = np.linalg.norm(p0 + s * (p1 - p0) - q0 - t * (q1 - q0))
        assert abs(gap - d) <= 1e-12, kind
        # symmetric in the two segments and in their directions
        assert abs(segment_segment(q0, q1, p0, p1)[0] - d) <= 1e-9, kind
        assert abs(segment_segment(p1, p0, q1, q0)[0] - d) <= 1e-9, kind
        if kind in ("crossing", "touching", "endpoint-endpoint", "collinear-overlap",
                    "collinear-inside"):
            assert d <= 1e-9, (kind, d)


def _segment_segment_exact(p0, p1, q0, q1) -> float:
    """Ground truth in rational arithmetic: the best stationary point of the square (KKT)."""
    p0, p1, q0, q1 = ([Fraction(float(x)) for x in v] for v in (p0, p1, q0, q1))
    u = [y - x for x, y in zip(p0, p1, strict=True)]
    v = [y - x for x, y in zip(q0, q1, strict=True)]
    w = [x - y for x, y in zip(p0, q0, strict=True)]

    def dot(x, y):
        return sum(i * j for i, j in zip(x, y, strict=True))

    def clamp(x):
        return min(Fraction(1), max(Fraction(0), x))

    a, b, c, e, f = dot(u, u), dot(u, v), dot(u, w), dot(v, v), dot(v, w)
    cands = [(Fraction(0), clamp(f / e) if e else Fraction(0)),
             (Fraction(1), clamp((f + b) / e) if e else Fraction(0)),
             (clamp(-c / a) if a else Fraction(0), Fraction(0)),
             (clamp((b - c) / a) if a else Fraction(0), Fraction(1))]
    den = a * e - b * b
    if den:
        s, t = (b * f - c * e) / den, (a * f - b * c) / den
        if 0 <= s <= 1 and 0 <= t <= 1:
            cands.append((s, t))
    d2 = min(dot(*[[wi + s * ui - t * vi for wi, ui, vi in zip(w, u, v, strict=True)]] * 2) for s, t in cands)
    return float(d2) ** 0.5


def test_segment_segment_exact_when_nearly_parallel_far_from_the_origin():
    """Nearly parallel segments with coordinates up to 100 m: within rounding of the exact value.

    The plain clamped closed form is off by up to ~1e-7 m here; the endpoint candidates fix it.
    """
    rng = np.random.default_rng(11)
    for _ in range(400):
        o = rng.normal(size=3) * 10 ** rng.uniform(-1, 2)
        u, w = _unit(rng), _unit(rng)
        u2 = u + 10 ** rng.uniform(-12, -2) * (w - (w @ u) * u)
        u2 /= np.linalg.norm(u2)
        off = rng.normal(size=3) * 10 ** rng.uniform(-6, 0)
        a, b, c, d = rng.uniform(-1, 1, 4) * 10 ** rng.uniform(-2, 1)
        p0, p1, q0, q1 = o + a * u, o + b * u, o + off + c * u2, o + off + d * u2
        exact = _segment_segment_exact(p0, p1, q0, q1)
        scale = max(1.0, np.abs([p0, p1, q0, q1]).max())
        assert abs(segment_segment(p0, p1, q0, q1)[0] - exact) <= 1e-12 * scale


def test_segment_segment_never_above_a_dense_sampling():
    """The reference itself checked: no sampled point pair is nearer than the computed minimum."""
    rng = np.random.default_rng(7)
    g = np.linspace(0.0, 1.0, 201)
    for _ in range(30):
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        P = p0 + g[:, None] * (p1 - p0)
        Q = q0 + g[:, None] * (q1 - q0)
        dense = np.sqrt(((P[:, None] - Q[None]) ** 2).sum(-1)).min()
        d = segment_segment(p0, p1, q0, q1)[0]
        assert d <= dense + 1e-12
        assert dense - d < 0.02  # the grid is within a step of the minimum


def test_segment_segment_known_values():
    z = np.zeros(3)
    ex, ey, ez = np.eye(3)
    assert segment_segment(z, ex, ey, ey + ex)[0] == pytest.approx(1.0, abs=1e-15)  # parallel
    assert segment_segment(z, ex, 2 * ex, 3 * ex)[0] == pytest.approx(1.0, abs=1e-15)  # collinear
    assert segment_segment(z, 2 * ex, ex - ey, ex + ey)[0] == pytest.approx(0.0, abs=1e-15)
    assert segment_segment(z, ex, 0.5 * ex + ez, 0.5 * ex + ez + ey)[0] == pytest.approx(1.0)
    d, s, t = segment_segment(z, z, ey, ey)
    assert (d, s, t) == (1.0, 0.0, 0.0)
    d, s, t = segment_segment(-ex, ex, ey + ez - ex, ey + ez + ex)  # parallel, overlapping
    assert d == pytest.approx(np.sqrt(2.0), abs=1e-15)


# -------------------------------------------------------------------------------- boxes


def _box_cases(seed: int):
    """(kind, p0, p1, c, R, h, expected or None) for random and constructed segment-box cases."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(80):
        c, R, h = rng.normal(size=3), _rotation(rng), rng.uniform(0.05, 0.5, 3)
        p0, p1 = c + rng.normal(scale=0.8, size=(2, 3))
        out.append(("random", p0, p1, c, R, h, None))
    for _ in range(15):
        c, R, h = rng.normal(size=3), _rotation(rng), rng.uniform(0.05, 0.5, 3)
        a, b = rng.uniform(-0.99, 0.99, (2, 3)) * h
        out.append(("inside", c + R @ a, c + R @ b, c, R, h, 0.0))
        far = rng.uniform(1.5, 3.0, 3) * h * rng.choice([-1, 1], 3)
        out.append(("crossing", c + R @ (-far), c + R @ far, c, R, h, 0.0))
        out.append(("one end inside", c + R @ a, c + R @ far, c, R, h, 0.0))
        # parallel to a face, above it by g, over the face
        k = rng.integers(3)
        i, j = (k + 1) % 3, (k + 2) % 3
        g = rng.uniform(0.001, 0.2)
        u0, u1 = np.zeros(3), np.zeros(3)
        u0[k] = u1[k] = h[k] + g
        u0[i], u1[i] = rng.uniform(-0.9, 0.9, 2) * h[i]
        u0[j], u1[j] = rng.uniform(-0.9, 0.9, 2) * h[j]
        out.append(("parallel over a face", c + R @ u0, c + R @ u1, c, R, h, g))
        # parallel to a face and sticking out past its edges on both sides
        u0[i], u1[i] = -2.0 * h[i], 2.0 * h[i]
        out.append(("parallel across a face", c + R @ u0, c + R @ u1, c, R, h, g))
        # along an edge direction, offset diagonally from that edge
        e = np.zeros(3)
        e[i], e[j] = h[i] + g, h[j] + g
        e2 = e.copy()
        e[k], e2[k] = -0.5 * h[k], 0.5 * h[k]
        out.append(("beside an edge", c + R @ e, c + R @ e2, c, R, h, np.sqrt(2) * g))
        # skew past an edge: crosses the edge's line direction at distance g
        n = np.zeros(3)
        n[i], n[j] = 1.0, 1.0
        n /= np.linalg.norm(n)
        mid = np.zeros(3)
        mid[i], mid[j] = h[i], h[j]
        mid = mid + g * n
        tdir = np.zeros(3)
        tdir[i], tdir[j] = 1.0, -1.0
        tdir = tdir / np.linalg.norm(tdir) + rng.uniform(-0.5, 0.5) * np.eye(3)[k]
        out.append(("skew past an edge", c + R @ (mid - 0.3 * tdir), c + R @ (mid + 0.3 * tdir),
                    c, R, h, g))
        # past a corner, and pointing at it
        s = rng.choice([-1.0, 1.0], 3)
        corner = s * h
        out.append(("near a corner", c + R @ (corner + s * g), c + R @ (corner + s * (g + 0.5)),
                    c, R, h, np.sqrt(3) * g))
        w = np.cross(s, _unit(rng))
        w /= np.linalg.norm(w)
        q = corner + g * s / np.sqrt(3)
        out.append(("tangent at a corner", c + R @ (q - 0.4 * w), c + R @ (q + 0.4 * w), c, R, h,
                    None))
        # an endpoint exactly on a face
        u0 = rng.uniform(-0.9, 0.9, 3) * h
        u0[k] = h[k]
        u1 = u0.copy()
        u1[k] += 0.3
        out.append(("touching a face", c + R @ u0, c + R @ u1, c, R, h, None))
    # a flat box (zero thickness) and a point segment
    c, R = rng.normal(size=3), _rotation(rng)
    h = np.array([0.2, 0.3, 0.0])
    out.append(("flat box", c + R @ [0.1, 0.1, 0.05], c + R @ [0.5, 0.0, 0.05], c, R, h, 0.05))
    p = c + R @ [0.5, 0.5, 0.5]
    out.append(("point", p, p.copy(), c, R, np.array([0.2, 0.3, 0.1]), None))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_segment_box_matches_reference(seed):
    for kind, p0, p1, c, R, h, expected in _box_cases(seed):
        d = segment_box(p0, p1, c, R, h)
        dr = segment_box_ref(p0, p1, c, R, h)
        assert abs(d - dr) <= 1e-9, (kind, d, dr)
        assert abs(segment_box(p1, p0, c, R, h) - d) <= 1e-12, kind
        if expected is not None:
            assert abs(d - expected) <= 1e-9, (kind, d, expected)
        if kind == "touching a face":
            assert d <= 1e-12


def test_segment_box_never_above_a_dense_sampling():
    rng = np.random.default_rng(3)
    g = np.linspace(0.0, 1.0, 2001)[:, None]
    for _ in range(40):
        c, R, h = rng.normal(size=3), _rotation(rng), rng.uniform(0.05, 0.5, 3)
        p0, p1 = c + rng.normal(scale=0.8, size=(2, 3))
        local = (p0 + g * (p1 - p0) - c) @ R
        dense = np.linalg.norm(np.maximum(np.abs(local) - h, 0.0), axis=1).min()
        d = segment_box(p0, p1, c, R, h)
        assert d <= dense + 1e-12
        assert dense - d < 2e-3


# -------------------------------------------------------------------------------- timelines


def _two_arms(seed: int, T: int, la: int = 4, lb: int = 3, *, gap: float = 0.9,
              radius: tuple[float, float] = (0.02, 0.08), infl: float = 0.01):
    rng = np.random.default_rng(seed)
    A = _arm(rng, T, la, np.zeros(3))
    B = _arm(rng, T, lb, np.array([gap, 0.0, 0.0]))
    ra, rb = rng.uniform(*radius, la), rng.uniform(*radius, lb)
    ia, ib = rng.uniform(0.0, infl, (T, la)), rng.uniform(0.0, infl, (T, lb))
    return A, ra, ia, B, rb, ib


@pytest.mark.parametrize("gap, radius", [(0.9, (0.02, 0.08)), (0.5, (0.05, 0.2)),
                                         (0.3, (0.1, 0.3))])
def test_pairs_min_matches_reference(gap, radius):
    A, ra, ia, B, rb, ib = _two_arms(0, 60, gap=gap, radius=radius)
    pairs = _all_pairs(4, 3)
    d, k = pairs_min(A, ra, ia, B, rb, ib, pairs)
    dr, _ = pairs_min_ref(A, ra, ia, B, rb, ib, pairs)
    assert np.abs(d - dr).max() <= 1e-9
    if gap == 0.5:
        # penetrating and separated samples
        assert (d < 0).any()
        assert (d > 0).any()
    for t in range(len(d)):  # the reported pair attains the minimum
        a, b = pairs[k[t]]
        dd = segment_segment(A[t, a, 0], A[t, a, 1], B[t, b, 0], B[t, b, 1])[0]
        assert abs(dd - ra[a] - ia[t, a] - rb[b] - ib[t, b] - d[t]) <= 1e-12


def test_pairs_min_equals_the_unpruned_kernel_on_a_long_timeline():
    # more samples than one parallel work item, not a multiple of it
    A, ra, ia, B, rb, ib = _two_arms(1, 3001, 6, 5, gap=0.5, radius=(0.02, 0.12))
    pairs = _all_pairs(6, 5)[::2].copy()
    d, k = pairs_min(A, ra, ia, B, rb, ib, pairs)
    d0, _ = pairs_min_noprune(A, ra, ia, B, rb, ib, pairs)
    assert np.abs(d - d0).max() <= 1e-12
    assert (k >= 0).all()
    assert (k < len(pairs)).all()


def test_pairs_min_self_collision_with_the_same_array():
    A, ra, ia, _, _, _ = _two_arms(2, 80, 7, 1, radius=(0.05, 0.15))
    pairs = np.array([(a, b) for a in range(7) for b in range(a + 2, 7)], np.int64)
    d, _ = pairs_min(A, ra, ia, A, ra, ia, pairs)
    dr, _ = pairs_min_ref(A, ra, ia, A, ra, ia, pairs)
    assert np.abs(d - dr).max() <= 1e-9


def test_capsules_switched_off_by_a_negative_inflation():
    """An inflation of -1e9 m makes a capsule's distances huge: the others decide the minimum."""
    A, ra, ia, B, rb, ib = _two_arms(12, 40, 4, 3, gap=0.5, radius=(0.05, 0.2))
    ia[:, 1] = -1e9
    ib[::2, 0] = -1e9
    pairs = _all_pairs(4, 3)
    d, _ = pairs_min(A, ra, ia, B, rb, ib, pairs)
    dr, _ = pairs_min_ref(A, ra, ia, B, rb, ib, pairs)
    assert np.abs(d - dr).max() <= 1e-9
    assert d.max() < 10.0
    rng = np.random.default_rng(12)
    C, R, H = _boxes(rng, 3)
    d, _ = boxes_min(A, ra, ia, C, R, H, _all_pairs(4, 3))
    dr, _ = boxes_min_ref(A, ra, ia, C, R, H, _all_pairs(4, 3))
    assert np.abs(d - dr).max() <= 1e-9
    res = sets_min(A, ra, ia, B, rb, ib, pairs, -np.inf)
    assert abs(res[0] - _brute_sets(A, ra, ia, B, rb, ib, pairs)[0]) <= 1e-9
    assert pairs[res[3], 0] != 1
    # every capsule off: the minimum is the huge value itself, not a pruned-away +inf
    off = np.full_like(ia, -1e9)
    d, k = pairs_min(A, ra, off, B, rb, ib, pairs)
    assert np.all(d > 1e8)
    assert np.all(np.isfinite(d))
    assert np.all(k >= 0)


def test_pairs_min_edge_cases():
    A, ra, ia, B, rb, ib = _two_arms(3, 5)
    d, k = pairs_min(A, ra, ia, B, rb, ib, np.zeros((0, 2), np.int64))
    assert np.all(np.isinf(d))
    assert np.all(k == -1)
    d, k = pairs_min(A[:0], ra, ia[:0], B[:0], rb, ib[:0], _all_pairs(4, 3))
    assert d.shape == (0,)
    assert k.shape == (0,)
    # a pair listed twice: the first listing is reported, like the reference's
    pairs = np.array([[1, 2], [0, 0], [1, 2], [3, 1]], np.int64)
    d, k = pairs_min(A, ra, ia, B, rb, ib, pairs)
    dr, kr = pairs_min_ref(A, ra, ia, B, rb, ib, pairs)
    assert np.abs(d - dr).max() <= 1e-9
    assert np.all(k != 2)
    assert np.array_equal(k, kr)
    with pytest.raises(IndexError):
        pairs_min(A, ra, ia, B, rb, ib, np.array([[0, 3]], np.int64))
    with pytest.raises(ValueError, match="same number of samples"):
        pairs_min(A, ra, ia, B[:4], rb, ib[:4], _all_pairs(4, 3))


@pytest.mark.parametrize("radius", [(0.02, 0.06), (0.15, 0.3)])
def test_boxes_min_matches_reference(radius):
    rng = np.random.default_rng(4)
    T, la, m = 30, 4, 5
    A = _arm(rng, T, la, np.zeros(3))
    ra = rng.uniform(*radius, la)
    ia = rng.uniform(0.0, 0.01, (T, la))
    C, R, H = _boxes(rng, m)
    pairs = _all_pairs(la, m)
    d, k = boxes_min(A, ra, ia, C, R, H, pairs)
    dr, _ = boxes_min_ref(A, ra, ia, C, R, H, pairs)
    assert np.abs(d - dr).max() <= 1e-9
    for t in range(T):
        a, b = pairs[k[t]]
        dd = segment_box(A[t, a, 0], A[t, a, 1], C[b], R[b], H[b]) - ra[a] - ia[t, a]
        assert abs(dd - d[t]) <= 1e-12
    if radius[1] > 0.2:
        assert (d < 0).any()
    e, ke = boxes_min(A, ra, ia, C, R, H, np.zeros((0, 2), np.int64))
    assert np.all(np.isinf(e))
    assert np.all(ke == -1)


# -------------------------------------------------------------------------------- swept sets


def _brute_sets(A, ra, ia, B, rb, ib, pairs):
    """Exact minimum through the (reference-checked) timeline kernel, one A sample at a time."""
    best = (np.inf, -1, -1, -1)
    for i in range(len(A)):
        Ai = np.ascontiguousarray(np.repeat(A[i : i + 1], len(B), axis=0))
        iai = np.ascontiguousarray(np.repeat(ia[i : i + 1], len(B), axis=0))
        d, k = pairs_min_noprune(Ai, ra, iai, B, rb, ib, pairs)
        j = int(np.argmin(d))
        if d[j] < best[0]:
            best = (float(d[j]), i, j, int(k[j]))
    return best


def _check_attains(res, A, ra, ia, B, rb, ib, pairs):
    d, i, j, k = res
    a, b = pairs[k]
    dd = segment_segment(A[i, a, 0], A[i, a, 1], B[j, b, 0], B[j, b, 1])[0]
    assert abs(dd - ra[a] - ia[i, a] - rb[b] - ib[j, b] - d) <= 1e-12


def test_sets_min_matches_reference():
    rng = np.random.default_rng(5)
    A = _arm(rng, 37, 3, np.zeros(3))  # three chunks, the last one partial
    B = _arm(rng, 21, 2, np.array([0.8, 0.1, 0.0]))
    ra, rb = rng.uniform(0.02, 0.08, 3), rng.uniform(0.02, 0.08, 2)
    ia, ib = rng.uniform(0, 0.01, (37, 3)), rng.uniform(0, 0.01, (21, 2))
    pairs = _all_pairs(3, 2)
    ref = sets_min_ref(A, ra, ia, B, rb, ib, pairs)
    res = sets_min(A, ra, ia, B, rb, ib, pairs, -np.inf)
    assert abs(res[0] - ref[0]) <= 1e-9
    _check_attains(res, A, ra, ia, B, rb, ib, pairs)


@pytest.mark.parametrize("gap, radius", [(0.9, (0.02, 0.08)), (1.2, (0.01, 0.03)),
                                         (0.4, (0.1, 0.25))])
def test_sets_min_exact_and_early_stop(gap, radius):
    rng = np.random.default_rng(6)
    na, nb, la, lb = 403, 250, 6, 5
    A = _arm(rng, na, la, np.zeros(3))
    B = _arm(rng, nb, lb, np.array([gap, 0.0, 0.0]))
    ra, rb = rng.uniform(*radius, la), rng.uniform(*radius, lb)
    ia, ib = rng.uniform(0, 0.005, (na, la)), rng.uniform(0, 0.005, (nb, lb))
    pairs = _all_pairs(la, lb)
    true = _brute_sets(A, ra, ia, B, rb, ib, pairs)[0]
    res = sets_min(A, ra, ia, B, rb, ib, pairs, -np.inf)
    assert abs(res[0] - true) <= 1e-12
    _check_attains(res, A, ra, ia, B, rb, ib, pairs)
    # stop above the minimum: some distance below stop; at or below it: the exact minimum
    for stop in (true + 0.05, true + 1e-6, np.nextafter(true, np.inf)):
        res = sets_min(A, ra, ia, B, rb, ib, pairs, stop)
        assert true - 1e-12 <= res[0] < stop
        _check_attains(res, A, ra, ia, B, rb, ib, pairs)
    for stop in (true, true - 0.05):
        res = sets_min(A, ra, ia, B, rb, ib, pairs, stop)
        assert abs(res[0] - true) <= 1e-12


def test_sets_min_self_and_empty():
    rng = np.random.default_rng(8)
    A = _arm(rng, 50, 5, np.zeros(3))
    ra, ia = rng.uniform(0.02, 0.06, 5), np.zeros((50, 5))
    pairs = _all_pairs(5, 5)
    res = sets_min(A, ra, ia, A, ra, ia, pairs, -np.inf)
    true = _brute_sets(A, ra, ia, A, ra, ia, pairs)[0]
    assert abs(res[0] - true) <= 1e-12
    assert sets_min(A[:0], ra, ia[:0], A, ra, ia, pairs, -np.inf) == (np.inf, -1, -1, -1)
    assert sets_min(A, ra, ia, A[:0], ra, ia[:0], pairs, 0.0) == (np.inf, -1, -1, -1)
    empty = np.zeros((0, 2), np.int64)
    assert sets_min(A, ra, ia, A, ra, ia, empty, 0.0) == (np.inf, -1, -1, -1)


# -------------------------------------------------------------------------------- python-fcl


@pytest.fixture(scope="module")
def fcl():
    try:
        import fcl
    except ImportError as exc:
        pytest.skip(f"python-fcl not installed: {exc}")
    return fcl


def _capsule(fcl, p0, p1, r):
    """An fcl capsule over the core segment p0-p1: centred on its frame, axis along local z."""
    u = p1 - p0
    length = float(np.linalg.norm(u))
    z = u / length
    x = np.cross(np.eye(3)[0] if abs(z[0]) < 0.9 else np.eye(3)[1], z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return fcl.CollisionObject(fcl.Capsule(r, length), fcl.Transform(R, 0.5 * (p0 + p1)))


def _fcl_distance(fcl, o1, o2):
    return fcl.distance(o1, o2, fcl.DistanceRequest(), fcl.DistanceResult())


def test_capsule_capsule_against_fcl(fcl):
    rng = np.random.default_rng(9)
    n = 0
    for _ in range(300):
        p0, p1, q0, q1 = rng.normal(scale=0.5, size=(4, 3))
        r0, r1 = rng.uniform(0.01, 0.2, 2)
        ours = segment_segment(p0, p1, q0, q1)[0] - r0 - r1
        if ours < 1e-3:
            continue
        theirs = _fcl_distance(fcl, _capsule(fcl, p0, p1, r0), _capsule(fcl, q0, q1, r1))
        assert abs(ours - theirs) <= 1e-6, (ours, theirs)
        n += 1
    assert n > 100


def test_capsule_box_against_fcl(fcl):
    """fcl's capsule-box distance is iterative (GJK): an upper bound, usually within 1e-6.

    The exact check uses fcl's triangle-mesh distance instead: the segment as a degenerate
    triangle against the box's 12 triangles.
    """
    rng = np.random.default_rng(10)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    tris = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])

    def mesh(V, F):
        m = fcl.BVHModel()
        m.beginModel(len(V), len(F))
        m.addSubModel(V, F)
        m.endModel()
        return m

    gjk = []
    for _ in range(300):
        c, R, h = rng.normal(scale=0.3, size=3), _rotation(rng), rng.uniform(0.05, 0.5, 3)
        p0, p1 = c + rng.normal(scale=0.8, size=(2, 3))
        r = rng.uniform(0.01, 0.2)
        seg = segment_box(p0, p1, c, R, h)
        if seg - r < 1e-3:
            continue
        box = fcl.CollisionObject(fcl.Box(*(2.0 * h)), fcl.Transform(R, c))
        theirs = _fcl_distance(fcl, _capsule(fcl, p0, p1, r), box)
        assert seg - r <= theirs + 1e-9
        gjk.append(theirs - (seg - r))
        tri = fcl.CollisionObject(mesh(np.array([p0, p1, p1]), np.array([[0, 1, 2]])),
                                  fcl.Transform())
        boxm = fcl.CollisionObject(mesh(corners * h, tris), fcl.Transform(R, c))
        assert abs(seg - _fcl_distance(fcl, tri, boxm)) <= 1e-9
    gjk = np.array(gjk)
    assert len(gjk) > 100
    assert np.median(gjk) <= 1e-6
    assert np.mean(gjk <= 1e-6) >= 0.8
    assert gjk.max() <= 1e-3
