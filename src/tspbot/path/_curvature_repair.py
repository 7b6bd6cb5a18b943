"""The hard curvature bound of a Bézier chain: runs of cubics over ``kappa`` replaced by Dubins
connections (step 5 of the fit in :mod:`tspbot.path._spline_fit`).

Every run of cubics still over ``kappa`` (65 samples per cubic, 257 for those within 1 % of the bound) is
replaced by a Dubins connection between its end poses (arcs of radius ``1.01 / kappa`` as 60-degree
cubics, straights), ranked by deviation from the polyline both ways (its samples from the segments, the
vertices it replaces from it), then length; connections that cross the chain try the next word, then grow
by a cubic at each end. G1 is kept at every joint. With ``bounds`` (a rectangle), cubics outside it are
replaced too and Dubins words that leave it are unfit. Lengths mm, curvature 1/mm.
"""

from __future__ import annotations

import numpy as np

from tspbot.path import _bezier_kernels, _dubins, _geom

__all__ = ["BOUNDS_TOL", "cell_for", "enforce_curvature", "outside_by", "safe_start", "sampled_curvature",
           "sub_segments"]


#: Slack (mm) of the bounds checks: control points computed from trigonometry may sit this far past an edge.
BOUNDS_TOL = 1e-9


def outside_by(bz: np.ndarray, bounds: np.ndarray | None) -> np.ndarray:
    """How far (M,) in mm the control points of each cubic (M, 4, 2) reach beyond ``bounds`` (0 inside)."""
    if bounds is None or not len(bz):
        return np.zeros(len(bz))
    box = _geom.control_boxes(np.ascontiguousarray(bz, dtype=np.float64), 0.0)
    return _box_excess(box, bounds)


def _box_excess(box: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """How far (N,) boxes (N, 4) reach beyond ``bounds`` (xmin, ymin, xmax, ymax), 0 inside."""
    ex = np.maximum.reduce([bounds[0] - box[:, 0], bounds[1] - box[:, 1], box[:, 2] - bounds[2],
                            box[:, 3] - bounds[3]])
    return np.maximum(ex, 0.0)


def sub_segments(bz: np.ndarray, n: int) -> np.ndarray:
    """Each cubic as ``n`` straight pieces (M * n, 4), in order; used for crossing counts."""
    return _geom.cubic_chords(np.ascontiguousarray(bz, dtype=np.float64), int(n))


def cell_for(segs: np.ndarray) -> float:
    """Grid cell (mm) for crossing searches: ten median segment lengths (few segments per cell).

    The median of at most 4096 evenly spaced segments: the cell only sets the speed of the search.
    """
    if not len(segs):
        return 1.0
    s = segs[:: max(1, len(segs) // 4096)]
    return max(10.0 * float(np.median(np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]))), 1e-6)


def _tangent_out(b: np.ndarray) -> np.ndarray | None:
    """Unit start direction of a cubic (4, 2) (the first non-zero handle), None for a point."""
    for c in (1, 2, 3):
        d = b[c] - b[0]
        n = float(np.hypot(*d))
        if n > 1e-12:
            return d / n
    return None


def _tangent_in(b: np.ndarray) -> np.ndarray | None:
    for c in (2, 1, 0):
        d = b[3] - b[c]
        n = float(np.hypot(*d))
        if n > 1e-12:
            return d / n
    return None


def sampled_curvature(bz: np.ndarray, fine_above: float) -> np.ndarray:
    """Max curvature (M,) of cubics over 65 uniform samples, and over 257 where that exceeds ``fine_above``.

    The chain's fillet arcs (radius 1.02 / kappa) peak at 0.988 kappa and the Dubins arcs (1.01 / kappa,
    at most 60 degrees) at 0.992 kappa, with smooth curvature profiles whose 65-sample maximum is within
    1e-6 of the true one; the fine pass is for everything closer to the bound.
    """
    bz = np.ascontiguousarray(bz)
    km = _bezier_kernels.chain_max_curvature(bz, 64)
    close = np.flatnonzero(km > fine_above)
    if len(close):
        km[close] = _bezier_kernels.chain_max_curvature(np.ascontiguousarray(bz[close]), 256)
    km[_cusped(bz)] = np.inf
    return km


def _cusped(bz: np.ndarray) -> np.ndarray:
    """Cubics (M,) with a zero end handle that bend: curvature ~ 1 / t at that end, which no sampling
    sees (the kernel gives 0 where the speed is 0), and the end tangent is not the handle's."""
    if not len(bz):
        return np.zeros(0, dtype=bool)
    poly = np.hypot(*np.diff(bz, axis=1).transpose(2, 0, 1)).sum(axis=1)
    h0 = np.hypot(*(bz[:, 1] - bz[:, 0]).T)
    h1 = np.hypot(*(bz[:, 3] - bz[:, 2]).T)
    chord = bz[:, 3] - bz[:, 0]
    cl = np.maximum(np.hypot(*chord.T), 1e-300)
    off = np.abs(chord[:, None, 0] * (bz[:, 1:3, 1] - bz[:, None, 0, 1])
                 - chord[:, None, 1] * (bz[:, 1:3, 0] - bz[:, None, 0, 0])).max(axis=1) / cl
    tiny = 1e-9 * np.maximum(poly, 1e-300)
    return ((h0 <= tiny) | (h1 <= tiny)) & (off > tiny) & (poly > 1e-12)


def safe_start(bad: np.ndarray) -> int:
    """Index (0: leave it) at which to start a closed chain whose cubics ``bad`` (M,) will be replaced:
    0 where no bad run touches the start, else the middle of the longest run of good cubics."""
    if not bad.any() or bad.all() or not (bad[0] or bad[-1]):
        return 0
    s = int(np.flatnonzero(bad)[-1]) + 1  # rotate so that a bad cubic ends the chain
    good = ~np.roll(bad, -s)
    runs = _runs(good)
    i = int(np.argmax(runs[:, 1] - runs[:, 0]))
    return (s + int((runs[i, 0] + runs[i, 1]) // 2)) % len(bad)


def _runs(bad: np.ndarray) -> np.ndarray:
    """(R, 2) first and one-past-last index of each run of consecutive True entries."""
    x = np.concatenate([[False], bad, [False]]).astype(np.int8)
    d = np.diff(x)
    return np.column_stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)])


