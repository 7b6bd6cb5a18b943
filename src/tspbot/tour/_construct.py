"""Candidate neighbour lists and the greedy-edge starting tour.

Candidates are the union of the Delaunay neighbours (which connect clusters, where plain k-nearest
lists fail) and the few nearest neighbours (which cover coincident points, that a triangulation
merges), sorted by length and cut to ``k`` per node. Memory is O(n k).

The triangulation comes from GEOS (shapely): at 100k points it takes 0.37-0.43 s against 0.65-1.04 s
for Qhull (scipy), and it runs without the GIL, beside the nearest-neighbour query.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import shapely
from numba import njit
from scipy.spatial import cKDTree
from shapely.errors import GEOSException


@njit(cache=True)
def _merge_candidates(x, y, knn, indptr, indices, k):
    n = x.shape[0]
    out = np.full((n, k), -1, np.int32)
    cand = np.empty(knn.shape[1] + 64, np.int64)
    dist = np.empty(knn.shape[1] + 64, np.float64)
    for i in range(n):
        m = 0
        for j in range(knn.shape[1]):
            c = knn[i, j]
            if c >= 0 and c != i and c < n:
                cand[m] = c
                m += 1
        if indptr.shape[0] > 1:
            for p in range(indptr[i], min(indptr[i + 1], indptr[i] + 64 - 1)):
                if m >= cand.shape[0]:
                    break
                c = indices[p]
                dup = False
                for q in range(m):
                    if cand[q] == c:
                        dup = True
                        break
                if not dup and c != i:
                    cand[m] = c
                    m += 1
        for q in range(m):
            dx = x[cand[q]] - x[i]
            dy = y[cand[q]] - y[i]
            dist[q] = math.sqrt(dx * dx + dy * dy)
        order = np.argsort(dist[:m], kind="mergesort")
        for q in range(min(k, m)):
            out[i, q] = cand[order[q]]
    return out


@njit(cache=True)
def _find_point(xs, ys, cx, cy):
    """Index into the (x, y)-sorted arrays of the first point equal to (cx, cy), or -1."""
    lo = 0
    hi = xs.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if xs[mid] < cx or (xs[mid] == cx and ys[mid] < cy):
            lo = mid + 1
        else:
            hi = mid
    if lo < xs.shape[0] and xs[lo] == cx and ys[lo] == cy:
        return lo
    return -1


@njit(cache=True)
def _edges_to_csr(x, y, srt, ends):
    """Map edge end coordinates (2E, 2), two rows per edge, to point ids; adjacency as CSR."""
    n = x.shape[0]
    xs = x[srt]
    ys = y[srt]
    m = ends.shape[0] // 2
    ea = np.empty(m, np.int64)
    eb = np.empty(m, np.int64)
    deg = np.zeros(n + 1, np.int64)
    for j in range(m):
        a = _find_point(xs, ys, ends[2 * j, 0], ends[2 * j, 1])
        b = _find_point(xs, ys, ends[2 * j + 1, 0], ends[2 * j + 1, 1])
        if a >= 0 and b >= 0 and a != b:
            a = srt[a]
            b = srt[b]
            deg[a + 1] += 1
            deg[b + 1] += 1
        else:
            a = b = -1  # not a point of ours (cannot happen with exact copies): skipped
        ea[j] = a
        eb[j] = b
    indptr = np.cumsum(deg)
    fill = indptr[:-1].copy()
    indices = np.empty(indptr[n], np.int64)
    for j in range(m):
        if ea[j] >= 0:
            indices[fill[ea[j]]] = eb[j]
            fill[ea[j]] += 1
            indices[fill[eb[j]]] = ea[j]
            fill[eb[j]] += 1
    return indptr, indices


def delaunay_edges(points: np.ndarray):
    """Edges of the Delaunay triangulation of ``points`` (N, 2) as a GEOS geometry.

    This is the slow part of the candidate lists, and GEOS runs it without the GIL, so it can run in
    a worker thread; :func:`delaunay_neighbours` maps it to point ids. Returns ``None`` when there
    is no triangulation (fewer than 3 points, all collinear, or GEOS refused the input).
    """
    if points.shape[0] < 3:
        return None
    try:
        edges = shapely.delaunay_triangles(shapely.multipoints(points), only_edges=True)
    except GEOSException:
        return None
    return None if edges.is_empty else edges


def delaunay_neighbours(points: np.ndarray, edges) -> tuple[np.ndarray, np.ndarray]:
    """Delaunay neighbours of every point as CSR arrays ``(indptr, indices)``.

    ``edges``: the result of :func:`delaunay_edges`; for ``None`` the arrays are empty (``indptr``
    of length 1, which the merge reads as "no triangulation"). Coincident points share one
    triangulation vertex, given to the first of them; the nearest-neighbour part of the candidate
    lists links the others.
    """
    if edges is None:
        return np.zeros(1, np.int64), np.zeros(0, np.int64)
    ends = shapely.get_coordinates(edges)
    if ends.shape[0] % 2:
        raise AssertionError("GEOS returned a Delaunay edge without two ends")
    x = np.ascontiguousarray(points[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float64)
    srt = np.lexsort((y, x)).astype(np.int64)
    return _edges_to_csr(x, y, srt, np.ascontiguousarray(ends, dtype=np.float64))


def nearest_neighbours(points: np.ndarray, m: int) -> np.ndarray:
    """The ``m`` nearest other points of every point, closest first, (N, m) int64 (-1 padded)."""
    n = points.shape[0]
    kq = min(m + 1, n)
    _, knn = cKDTree(points).query(points, k=kq)
    knn = np.asarray(knn, dtype=np.int64).reshape(n, kq)
    return _drop_self(knn, m)


@njit(cache=True)
def _drop_self(knn, m):
    # the point itself is not always first: coincident points tie at distance 0
    n = knn.shape[0]
    out = np.full((n, m), -1, np.int64)
    for i in range(n):
        c = 0
        for j in range(knn.shape[1]):
            if knn[i, j] != i and knn[i, j] < n and c < m:
                out[i, c] = knn[i, j]
                c += 1
    return out


def merge_candidates(
    points: np.ndarray, nearest: np.ndarray, delaunay: tuple[np.ndarray, np.ndarray] | None, k: int
) -> np.ndarray:
    """Candidate lists from nearest neighbours (N, m) and Delaunay CSR neighbours (or ``None``).

    Returns an (N, k) int32 array sorted by distance, padded with -1.
    """
    x = np.ascontiguousarray(points[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float64)
    indptr, indices = (
        delaunay if delaunay is not None else (np.zeros(1, np.int64), np.zeros(0, np.int64))
    )
    return _merge_candidates(x, y, np.ascontiguousarray(nearest), indptr, indices, k)


def candidate_lists(points: np.ndarray, k: int = 8, *, n_nearest: int = 5) -> np.ndarray:
    """Candidate neighbours of every point.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        Coordinates (any length unit).
    k : int
        Candidates kept per point (closest first).
    n_nearest : int
        Nearest neighbours merged with the Delaunay neighbours.

    Returns
    -------
    ndarray, shape (N, k), int32
        Candidate ids sorted by distance, padded with -1.
    """
    n = points.shape[0]
    if n < 2:
        return np.full((n, k), -1, np.int32)
    if n < 4:
        return merge_candidates(points, nearest_neighbours(points, max(n_nearest, 1)), None, k)
    with ThreadPoolExecutor(max_workers=1) as pool:
        # GEOS triangulates without the GIL while the k-d tree answers the nearest-neighbour query
        edges = pool.submit(delaunay_edges, points)
        near = nearest_neighbours(points, max(n_nearest, 1))
        tri = delaunay_neighbours(points, edges.result())
    return merge_candidates(points, near, tri, k)


@njit(cache=True)
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def greedy_fragments(x, y, neigh):
    """Greedy matching over candidate edges: shortest first, degree <= 2, no cycle.

    Returns ``adj`` (N, 2) with -1 where a fragment ends.
    """
    n = x.shape[0]
    k = neigh.shape[1]
    m = 0
    ea = np.empty(n * k, np.int64)
    eb = np.empty(n * k, np.int64)
    ed = np.empty(n * k, np.float64)
    for i in range(n):
        for j in range(k):
            c = neigh[i, j]
            if c > i:
                ea[m] = i
                eb[m] = c
                dx = x[i] - x[c]
                dy = y[i] - y[c]
                ed[m] = math.sqrt(dx * dx + dy * dy)
                m += 1
            elif c >= 0 and c < i:
                # keep (c, i) only if i is not in c's list (it was added from c's side)
                seen = False
                for jj in range(k):
                    if neigh[c, jj] == i:
                        seen = True
                        break
                if not seen:
                    ea[m] = c
                    eb[m] = i
                    dx = x[i] - x[c]
                    dy = y[i] - y[c]
                    ed[m] = math.sqrt(dx * dx + dy * dy)
                    m += 1
    order = np.argsort(ed[:m], kind="mergesort")
    adj = np.full((n, 2), -1, np.int64)
    parent = np.arange(n)
    for t in range(m):
        e = order[t]
        a = ea[e]
        b = eb[e]
        if adj[a, 1] >= 0 or adj[b, 1] >= 0:
            continue
        ra = _find(parent, a)
        rb = _find(parent, b)
        if ra == rb:
            continue
        parent[ra] = rb
        adj[a, 0 if adj[a, 0] < 0 else 1] = b
        adj[b, 0 if adj[b, 0] < 0 else 1] = a
    return adj


@njit(cache=True)
def _walk(adj, start, out, k0, frag_of, fid):
    """Append the fragment that starts at ``start`` to ``out`` from index ``k0``; return its end."""
    prev = -1
    cur = start
    k = k0
    while True:
        out[k] = cur
        frag_of[cur] = fid
        k += 1
        nxt = adj[cur, 0] if adj[cur, 0] != prev else adj[cur, 1]
        if adj[cur, 0] == prev and adj[cur, 1] == prev:
            nxt = -1
        if nxt < 0 or nxt == prev:
            break
        prev = cur
        cur = nxt
    return k


def greedy_tour(points: np.ndarray, neigh: np.ndarray) -> np.ndarray:
    """Greedy-edge tour: greedy fragments joined end to end by nearest free endpoint.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
    neigh : ndarray, shape (N, K)
        Candidate lists from :func:`candidate_lists`.

    Returns
    -------
    ndarray, shape (N,), int64
        A permutation of ``range(N)``.
    """
    n = points.shape[0]
    if n <= 3:
        return np.arange(n, dtype=np.int64)
    x = np.ascontiguousarray(points[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float64)
    adj = greedy_fragments(x, y, neigh)
    deg = (adj >= 0).sum(axis=1)
    ends = np.flatnonzero(deg < 2)
    if ends.size == 0:  # cannot happen (greedy never closes a cycle), kept for safety
        ends = np.array([0])
    out = np.empty(n, np.int64)
    frag_of = np.full(n, -1, np.int64)
    tree = cKDTree(points[ends])
    used = np.zeros(n, bool)
    k = 0
    cur_start = int(ends[0])
    fid = 0
    free_ends = int(ends.size)
    while True:
        k_old = k
        k_new = _walk(adj, cur_start, out, k, frag_of, fid)
        used[out[k:k_new]] = True
        k = k_new
        fid += 1
        if k >= n:
            break
        tail = out[k - 1]
        free_ends -= 1 if k_new - k_old == 1 else 2
        if 4 * free_ends < ends.size:
            # most endpoints are taken: rebuild the index so queries stay short
            ends = ends[~used[ends]]
            tree = cKDTree(points[ends])
        q = 8
        nxt = -1
        while nxt < 0:
            q = min(q, ends.size)
            _, idx = tree.query(points[tail], k=q)
            for j in np.atleast_1d(idx):
                cand = int(ends[j])
                if not used[cand]:
                    nxt = cand
                    break
            if nxt < 0:
                if q == ends.size:
                    raise AssertionError("greedy join found no free endpoint")
                q *= 4
        cur_start = nxt
    return out


def tie_share(x: np.ndarray, y: np.ndarray, neigh: np.ndarray) -> float:
    """Share of points whose two nearest candidates are equally far (to 1e-9 relative).

    Near 0 for stipples and cities, about two thirds on the grid-like ``pla*`` VLSI instances: the
    solver reads it as a sign of wide plateaus of equally long tours.
    """
    has2 = neigh[:, 1] >= 0 if neigh.shape[1] > 1 else np.zeros(neigh.shape[0], bool)
    if not has2.any():
        return 0.0
    i = np.flatnonzero(has2)
    a = neigh[i, 0]
    b = neigh[i, 1]
    da = np.hypot(x[a] - x[i], y[a] - y[i])
    db = np.hypot(x[b] - x[i], y[b] - y[i])
    return float(np.mean(np.abs(da - db) <= 1e-9 * np.maximum(db, 1e-300)))
