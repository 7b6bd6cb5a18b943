"""Curvature-bounded cubic Bézier spline through a simplified polyline: the fit (implementation of
:func:`tspbot.path.smooth`).

Outline (all lengths mm, curvature 1/mm, ``r = 1.02 / kappa``):

0. Ends of legs shorter than ``0.8 r`` are dropped where they lie within ``dmax / 2`` of their neighbours'
   chord (wiggles no pen path with that turning radius can follow).
1. Unit tangents at the vertices from centripetal Catmull-Rom (open ends: the neighbour's tangent mirrored
   about the end chord); every segment is a cubic Hermite piece ``[w0, w0 + a t0, w1 - b t1, w1]``. Handle
   lengths are free per side while the direction is shared, so the chain is G1 everywhere (C1 after
   reparametrisation).
2. Per segment the handle lengths are searched (compiled,
   :func:`tspbot.path._bezier_kernels.search_handles`) so that the curvature sampled along the whole
   segment (25 samples, target 0.99 kappa) stays below the bound and the segment stays within ``dmax`` of
   the tour edge it replaces. Longer handles lower the joint curvature (kappa = 2c / (3 d^2) at an end, d
   the handle length, c the next control point's distance from the tangent), but the search checks the
   whole segment, not only the joint.
3. Rounds: a vertex next to a segment for which no handles work is *rounded*: an inward circular fillet of
   radius r (two cubic arcs, curvature within 1 % of the circle's) when its footprint fits on the legs
   (legs are shared by their two ends in proportion to need) and its deviation is within ``dmax``;
   otherwise, for turns over 90 degrees, an outward loop of radius r through (or around, for near
   hairpins) the vertex, joined to the legs by searched S-bends; otherwise the widest fillet that fits
   (over the bound, ``corners_over_curvature``). Vertices of corners that still fail are pulled towards
   their neighbours' midpoint in small steps, within caps growing to ``dmax`` (never further).
4. Crossings that the polyline does not have are removed: the corners involved are rounded (fillets stay
   inside their corner triangle), loops replaced by fillets, handles shortened, moved vertices put back;
   as a last resort those corners become small fillets on the polyline itself.
5. The hard bound: every run of cubics still over ``kappa`` is replaced by a Dubins connection
   (:func:`tspbot.path._curvature_repair.enforce_curvature`, a separate algorithm with its own module).
6. The caller (:func:`tspbot.path.smooth`) reports the curvature of that last pass and measures the
   deviation both ways against ``dmax``.

Edges (``bounds``, a rectangle): every control point stays inside, so the cubic does (convex hull).
Handles are capped where they would leave; tangents at vertices on an edge run along it (open ends
whose tangent would leave take their chord); loops move in from the edges; fillets stay in their
corner's triangle anyway; a handle capped to nothing fails the fit (its cusp counts as unbounded
curvature); in step 5 cubics outside are replaced too and Dubins words that leave are unfit (a closed
chain is started away from the runs so they can grow across its start).
"""

from __future__ import annotations

import numpy as np

from tspbot.path import _bezier_kernels, _geom
from tspbot.path._curvature_repair import (
    BOUNDS_TOL,
    cell_for,
    enforce_curvature,
    outside_by,
    safe_start,
    sampled_curvature,
    sub_segments,
)

__all__ = ["smooth_polyline"]


_SEARCH_SAMPLES = 24


_LOOP_LEG = 1.3  # leg a loop needs beyond its circle, in r, for the S-bends (tuned on stipple tours)


_ARC_MARGIN = 1.02  # fillet radius over 1/kappa; a cubic arc's curvature stays within 1 % of the circle's


def _multipliers() -> np.ndarray:
    m = np.array([1.0, 0.75, 1.35, 0.55, 1.8, 0.4, 2.5, 0.27, 0.16])
    a, b = np.meshgrid(m, m, indexing="ij")
    pairs = np.column_stack([a.ravel(), b.ravel()])
    cost = np.abs(np.log(pairs)).sum(axis=1) + 1e-3 * np.abs(np.log(pairs[:, 0] / pairs[:, 1]))
    return np.ascontiguousarray(pairs[np.argsort(cost, kind="stable")])