def _poses(bz: np.ndarray, runs: np.ndarray, closed: bool):
    """End poses of each run: positions (R, 2) and headings (R,) taken from the cubics that stay."""
    m = len(bz)
    nr = len(runs)
    p0, p1 = np.empty((nr, 2)), np.empty((nr, 2))
    th0, th1 = np.empty(nr), np.empty(nr)
    for i, (s, e) in enumerate(runs):
        whole = closed and s == 0 and e == m
        t0 = _tangent_in(bz[s - 1]) if (s > 0 or closed) and not whole else None
        if t0 is None:
            t0 = _tangent_out(bz[s])
        t1 = _tangent_out(bz[e % m]) if (e < m or closed) and not whole else None
        if t1 is None:
            t1 = _tangent_in(bz[e - 1])
        if t0 is None:
            t0 = t1 if t1 is not None else np.array([1.0, 0.0])
        if t1 is None:
            t1 = t0
        p0[i], p1[i] = bz[s, 0], bz[e - 1, 3]
        th0[i], th1[i] = np.arctan2(t0[1], t0[0]), np.arctan2(t1[1], t1[0])
    return p0, th0, p1, th1


def _merge(runs: np.ndarray, m: int, closed: bool) -> np.ndarray:
    """Union of overlapping or touching runs (R, 2), sorted.

    On a closed chain of ``m`` cubics a run may not go all the way round (its two end poses would be
    one): such a run is split in two halves, which meet at an original joint and its tangent.
    """
    runs = runs[np.argsort(runs[:, 0], kind="stable")]
    out = [list(runs[0])]
    for s, e in runs[1:]:
        if s <= out[-1][1]:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    if closed and m >= 2 and out[0][1] - out[0][0] >= m - 1:
        s, e = out[0]
        h = (s + e) // 2
        out = [[s, h], [h, e]]
    return np.asarray(out, dtype=np.int64)


def _boxes(bz: np.ndarray, pad: float = 0.0) -> np.ndarray:
    """Bounding boxes (M, 4) of cubics (M, 4, 2) from their control points (convex hull property)."""
    return _geom.control_boxes(np.ascontiguousarray(bz, dtype=np.float64), float(pad))


def _local_crossings(cub: np.ndarray, own: np.ndarray, nsub: int = 6):
    """Crossing pairs that involve a replaced piece (``own >= 0``) among cubics ``cub`` (L, 4, 2).

    The cubics are a part of the chain in drawing order; where two consecutive ones do not join (a gap in
    the selection) a zero-length separator goes between them, so that the chain rule (neighbouring pieces
    never cross) hides no pair. Returns the number of such pairs and the runs (``own`` values) in them.
    """
    n = len(cub)
    sub = sub_segments(cub, nsub).reshape(n, nsub, 4)
    gap = np.concatenate([[False], np.abs(cub[1:, 0] - cub[:-1, 3]).max(axis=1) > 1e-9])
    sep = np.tile(sub[:, :1, :2], (1, 1, 2))
    rows = np.concatenate([sep, sub], axis=1)
    keep = np.ones((n, nsub + 1), dtype=bool)
    keep[:, 0] = gap
    keep[0, 0] = True  # a separator first: the chain rule's (first, last) pair is never a real one
    segs = np.ascontiguousarray(rows[keep])
    item = np.repeat(np.arange(n), nsub + 1).reshape(n, nsub + 1)[keep]
    pairs = _geom.crossing_pairs_of(segs, cell_for(segs), True, own[item] >= 0)
    if not len(pairs):
        return 0, np.zeros(0, dtype=np.int64)
    o = own[item[pairs]]
    hit = (o >= 0).any(axis=1)
    runs = np.unique(o[hit].ravel())
    return int(hit.sum()), runs[runs >= 0]


def _candidate_deviation(p0, th0, p1, th1, r, poly, cell, nper: int = 2, verts=None, vrun=None,
                         bounds=None):
    """Deviation (R, 6) in mm of each Dubins word from the polyline, both ways.

    The larger of: the max distance of the word's samples from the polyline segments ``poly``, and the
    max distance of the polyline vertices ``verts`` (V, 2) that the run replaces (run ``vrun`` (V,)) from
    the word. Also returns the box (R, 4) holding every word's cubics of each pose pair, and whether
    (R, 6) each word's control points leave ``bounds`` (all False without bounds).
    """
    nr = len(p0)
    ends = np.concatenate([np.minimum(p0, p1), np.maximum(p0, p1)], axis=1)
    region = ends.copy()
    words = [_dubins.build_words(p0, th0, p1, th1, r, np.full(nr, w, dtype=np.int64)) for w in range(6)]
    leaves = np.zeros((nr, 6), dtype=bool)
    for w, (pieces, cnt) in enumerate(words):
        if bounds is not None:
            box = ends.copy()
            _geom.grow_group_boxes(box, pieces, cnt)
            leaves[:, w] = _box_excess(box, bounds) > BOUNDS_TOL
            region = np.concatenate([np.minimum(region[:, :2], box[:, :2]),
                                     np.maximum(region[:, 2:], box[:, 2:])], axis=1)
        else:
            _geom.grow_group_boxes(region, pieces, cnt)
    vdev = np.zeros((nr, 6))
    if verts is not None and len(verts) and nr:
        for w, (pieces, cnt) in enumerate(words):
            vdev[:, w] = _geom.points_to_cubic_groups(verts, vrun, pieces, cnt, 4)
    if not len(poly) or not nr:
        return vdev, region, leaves
    # Only the polyline near the connections matters (a Dubins word stays within ~4 r of its ends).
    lo = np.minimum(p0, p1).min(axis=0) - 6.0 * r
    hi = np.maximum(p0, p1).max(axis=0) + 6.0 * r
    ends = np.ascontiguousarray(np.concatenate([np.minimum(p0, p1) - 6.0 * r,
                                                np.maximum(p0, p1) + 6.0 * r], axis=1))
    pb = np.ascontiguousarray(np.concatenate([np.minimum(poly[:, :2], poly[:, 2:]),
                                              np.maximum(poly[:, :2], poly[:, 2:])], axis=1))
    inside = (pb[:, 2] >= lo[0]) & (pb[:, 0] <= hi[0]) & (pb[:, 3] >= lo[1]) & (pb[:, 1] <= hi[1])
    sel = np.flatnonzero(inside)
    sel = sel[_geom.boxes_overlapping(ends, pb[sel], cell)]
    if not len(sel):
        return vdev, region, leaves
    poly = np.ascontiguousarray(poly[sel])
    t = (np.arange(nper) + 1.0) / nper
    s_ = 1.0 - t
    basis = np.stack([s_**3, 3 * s_ * s_ * t, 3 * s_ * t * t, t**3], axis=1)  # (nper, 4)
    pts, owner = [], []  # the samples of every word's pieces, measured in one grid search
    for w, (pieces, cnt) in enumerate(words):
        valid = np.arange(pieces.shape[1])[None, :] < cnt[:, None]
        run_of = np.broadcast_to(np.arange(nr)[:, None], valid.shape)[valid]
        pts.append(np.einsum("tc,pcd->ptd", basis, pieces[valid]).reshape(-1, 2))  # existing pieces
        owner.append(np.repeat(run_of * 6 + w, nper))
    d = _geom.points_to_segments(np.ascontiguousarray(np.concatenate(pts)), poly, cell)
    worst = np.full(nr * 6, -np.inf)
    np.maximum.at(worst, np.concatenate(owner), d)
    cnts = np.stack([cnt for _, cnt in words], axis=1)
    dev = np.where(cnts > 0, np.maximum(worst.reshape(nr, 6), vdev), np.inf)
    return dev, region, leaves