_MULTS = _multipliers()


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.hypot(v[..., 0], v[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        u = v / n[..., None]
    return np.where(n[..., None] > 0, u, 0.0), n


def _perp(v: np.ndarray) -> np.ndarray:
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _handle_cap(w: np.ndarray, t: np.ndarray, bounds: np.ndarray | None) -> np.ndarray:
    """Longest handle (S,) along the unit directions ``t`` (S, 2) from ``w`` (S, 2) that stays in ``bounds``.

    ``bounds`` is ``(xmin, ymin, xmax, ymax)`` in mm (``None``: unbounded, ``inf``). A point on or past
    an edge with a direction out of it gets 0: the control polygon, and so the cubic (which lies in its
    convex hull), stays inside.
    """
    if bounds is None:
        return np.full(len(w), np.inf)
    cap = np.full(len(w), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in (0, 1):
            d = t[:, k]
            room = np.where(d > 0, bounds[2 + k] - w[:, k], w[:, k] - bounds[k])
            c = np.where(np.abs(d) > 1e-15, room / np.abs(d), np.inf)
            cap = np.minimum(cap, c)
    return np.maximum(cap, 0.0)


def _edge_tangents(q: np.ndarray, t: np.ndarray, bounds: np.ndarray | None, pinned: np.ndarray,
                   chord_out: np.ndarray, chord_in: np.ndarray) -> np.ndarray:
    """Tangents (K, 2) of vertices on an edge of ``bounds`` turned along it.

    A smooth curve through a point of an edge is tangent to it there: any other direction takes one
    side of the curve outside. An open end has one side only: where its direction would leave the
    bounds within a third of its chord, it takes the chord (``chord_out`` / ``chord_in``: the vectors
    to the next vertex / from the previous one, full length). Vertices in a corner keep
    theirs: the handle caps make their segments fail, and the corner is rounded, inside the hull of
    the vertices.
    """
    if bounds is None:
        return t
    t = t.copy()
    lo_x, hi_x = q[:, 0] <= bounds[0] + BOUNDS_TOL, q[:, 0] >= bounds[2] - BOUNDS_TOL
    lo_y, hi_y = q[:, 1] <= bounds[1] + BOUNDS_TOL, q[:, 1] >= bounds[3] - BOUNDS_TOL
    on_x, on_y = lo_x | hi_x, lo_y | hi_y
    proj = t.copy()
    proj[on_x, 0] = 0.0
    proj[on_y, 1] = 0.0
    pu, pn = _unit(proj)
    turn = (on_x ^ on_y) & (pn > 1e-6) & ~pinned
    t[turn] = pu[turn]
    # open ends have one side only: a direction whose handle would leave within a third of the end
    # chord takes the chord, which stays inside (the bounds hold both its ends)
    for e in np.flatnonzero(pinned):
        c = chord_out[e] if e == 0 else chord_in[e]
        ln = float(np.hypot(*c))
        if ln <= 0:
            continue
        d = t[e] if e == 0 else -t[e]  # the way the curve leaves the vertex
        if _handle_cap(q[e : e + 1], d[None], bounds)[0] < ln / 3.0:
            t[e] = c / ln
    return t


#: How far (in r) a loop's control points reach from its centre: two 90-degree cubic arcs, handles
#: 4/3 tan(pi / 8) r along the tangents, sqrt(1 + 0.552^2) = 1.142 (rounded up).
_LOOP_REACH = 1.15


def _loop_centre(centre: np.ndarray, r: float, bounds: np.ndarray | None) -> np.ndarray:
    """Loop centres (L, 2) moved in from the edges so that the loops' control points stay inside."""
    if bounds is None:
        return centre
    m = _LOOP_REACH * r
    return np.clip(centre, bounds[:2] + m, bounds[2:] - m)


def _catmull_rom(p: np.ndarray, closed: bool):
    """Unit tangents (K, 2) and default handle lengths (out of vertex i, into vertex i+1) per segment."""
    k = len(p)
    nxt = np.roll(p, -1, axis=0)
    prv = np.roll(p, 1, axis=0)
    d1 = nxt - p
    d0 = p - prv
    u, l0 = _unit(d0)
    v, l1 = _unit(d1)
    s0 = np.sqrt(np.maximum(l0, 1e-300))
    s1 = np.sqrt(np.maximum(l1, 1e-300))
    m = d0 / s0[:, None] - (nxt - prv) / (s0 + s1)[:, None] + d1 / s1[:, None]
    t, mn = _unit(m)
    # A perfect hairpin has no Catmull-Rom direction: take the one across the leg.
    bad = mn <= 1e-9 * (s0 + s1)
    t[bad] = _perp(v[bad])
    if not closed:
        # Open ends: the neighbour's tangent mirrored about the end chord (a circular end, not a kink
        # of curvature); the chord itself when that would turn by more than 60 degrees.
        t[0], t[-1] = v[0], u[-1]
        if k > 2:
            for e, c, nb in ((0, v[0], t[1]), (k - 1, u[-1], t[-2])):
                m_ = 2.0 * float(c @ nb) * c - nb
                if float(m_ @ c) > 0.5:
                    t[e] = m_ / np.hypot(*m_)
        mn[0] = s1[0]
        mn[-1] = s0[-1]
    nseg = k if closed else k - 1
    seg_len = l1[:nseg]
    a0 = mn[:nseg] * s1[:nseg] / 3.0
    b0 = np.roll(mn, -1)[:nseg] * s1[:nseg] / 3.0
    a0 = np.clip(a0, 0.1 * seg_len, 0.6 * seg_len)
    b0 = np.clip(b0, 0.1 * seg_len, 0.6 * seg_len)
    return t, u, v, l0, l1, a0, b0


def _search(w0, t0, w1, t1, a0, b0, amax, bmax, ref, kappa, dlim, full):
    c = np.ascontiguousarray
    return _bezier_kernels.search_handles(c(w0), c(t0), c(w1), c(t1), c(a0), c(b0), c(amax), c(bmax), c(ref),
                                  _MULTS, kappa, c(dlim), _SEARCH_SAMPLES, c(full))


def _chain_pairs(bz: np.ndarray, nsub: int = 6) -> np.ndarray:
    """Crossing pairs among the ``nsub`` straight pieces per cubic of a chain (pair index // nsub)."""
    sub = sub_segments(bz, nsub)
    return _geom.crossing_pairs(sub, cell_for(sub), True)


# Corner kinds of a vertex.
_INTERP, _FILLET, _TIGHT, _LOOP = 0, 1, 2, 3
_PIECES = np.array([0, 2, 2, 4])  # cubics drawn inside the corner, per kind


def _arc_pair(center, radius, ang0, sweep):
    """Two cubics (n, 2, 4, 2) approximating each circular arc (angles in radians, sweep signed)."""
    half = sweep / 2.0
    h = (4.0 / 3.0) * np.tan(np.abs(half) / 4.0) * radius
    sgn = np.sign(sweep)
    out = np.empty((len(center), 2, 4, 2))
    for q in range(2):
        a = ang0 + q * half
        b = a + half
        ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        p0 = center + radius[:, None] * np.stack([ca, sa], axis=1)
        p3 = center + radius[:, None] * np.stack([cb, sb], axis=1)
        d0 = sgn[:, None] * np.stack([-sa, ca], axis=1)
        d3 = sgn[:, None] * np.stack([-sb, cb], axis=1)
        out[:, q, 0] = p0
        out[:, q, 1] = p0 + h[:, None] * d0
        out[:, q, 2] = p3 - h[:, None] * d3
        out[:, q, 3] = p3
    return out


class _Spline:
    """State of the fit: relaxed vertices, corner kinds, handle shrink factors (all arrays)."""

    def __init__(self, p, kappa, dmax, closed, bounds=None):
        self.p0, self.kappa, self.dmax, self.closed = p, kappa, dmax, closed
        self.bounds = bounds  # (xmin, ymin, xmax, ymax) mm that every control point keeps to, or None
        self.q = p.copy()  # the vertices the spline interpolates (relaxed towards their neighbours)
        self.k = len(p)
        self.nseg = self.k if closed else self.k - 1
        self.r_arc = _ARC_MARGIN / kappa
        self.want = np.zeros(self.k, dtype=bool)      # vertex to be rounded
        self.no_loop = np.zeros(self.k, dtype=bool)   # a loop failed or crossed here: fillet only
        self.kind = np.zeros(self.k, dtype=np.int64)
        self.shrink = np.ones(self.nseg)
        self.force = np.ones(self.k)  # < 1: a corner forced to a small fillet (crossing fallback)
        self.pinned = np.zeros(self.k, dtype=bool)
        if not closed:
            self.pinned[[0, -1]] = True
        self.a = np.zeros(self.nseg)
        self.b = np.zeros(self.nseg)
        self.ok = np.zeros(self.nseg, dtype=bool)
        self.adjusted = np.zeros(self.nseg, dtype=bool)
        self.loop_ok = np.ones(self.k, dtype=bool)
        self._geom_of: np.ndarray | None = None  # the vertices the tangents were computed for

    def _geometry(self) -> None:
        self.t, self.u, self.v, self.l0, self.l1, self.ca, self.cb = _catmull_rom(self.q, self.closed)
        self.t = _edge_tangents(self.q, self.t, self.bounds, self.pinned, self.v * self.l1[:, None],
                                self.u * self.l0[:, None])
        cross = self.u[:, 0] * self.v[:, 1] - self.u[:, 1] * self.v[:, 0]
        dot = np.einsum("ij,ij->i", self.u, self.v)
        self.turn = np.abs(np.arctan2(cross, dot))
        self.side = np.where(cross >= 0, 1.0, -1.0)
        if not self.closed:
            self.turn[[0, -1]] = 0.0

    def _corners(self) -> None:
        """Decide kind, entry/exit points and fixed cubics of every vertex to be rounded."""
        k, r = self.k, self.r_arc
        th = np.minimum(self.turn, np.pi - 1e-6)
        need_f = r * np.tan(th / 2.0)
        dev_f = r * (1.0 / np.cos(th / 2.0) - 1.0)
        want = self.want & ~self.pinned
        # A loop through the vertex: circle of radius r whose apex is the vertex (centre r behind it), which
        # bulges r (1 - sin(a / 2)) beyond the legs (a = pi - turn, the corner's opening) - while that is
        # within dmax; a sharper hairpin gets the circle centred on the vertex (r off both ways, the least
        # any turn of radius r can do there, and shorter S-bends).
        bulge = r * (1.0 - np.sin(0.5 * (np.pi - th)))
        self.loop_back = np.where(bulge <= self.dmax, r, 0.0)
        need_loop = _LOOP_LEG * r + self.loop_back
        nxt = np.roll(np.arange(k), -1)

        def available(need):
            # Share each leg between its two ends in proportion to what they need.
            n_i, n_j = np.where(want, need, 0.0), np.where(want[nxt], need[nxt], 0.0)
            both = want & want[nxt]
            tot = np.maximum(n_i + n_j, 1e-300)
            out_av = np.minimum(np.where(both, n_i / tot, 0.75), 0.95) * self.l1
            in_av = np.roll(np.minimum(np.where(both, n_j / tot, 0.75), 0.95) * self.l1, 1)
            if not self.closed:
                in_av[0] = out_av[-1] = 0.0
            return in_av, out_av

        in_av, out_av = available(need_f)
        loopy = want & (th > np.pi / 2) & ~self.no_loop & (
            (dev_f > self.dmax) | (need_f > np.minimum(in_av, out_av)))
        if self.bounds is not None and loopy.any():
            # a loop bulges beyond its vertex; near an edge it moves in (:func:`_loop_centre`), and
            # where the bounds are too narrow for its circle there is none
            b = self.bounds
            if min(b[2] - b[0], b[3] - b[1]) < 2.0 * _LOOP_REACH * r:
                self.no_loop |= loopy
                loopy[:] = False
        in_av, out_av = available(np.where(loopy, need_loop, need_f))
        av = np.minimum(in_av, out_av)
        kind = np.zeros(k, dtype=np.int64)
        kind[want & (need_f <= av)] = _FILLET
        kind[loopy] = _LOOP
        kind[want & (kind == _INTERP)] = _TIGHT
        forced = want & (self.force < 1.0)
        kind[forced] = _TIGHT
        fit_r = np.maximum(av / np.maximum(np.tan(th / 2.0), 1e-12), 1e-6)
        radius = np.where(kind == _TIGHT, fit_r, r)
        radius = np.where(forced, np.minimum(fit_r, self.force * r), radius)
        self.kind = kind
        q, u, v = self.q, self.u, self.v
        fi = np.flatnonzero((kind == _FILLET) | (kind == _TIGHT))
        li = np.flatnonzero(kind == _LOOP)
        self.q_in = q.copy()
        self.q_out = q.copy()
        self.inner = np.zeros((k, 4, 4, 2))
        if len(fi):
            rad = radius[fi]
            e = rad * np.tan(th[fi] / 2.0)
            qi = q[fi] - e[:, None] * u[fi]
            self.q_in[fi] = qi
            self.q_out[fi] = q[fi] + e[:, None] * v[fi]
            s = self.side[fi]
            center = qi + (rad * s)[:, None] * _perp(u[fi])
            a0 = np.arctan2(qi[:, 1] - center[:, 1], qi[:, 0] - center[:, 0])
            self._arcs = [(fi, center, rad, a0, s * th[fi], 0)]
        else:
            self._arcs = []
        self.fillet_dev = np.where(kind != _INTERP, radius * (1.0 / np.cos(th / 2.0) - 1.0), 0.0)
        self.fillet_kappa = np.where(kind != _INTERP, 1.0 / radius, 0.0)
        if len(li):
            f, fn = _unit(u[li] - v[li])
            f[fn < 1e-12] = u[li][fn < 1e-12]
            n = _perp(f)
            prev = q[(li - 1) % k]
            sgn = np.where(np.einsum("ij,ij->i", prev - q[li], n) >= 0, 1.0, -1.0)
            s_in = n * sgn[:, None]
            ang = np.arctan2(s_in[:, 1], s_in[:, 0])
            sweep = np.where(s_in[:, 0] * f[:, 1] - s_in[:, 1] * f[:, 0] > 0, np.pi, -np.pi)
            rr = np.full(len(li), r)
            centre = _loop_centre(q[li] - self.loop_back[li, None] * f, r, self.bounds)
            self._arcs.append((li, centre, rr, ang, sweep, 1))
            self.q_in[li] = q[li] - in_av[li, None] * u[li]
            self.q_out[li] = q[li] + out_av[li, None] * v[li]
            # The two S-bends joining the loop to the legs, searched with the other segments.
            self.loop_idx = li
            self.sb_w0 = np.concatenate([self.q_in[li], centre - r * s_in])
            self.sb_t0 = np.concatenate([u[li], -f])
            self.sb_w1 = np.concatenate([centre + r * s_in, self.q_out[li]])
            self.sb_t1 = np.concatenate([f, v[li]])
            self.fillet_dev[li] = np.abs(np.hypot(*(q[li] - centre).T) - r)  # vertex to the loop
        else:
            self.loop_idx = li

    def fit(self, dirty: np.ndarray | None = None, full: bool = False, assemble: bool = True):
        """Search handles (on ``dirty`` connecting segments only, when given) and assemble the chain."""
        if self._geom_of is None or not np.array_equal(self._geom_of, self.q):
            self._geometry()
            self._geom_of = self.q.copy()
        self._corners()
        q, k, nseg = self.q, self.k, self.nseg
        rounded = self.kind != _INTERP
        first_pos = np.where(rounded[:, None], self.q_in, q)
        last_pos = np.where(rounded[:, None], self.q_out, q)
        first_tan = np.where(rounded[:, None], self.u, self.t)
        last_tan = np.where(rounded[:, None], self.v, self.t)
        idx = np.arange(nseg) if dirty is None else dirty
        j = (idx + 1) % k
        w0, t0, w1, t1 = last_pos[idx], last_tan[idx], first_pos[j], first_tan[j]
        chord = np.hypot(*(w1 - w0).T)
        scale = chord / np.maximum(self.l1[idx], 1e-300)
        a0 = np.where(rounded[idx], chord / 3.0, self.ca[idx] * scale)
        b0 = np.where(rounded[j], chord / 3.0, self.cb[idx] * scale)
        sh = self.shrink[idx]
        a0 = np.clip(a0, 0.1 * chord, 0.6 * chord) * sh
        b0 = np.clip(b0, 0.1 * chord, 0.6 * chord) * sh
        amax = np.maximum(a0, 1.2 * chord * sh)
        bmax = np.maximum(b0, 1.2 * chord * sh)
        if self.bounds is not None:  # control points inside the bounds: so is the whole cubic
            amax = np.minimum(amax, _handle_cap(w0, t0, self.bounds))
            bmax = np.minimum(bmax, _handle_cap(w1, -t1, self.bounds))
            a0, b0 = np.minimum(a0, amax), np.minimum(b0, bmax)
        # Deviation is measured against the original polyline edge, wherever the vertices moved.
        ref = np.stack([self.p0[idx], 0.5 * (self.p0[idx] + self.p0[j]), self.p0[j]], axis=1)
        # Vertices move at most dmax (see ``_relax``), so dmax from the original edge is always possible.
        dl = np.full(len(idx), self.dmax)
        n_conn = len(idx)
        li = self.loop_idx
        if len(li):
            sch = np.hypot(*(self.sb_w1 - self.sb_w0).T)
            pv = np.concatenate([self.p0[li], self.p0[li]])
            w0 = np.vstack([w0, self.sb_w0])
            t0 = np.vstack([t0, self.sb_t0])
            w1 = np.vstack([w1, self.sb_w1])
            t1 = np.vstack([t1, self.sb_t1])
            a0 = np.concatenate([a0, sch / 3.0])
            b0 = np.concatenate([b0, sch / 3.0])
            sa, sb = 1.5 * sch, 1.5 * sch
            if self.bounds is not None:
                sa = np.minimum(sa, _handle_cap(self.sb_w0, self.sb_t0, self.bounds))
                sb = np.minimum(sb, _handle_cap(self.sb_w1, -self.sb_t1, self.bounds))
                a0[n_conn:] = np.minimum(a0[n_conn:], sa)
                b0[n_conn:] = np.minimum(b0[n_conn:], sb)
            amax = np.concatenate([amax, sa])
            bmax = np.concatenate([bmax, sb])
            nl = len(li)
            # first S-bend: along the incoming leg up to the vertex; second: from the vertex outwards
            sref = np.stack([self.sb_w0, pv, pv], axis=1)
            sref[nl:] = np.stack([pv[nl:], pv[nl:], self.sb_w1[nl:]], axis=1)
            ref = np.concatenate([ref, sref])
            dl = np.concatenate([dl, np.full(2 * len(li), max(self.dmax, 1.05 * self.r_arc))])
        full_scan = np.full(len(w0), bool(full))

        a, b, ok, _, _ = _search(w0, t0, w1, t1, a0, b0, amax, bmax, ref, 0.99 * self.kappa, dl,
                                 full_scan)
        tol = 1e-9 * (1.0 + float(chord.max(initial=0.0)))
        if self.bounds is not None:  # a handle capped to nothing leaves a cusp the samples miss
            ok &= (a > 1e-6 * np.hypot(*(w1 - w0).T)) & (b > 1e-6 * np.hypot(*(w1 - w0).T))
        self.a[idx], self.b[idx], self.ok[idx] = a[:n_conn], b[:n_conn], ok[:n_conn]
        self.adjusted[idx] = (np.abs(a - a0)[:n_conn] > tol) | (np.abs(b - b0)[:n_conn] > tol)
        self.loop_ok = np.ones(k, dtype=bool)
        if len(li):
            nl = len(li)
            self.loop_ok[li] = ok[n_conn : n_conn + nl] & ok[n_conn + nl :]
            sb = np.stack([w0, w0 + a[:, None] * t0, w1 - b[:, None] * t1, w1], axis=1)[n_conn:]
            self.inner[li, 0] = sb[:nl]
            self.inner[li, 3] = sb[nl:]
        if not assemble:
            return None
        for vi, centre, rad, ang, sweep, first in self._arcs:  # the fixed arcs, only when drawn
            self.inner[vi, first : first + 2] = _arc_pair(centre, rad, ang, sweep)
        i_all = np.arange(nseg)
        j_all = (i_all + 1) % k
        W0, T0, W1, T1 = last_pos[:nseg], last_tan[:nseg], first_pos[j_all], first_tan[j_all]
        conn = np.stack([W0, W0 + self.a[:, None] * T0, W1 - self.b[:, None] * T1, W1], axis=1)
        return self._assemble(conn)

    def _assemble(self, conn):
        """Chain order: for each vertex its corner cubics (if rounded), then the segment leaving it."""
        k, nseg = self.k, self.nseg
        cnt = _PIECES[self.kind]
        per = cnt + (np.arange(k) < nseg)
        start = np.concatenate([[0], np.cumsum(per)[:-1]]).astype(np.int64)
        m = int(per.sum())
        out = np.empty((m, 4, 2))
        owner_seg = np.full(m, -1, dtype=np.int64)
        owner_vtx = np.full(m, -1, dtype=np.int64)
        cpos = start[:nseg] + cnt[:nseg]
        out[cpos] = conn
        owner_seg[cpos] = np.arange(nseg)
        for kind in (_FILLET, _TIGHT, _LOOP):
            vi = np.flatnonzero(self.kind == kind)
            if not len(vi):
                continue
            npc = _PIECES[kind]
            src = self.inner[vi, :npc] if kind == _LOOP else self.inner[vi, :2]
            pos = start[vi, None] + np.arange(npc)[None, :]
            out[pos.ravel()] = src.reshape(-1, 4, 2)
            owner_vtx[pos.ravel()] = np.repeat(vi, npc)
        out[1:, 0] = out[:-1, 3]  # exact joins (the pieces were computed separately)
        if self.closed:
            out[-1, 3] = out[0, 0]
        # Where two fillets use up a whole leg, the segment between them is a single point: drop it.
        size = np.abs(out - out[:, :1]).reshape(len(out), -1).max(axis=1)
        keep = size > 1e-12
        if not keep.all() and keep.any():
            out, owner_seg, owner_vtx = out[keep], owner_seg[keep], owner_vtx[keep]
            out[1:, 0] = out[:-1, 3]  # the dropped points were within 1e-12: join exactly again
            if self.closed:
                out[-1, 3] = out[0, 0]
        return out, owner_seg, owner_vtx

    def touching(self, verts: np.ndarray) -> np.ndarray:
        """Connecting segments whose fit depends on the given vertices (tangents use neighbours)."""
        s = (np.asarray(verts, dtype=np.int64)[:, None] + np.arange(-2, 2)[None, :]).ravel()
        s = s % self.k if self.closed else s[(s >= 0) & (s < self.nseg)]
        mask = np.zeros(self.k, dtype=bool)
        mask[s] = True
        return np.flatnonzero(mask[: self.nseg])


def _ring(verts: np.ndarray, k: int) -> np.ndarray:
    """The vertices and their neighbours (whose corners share legs with them)."""
    v = np.asarray(verts, dtype=np.int64)
    mask = np.zeros(k, dtype=bool)
    mask[np.concatenate([v - 1, v, v + 1]) % k] = True
    return np.flatnonzero(mask)


def _relax(sp: _Spline, verts: np.ndarray, cap: float, step: float) -> np.ndarray:
    """Move ``verts`` a ``step`` share of the way to their neighbours' midpoint, at most ``cap`` mm from
    the polyline vertex; returns the vertices that moved."""
    verts = np.unique(verts)
    verts = verts[~sp.pinned[verts]]
    if not len(verts):
        return verts
    prv, nxt = sp.q[(verts - 1) % sp.k], sp.q[(verts + 1) % sp.k]
    target = sp.q[verts] + step * (0.5 * (prv + nxt) - sp.q[verts])
    off = target - sp.p0[verts]
    n = np.hypot(*off.T)
    over = n > cap
    off[over] *= (cap / n[over])[:, None]
    new = sp.p0[verts] + off
    moved = np.hypot(*(new - sp.q[verts]).T) > 1e-3 * cap
    sp.q[verts[moved]] = new[moved]
    return verts[moved]


def _drop_short_legs(p: np.ndarray, min_leg: float, tol: float, closed: bool) -> np.ndarray:
    """Indices of the vertices kept after removing ends of legs shorter than ``min_leg``.

    A vertex is removed only if it lies within ``tol`` of the chord between its neighbours, never two
    neighbours in one pass (clusters of tiny legs are wiggles no curvature-bounded pen path can follow).
    """
    keep = np.arange(len(p))
    for _ in range(4):
        k = len(keep)
        if k < 4:
            break
        q = p[keep]
        prv, nxt = np.roll(q, 1, axis=0), np.roll(q, -1, axis=0)
        leg_in = np.hypot(*(q - prv).T)
        leg_out = np.hypot(*(nxt - q).T)
        d = nxt - prv
        ll = np.maximum((d * d).sum(1), 1e-300)
        t = np.clip(((q - prv) * d).sum(1) / ll, 0.0, 1.0)
        dist = np.hypot(*(q - prv - t[:, None] * d).T)
        cand = (np.minimum(leg_in, leg_out) < min_leg) & (dist <= tol)
        if not closed:
            cand[[0, -1]] = False
        # never two neighbours at once: of two adjacent candidates keep the one nearer its chord
        score = np.where(cand, dist, np.inf)
        better_left = score < np.roll(score, 1)
        better_right = score <= np.roll(score, -1)
        drop = cand & better_left & better_right
        if not closed:
            drop[[0, -1]] = False
        if not drop.any():
            break
        keep = keep[~drop]
    return keep


def smooth_polyline(p: np.ndarray, kappa: float, dmax: float, closed: bool, *,
                    bounds: np.ndarray | None = None,
                    relax_caps: tuple[float, ...] = (0.0, 0.0, 0.0, 0.2, 0.4, 0.6, 0.8, 0.8, 1.0, 1.0),
                    relax_step: float = 0.25, cross_rounds: int = 4) -> tuple[np.ndarray, dict]:
    """Fit the bounded spline to ``p`` (K, 2), K >= 2, with no repeated consecutive vertices.

    One round per entry of ``relax_caps``: corners next to failing segments are rounded, then the
    vertices of too-tight corners move ``relax_step`` of the way towards their neighbours' midpoint, at most ``relax_caps[i] * dmax`` from where they were (small moves first, so
    that a vertex moves only as far as its corner needs; never beyond ``dmax``). Returns the chain
    (M, 4, 2) and the fit's counters.
    """
    n_in = len(p)
    if len(p) > 3:
        p = np.ascontiguousarray(p[_drop_short_legs(p, 0.8 * _ARC_MARGIN / kappa, 0.5 * dmax, closed)])
    sp = _Spline(p, kappa, dmax, closed, bounds)
    poly = _geom.polyline_segments(p, closed)
    cell = 2.0 * max(float(np.median(np.hypot(poly[:, 2] - poly[:, 0], poly[:, 3] - poly[:, 1]))), 1e-6)
    poly_cross = len(_geom.crossing_pairs(poly, cell, True))
    sp.fit(assemble=False)
    relaxed = 0
    # Rounds: round the vertices of failing segments (fillet, loop, or the widest fillet that fits); then
    # pull the vertices of too-tight corners towards their neighbours, within growing caps (their
    # neighbours and the ends of failing segments stay: moving them costs deviation for little).
    for cap in (c * dmax for c in relax_caps):
        new_r = np.zeros(sp.k, dtype=bool)
        bad = np.flatnonzero(~sp.ok)
        if len(bad):
            ia, ib = bad, (bad + 1) % sp.k
            ta = np.where(sp.want[ia] | sp.pinned[ia], -1.0, sp.turn[ia])
            tb = np.where(sp.want[ib] | sp.pinned[ib], -1.0, sp.turn[ib])
            pick = np.where(ta >= tb, ia, ib)[np.maximum(ta, tb) >= 0]
            new_r[pick] = True
        failed_loops = ~sp.loop_ok & ~sp.no_loop
        sp.no_loop |= failed_loops
        moved = np.zeros(0, dtype=np.int64)
        tight = np.flatnonzero(sp.kind == _TIGHT)
        if cap > 0:
            moved = _relax(sp, tight.astype(np.int64), cap, relax_step)
        if not new_r.any() and not failed_loops.any() and not len(moved):
            if cap > 0 and not len(tight):
                break
            continue
        sp.want |= new_r
        relaxed += int(len(moved) > 0)
        changed = np.concatenate([np.flatnonzero(new_r), moved, np.flatnonzero(failed_loops)])
        sp.fit(sp.touching(_ring(changed, sp.k)), assemble=False)
    # The full search where nothing fits yet (the others' handles stand), then loops whose S-bends found
    # no handles become fillets; the chain is assembled once, at the end.
    sp.fit(np.flatnonzero(~sp.ok), full=True, assemble=False)
    for _ in range(2):
        failed = np.flatnonzero(~sp.loop_ok & ~sp.no_loop)
        if not len(failed):
            break
        sp.no_loop[failed] = True
        sp.fit(sp.touching(_ring(failed, sp.k)), full=True, assemble=False)
    bz, owner_seg, owner_vtx = sp.fit(np.zeros(0, dtype=np.int64), full=True)
    # Phase 3: crossings the polyline does not have: straighten what is involved and refit.
    pairs = _chain_pairs(bz)
    for _ in range(cross_rounds):
        if len(pairs) <= poly_cross:
            break
        inv = np.unique(pairs.ravel() // 6)
        segs = owner_seg[inv]
        segs = segs[segs >= 0]
        vtx = owner_vtx[inv]
        vtx = vtx[vtx >= 0]
        verts = np.unique(np.concatenate([segs, (segs + 1) % sp.k, vtx])).astype(np.int64)
        # Rounded corners stay inside their corner triangle (fillets) or are replaced by fillets (loops);
        # segments between two rounded corners get straighter handles.
        ends = np.stack([segs, (segs + 1) % sp.k], axis=1)
        free = ~sp.want[ends] & ~sp.pinned[ends]
        sp.want[ends[free]] = True
        sp.shrink[segs[~free.any(axis=1)]] *= 0.5
        sp.q[verts] = sp.p0[verts] + 0.5 * (sp.q[verts] - sp.p0[verts])  # back towards the tour
        sp.no_loop[vtx[sp.kind[vtx] == _LOOP]] = True
        bz, owner_seg, owner_vtx = sp.fit(sp.touching(_ring(verts, sp.k)), full=True)
        pairs = _chain_pairs(bz)
    # Last resort where crossings remain: those corners become small fillets on the tour polyline itself.
    for _ in range(4):
        if len(pairs) <= poly_cross:
            break
        inv = np.unique(pairs.ravel() // 6)
        segs = owner_seg[inv]
        segs = segs[segs >= 0]
        vtx = owner_vtx[inv]
        verts = np.unique(np.concatenate([segs, (segs + 1) % sp.k, vtx[vtx >= 0]])).astype(np.int64)
        verts = verts[~sp.pinned[verts]]
        sp.q[verts] = sp.p0[verts]
        sp.want[verts] = True
        sp.force[verts] = np.minimum(sp.force[verts], 0.5) * 0.25
        bz, owner_seg, owner_vtx = sp.fit(sp.touching(_ring(verts, sp.k)), full=True)
        pairs = _chain_pairs(bz)
    # Phase 4: whatever still exceeds the curvature bound becomes a Dubins connection (a hard bound).
    dub: dict = {}
    km = None
    vkey = np.where(owner_vtx >= 0, owner_vtx, owner_seg + 0.5).astype(np.float64)
    shift = 0
    if closed and bounds is not None and len(bz) > 2:
        # Runs cannot grow across the start of a closed chain: start it in the middle of the longest
        # stretch that needs no replacement for this pass (vertex keys past the wrap count up by K).
        km = sampled_curvature(bz, 0.99 * kappa)
        shift = safe_start((km > kappa) | (outside_by(bz, bounds) > BOUNDS_TOL))
        if shift:
            bz, km = np.roll(bz, -shift, axis=0), np.roll(km, -shift)
            vkey = np.concatenate([vkey[shift:], vkey[:shift] + sp.k])
    for _ in range(3):  # a second pass only for rounding-size leftovers
        bz, km, vkey, more = enforce_curvature(bz, kappa, closed, cell, poly, dmax, km=km,
                                               verts=sp.p0, vkey=vkey, bounds=bounds)
        for key, val in more.items():
            dub[key] = dub.get(key, 0) + val
        if not (km > kappa).any() and not (outside_by(bz, bounds) > BOUNDS_TOL).any():
            break
    if shift:  # back to the chain's own start (or the first piece after a connection across it)
        j = int(np.searchsorted(vkey, sp.k, side="left"))
        bz, km = np.roll(bz, -j, axis=0), np.roll(km, -j)
        vkey = np.concatenate([vkey[j:] - sp.k, vkey[:j]])
    beyond = outside_by(bz, bounds)
    crossings = len(pairs) + dub.pop("crossings_delta", 0)
    interior = ~sp.pinned
    moved = np.hypot(*(sp.q - sp.p0).T) > 0
    adj = moved | (sp.kind != _INTERP)
    adj[: sp.nseg] |= sp.adjusted
    adj[(np.arange(sp.nseg) + 1) % sp.k] |= sp.adjusted
    kind = sp.kind
    stats = {
        "vertices_dropped": n_in - len(p),
        "joints": int(interior.sum()),
        "joints_adjusted": int((adj & interior).sum()),
        "joints_adjusted_share": float((adj & interior).sum() / max(1, interior.sum())),
        "vertices_moved": int(moved.sum()),
        "max_vertex_move_mm": float(np.hypot(*(sp.q - sp.p0).T).max(initial=0.0)),
        "relax_rounds": relaxed,
        "corners_rounded": int(np.count_nonzero(kind != _INTERP)),
        "corners_filleted": int(np.count_nonzero(kind == _FILLET)),
        "corners_looped": int(np.count_nonzero(kind == _LOOP)),
        "corners_tight": int(np.count_nonzero(kind == _TIGHT)),
        "corners_over_curvature": int(np.count_nonzero(km > kappa)),
        "segments_outside_bounds": int(np.count_nonzero(beyond > BOUNDS_TOL)),
        "outside_bounds_mm": float(beyond.max(initial=0.0)),
        **dub,
        "segments_failing": int(np.count_nonzero(~sp.ok)),
        "segments_straightened": int(np.count_nonzero(sp.shrink < 1.0)),
        "crossings_polyline": poly_cross,
        "crossings_curve": crossings,
        "_segment_curvature": km,
    }
    return bz, stats