def _run_vertices(sub: np.ndarray, verts: np.ndarray | None, vkey: np.ndarray | None):
    """The polyline vertices (V, 2) strictly inside each run (between its fixed end poses), by run."""
    if verts is None or vkey is None or not len(sub):
        return None, None
    lo = np.ceil(vkey[sub[:, 0]]).astype(np.int64)
    hi = np.floor(vkey[sub[:, 1] - 1]).astype(np.int64)
    n_v = np.maximum(hi - lo + 1, 0)
    vrun = np.repeat(np.arange(len(sub)), n_v)
    vid = np.arange(n_v.sum()) - np.repeat(np.cumsum(n_v) - n_v, n_v) + np.repeat(lo, n_v)
    return np.ascontiguousarray(verts[vid % len(verts)]), vrun


def _inside_mask(runs: np.ndarray, m: int) -> np.ndarray:
    """Which of the chain's ``m`` cubics lie inside one of ``runs`` (rows ``[start, end)``)."""
    d = np.zeros(m + 1, dtype=np.int64)
    np.add.at(d, runs[:, 0], 1)
    np.add.at(d, runs[:, 1], -1)
    return np.cumsum(d[:m]) > 0


def _build(runs, words, p0, th0, p1, th1, r):
    """The pieces (P, 4, 2) of each run's chosen Dubins word, their run, and their chain position
    (just before the run's first cubic, in drawing order)."""
    pieces, cnt = _dubins.build_words(p0, th0, p1, th1, r, words)
    valid = np.arange(pieces.shape[1])[None, :] < cnt[:, None]
    flat = np.ascontiguousarray(pieces[valid])
    run_id = np.repeat(np.arange(len(runs)), cnt)
    j = np.arange(len(flat)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    key = runs[run_id, 0] - 0.5 + j / (2.0 * np.maximum(np.repeat(cnt, cnt), 1))
    return flat, run_id, key


class _Near:
    """The original cubics that some word of some run of one level could meet (the crossing searches
    look only there)."""

    def __init__(self, bz: np.ndarray, bz_boxes: np.ndarray, region: np.ndarray, inside: np.ndarray,
                 cell: float) -> None:
        self.bz, self.cell = bz, max(cell, 1e-6)
        reach = np.ascontiguousarray(np.concatenate([region, bz_boxes[inside]]))
        self.index = np.flatnonzero(_geom.boxes_overlapping(reach, bz_boxes, self.cell))
        self.boxes = np.ascontiguousarray(bz_boxes[self.index])

    def crossings(self, flat, run_id, key, inside, query=None):
        """Crossing pairs involving the pieces of the ``query`` runs (default: all ``flat``).

        They are counted among themselves, the original cubics near them and the other runs' pieces near
        them (context). Returns the number of pairs and the query runs taking part.
        """
        q = np.ones(len(flat), dtype=bool) if query is None else np.isin(run_id, query)
        if not q.any():
            return 0, np.zeros(0, dtype=np.int64)
        qb = _boxes(flat[q], 1e-9)
        near = self.index[_geom.boxes_overlapping(qb, self.boxes, self.cell)]
        near = near[~inside[near]]
        ctx = np.flatnonzero(~q)
        if len(ctx):
            ctx = ctx[_geom.boxes_overlapping(qb, _boxes(flat[ctx], 1e-9), self.cell)]
        qi = np.flatnonzero(q)
        cub = np.concatenate([self.bz[near], flat[ctx], flat[qi]])
        own = np.concatenate([np.full(len(near) + len(ctx), -1, dtype=np.int64), run_id[qi]])
        order = np.argsort(np.concatenate([near.astype(np.float64), key[ctx], key[qi]]), kind="stable")
        return _local_crossings(np.ascontiguousarray(cub[order]), own[order])


def _assemble(bz, km, vkey, closed, runs, flat, run_id, kp):
    """The chain with each run replaced by its pieces: cubics, sampled curvature, vertex keys."""
    outside = ~_inside_mask(runs, len(bz))
    key = np.concatenate([np.flatnonzero(outside), runs[run_id, 0]])
    order = np.argsort(key, kind="stable")
    out = np.ascontiguousarray(np.concatenate([bz[outside], flat])[order])
    kms = np.concatenate([km[outside], kp])[order]
    vk = None if vkey is None else np.concatenate([vkey[outside], vkey[runs[run_id, 0]]])[order]
    out[1:, 0] = out[:-1, 3]
    if closed:
        out[-1, 3] = out[0, 0]
    return out, kms, vk


def _run_table(cache, runs, bz, closed, r, poly, pcell, verts, vkey, bounds):
    """Per run: end poses, Dubins word lengths (R, 6), deviations (R, 6), the box its words could reach
    and which words leave ``bounds``; runs already in ``cache`` (by their cubic range) are not
    computed again."""
    new = [i for i, (s, e) in enumerate(runs) if (int(s), int(e)) not in cache]
    if new:
        sub = runs[new]
        p0, th0, p1, th1 = _poses(bz, sub, closed)
        lengths = _dubins.word_lengths(p0, th0, p1, th1, r)
        vv, vrun = _run_vertices(sub, verts, vkey)
        dev, region, leaves = _candidate_deviation(p0, th0, p1, th1, r, poly, pcell, verts=vv,
                                                   vrun=vrun, bounds=bounds)
        for j, (s, e) in enumerate(sub):
            cache[(int(s), int(e))] = (p0[j], th0[j], p1[j], th1[j], lengths[j], dev[j],
                                       region[j], leaves[j])
    rows = [cache[(int(s), int(e))] for s, e in runs]
    p0, th0, p1, th1, lengths, dev = (np.array([x[i] for x in rows]) for i in range(6))
    region = np.ascontiguousarray(np.array([x[6] for x in rows]) + np.array([-1, -1, 1, 1]) * 1e-9)
    leaves = np.array([x[7] for x in rows]).reshape(-1, 6)
    return p0, th0, p1, th1, lengths, dev, region, leaves


def _word_rounds(runs, table, choice, near, inside, own_cross, kappa, dmax, r, rounds, best_key, best,
                 info):
    """One level: each run tries its words in ranked order, moving on where its connection crosses the
    chain or bends too sharply, for at most ``rounds`` more rounds (only the runs that changed are
    sampled and searched again).

    Returns the best ``(unfit, crossings)`` key and configuration so far, and the level's best key, the
    runs still bad in it and their word ranks then.
    """
    p0, th0, p1, th1, lengths, dev, _region, leaves = table
    score = np.where(np.isfinite(lengths), np.maximum(dev, dmax) * 1e3 + lengths + leaves * 1e12,
                     np.inf)
    order = np.argsort(score, axis=1, kind="stable")
    n_valid = np.isfinite(lengths).sum(axis=1)
    nr = len(runs)
    lvl_key, lvl_bad, lvl_choice = (np.inf, np.inf), None, choice.copy()
    lvl_key_prev = (np.inf, np.inf)
    prev = None  # the previous round's pieces; ``step``: the runs that changed since
    step = np.zeros(0, dtype=np.int64)
    n_cross, involved = 0, np.zeros(0, dtype=np.int64)
    unfit_of = np.zeros(nr, dtype=bool)
    for it in range(rounds + 1):
        words = order[np.arange(nr), choice]
        flat, run_id, key = _build(runs, words, p0, th0, p1, th1, r)
        # Rounding-size pieces could still bend too sharply: those runs need another word (only
        # the runs that changed are sampled again).
        sel = np.arange(len(flat)) if prev is None else np.flatnonzero(np.isin(run_id, step))
        kp = sampled_curvature(flat[sel], 0.995 * kappa)
        if prev is None:
            run_k = np.zeros(nr)
        else:
            run_k[step] = 0.0
        np.maximum.at(run_k, run_id[sel], kp)
        unfit_of[:] = (run_k > kappa) | leaves[np.arange(nr), words]
        unfit = np.flatnonzero(unfit_of)
        if prev is None:
            n_cross, involved = near.crossings(flat, run_id, key, inside)
        else:
            # only the runs that changed: their pairs before and after (the rest is as it was)
            was, _ = near.crossings(*prev, inside, query=step)
            now, inv_now = near.crossings(flat, run_id, key, inside, query=step)
            n_cross += now - was
            involved = np.union1d(np.setdiff1d(involved, step), inv_now)
        prev = (flat, run_id, key)
        k = (len(unfit), max(n_cross - own_cross, 0))
        if k < best_key:
            best_key, best = k, (runs, flat, run_id, n_cross - own_cross)
        if k < lvl_key:
            lvl_key, lvl_bad = k, np.union1d(involved, unfit)
            lvl_choice = choice.copy()
        if k == (0, 0) or it == rounds or (it >= 2 and k >= lvl_key_prev):
            break
        lvl_key_prev = lvl_key
        step = np.union1d(involved, unfit)
        step = step[choice[step] + 1 < n_valid[step]]
        if not len(step):
            break
        choice[step] += 1
        info["dubins_crossing_retries"] += len(step)
    return best_key, best, lvl_bad, lvl_choice


def enforce_curvature(bz: np.ndarray, kappa: float, closed: bool, cell: float, poly: np.ndarray,
                      dmax: float, *, km: np.ndarray | None = None, rounds: int = 3,
                      extensions: int = 4, verts: np.ndarray | None = None,
                      vkey: np.ndarray | None = None, bounds: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, dict]:
    """Replace every run of cubics whose sampled curvature exceeds ``kappa`` by a Dubins connection.

    The connection joins the end poses of the run (position and the tangent of the neighbouring cubics,
    so the chain stays G1) with arcs of radius ``1.01 / kappa`` and straights, which meets the bound
    everywhere (60-degree cubic arcs stay within 0.2 % of the circle's curvature). Words are ranked by
    their deviation from the polyline (all within ``dmax`` count alike), then by length: the distance of
    their samples from the segments ``poly`` and, with ``verts`` (V, 2) and ``vkey`` (M,), that of the
    polyline vertices the run replaces from the word (``vkey``: per cubic, the vertex whose corner it
    draws, or ``i + 0.5`` on the connection from vertex ``i`` to ``i + 1``; nondecreasing). Where a
    connection crosses the chain (a pair that involves it), the runs involved first move on to their
    next word (``rounds`` times), then grow by one cubic at each end (new end poses, more room to turn;
    ``extensions`` times, growing faster each time). Crossings that the replaced cubics already had
    count as the chain's own. The configuration with the fewest such crossings is kept: the curvature
    bound always holds, a crossing may remain (counted by the caller). ``km`` (M,) is the chain's
    sampled curvature when known (else :func:`sampled_curvature`). Returns the chain, its sampled
    curvature (M',), its ``vkey`` (M',) when given (a connection's pieces take the key of the run's
    first cubic) and counters. With ``bounds`` (xmin, ymin, xmax, ymax), cubics whose control points leave
    them are replaced too, and a word that leaves them counts as unfit (ranked after every word that
    stays inside; its run grows like one with a crossing).
    """
    m = len(bz)
    bz = np.ascontiguousarray(bz)
    if km is None:
        km = sampled_curvature(bz, 0.99 * kappa)
    over = (km > kappa) | (outside_by(bz, bounds) > BOUNDS_TOL)
    info = {"dubins_connections": 0, "dubins_segments_replaced": int(over.sum()),
            "dubins_crossing_retries": 0, "dubins_extensions": 0}
    runs = _runs(over)
    if not len(runs):
        return bz, km, vkey, info
    runs = _merge(runs, m, closed)
    r = 1.01 / kappa
    pcell = max(4.0 * r, 1e-3)
    bz_boxes = _boxes(bz, 1e-9)
    cache: dict[tuple[int, int], tuple] = {}  # run -> pose, word lengths and deviations
    chosen: dict[tuple[int, int], int] = {}  # run -> its word rank in the best round of its last level
    best_key, best = (np.inf, np.inf), None
    stalled = 0
    for level in range(extensions + 1):
        level_start_key = best_key
        table = _run_table(cache, runs, bz, closed, r, poly, pcell, verts, vkey, bounds)
        # a run that did not change keeps the word it ended the last level with
        choice = np.array([chosen.get((int(s), int(e)), 0) for s, e in runs], dtype=np.int64)
        inside = _inside_mask(runs, m)
        near = _Near(bz, bz_boxes, table[6], inside, cell)
        # the crossings the replaced cubics had already are the chain's own
        rid = np.flatnonzero(inside)
        run_of = np.searchsorted(runs[:, 0], rid, side="right") - 1
        own_cross, _ = near.crossings(bz[rid], run_of, rid.astype(np.float64), inside)
        best_key, best, lvl_bad, lvl_choice = _word_rounds(
            runs, table, choice, near, inside, own_cross, kappa, dmax, r, rounds, best_key, best, info)
        chosen.update({(int(s), int(e)): int(c) for (s, e), c in zip(runs, lvl_choice, strict=True)})
        stalled = stalled + 1 if best_key >= level_start_key else 0
        if (best_key == (0, 0) or lvl_bad is None or not len(lvl_bad) or level == extensions
                or stalled >= 2):
            break
        # the runs still bad grow by cubics at both ends (new end poses, more room to turn)
        grown = runs.copy()
        grow = 1 + level // 2
        grown[lvl_bad, 0] = np.maximum(grown[lvl_bad, 0] - grow, 0)
        grown[lvl_bad, 1] = np.minimum(grown[lvl_bad, 1] + grow, m)
        runs = _merge(grown, m, closed)
        info["dubins_extensions"] += len(lvl_bad)
    best_runs, flat, run_id, delta = best
    best_out, best_km, best_vk = _assemble(bz, km, vkey, closed, best_runs, flat, run_id,
                                           sampled_curvature(flat, 0.995 * kappa))
    # every pair that changed involves a replaced cubic or a new piece, all counted locally
    info["crossings_delta"] = int(delta)
    info["dubins_connections"] = len(best_runs)
    return best_out, best_km, best_vk, info
