"""Candidate neighbour lists and the greedy-edge starting tour.

Candidates are the union of the Delaunay neighbours (which connect clusters, where plain k-nearest
lists fail) and the few nearest neighbours (which cover coincident points, that a triangulation
merges), sorted by length and cut to ``k`` per node. Memory is O(n k).

On clustered sets (:func:`auto_candidate_lists` decides from the spanning tree) the lists are the
alpha-nearest instead (:func:`alpha_candidate_lists`): cutting the Delaunay neighbours by distance
drops the long edges between clusters, which the tour needs.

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


# --- alpha-nearness candidates (issue 27) -------------------------------------------------------
#
# Helsgaun's alpha-nearness: alpha(i, j) is how much longer a minimum spanning tree gets when it is
# forced to contain the edge (i, j), i.e. d(i, j) minus the longest edge on the tree path from i to
# j. Tree edges have alpha 0, so the long edges that join clusters (which a nearest-neighbour list
# never offers) rank first for the points at cluster borders. The tree is a minimum spanning tree of
# the Delaunay + nearest-neighbour graph (the Delaunay graph contains the Euclidean MST); an
# optional subgradient ascent on node penalties pi (Held-Karp) makes the tree more tour-like first
# (degrees nearer 2), as in LKH. Only the edges of that sparse graph are rated, O(E log N).


def _sparse_edges(n, knn, indptr, indices):
    """Undirected edges (a < b) of the Delaunay + nearest-neighbour graph, each once, sorted."""
    rows = np.repeat(np.arange(n, dtype=np.int64), knn.shape[1])
    cols = knn.reshape(-1).astype(np.int64)
    if indptr.shape[0] > 1:
        rows = np.concatenate([rows, np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))])
        cols = np.concatenate([cols, indices.astype(np.int64)])
    ok = (cols >= 0) & (cols != rows)
    a = np.minimum(rows[ok], cols[ok])
    b = np.maximum(rows[ok], cols[ok])
    key = np.sort(a * n + b)  # (np.unique was 16 times slower here, numpy 2)
    if key.size:
        key = key[np.concatenate(([True], key[1:] != key[:-1]))]
    return key // n, key % n


@njit(cache=True)
def _resort(order, w):
    """Insertion sort of ``order`` by ``w`` in place: O(E + inversions), fast when the weights moved
    little since ``order`` was sorted (the ascent changes the penalties a little per iteration)."""
    for i in range(1, order.shape[0]):
        e = order[i]
        we = w[e]
        j = i - 1
        while j >= 0 and w[order[j]] > we:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = e


@njit(cache=True)
def _mst(n, ea, eb, w, order):
    """Kruskal over the given edges in ``order`` (sorted by ``w``): (parent of each node in a rooted
    forest, parent edge weight, BFS order, degree). Roots have parent -1."""
    uf = np.arange(n)
    adj_head = np.full(n, -1, np.int64)
    adj_next = np.empty(2 * n, np.int64)
    adj_to = np.empty(2 * n, np.int64)
    adj_w = np.empty(2 * n, np.float64)
    deg = np.zeros(n, np.int64)
    k = 0
    for t in range(order.shape[0]):
        e = order[t]
        a = ea[e]
        b = eb[e]
        ra = _find(uf, a)
        rb = _find(uf, b)
        if ra == rb:
            continue
        uf[ra] = rb
        adj_to[k] = b
        adj_w[k] = w[e]
        adj_next[k] = adj_head[a]
        adj_head[a] = k
        k += 1
        adj_to[k] = a
        adj_w[k] = w[e]
        adj_next[k] = adj_head[b]
        adj_head[b] = k
        k += 1
        deg[a] += 1
        deg[b] += 1
    parent = np.full(n, -1, np.int64)
    pw = np.zeros(n, np.float64)
    bfs = np.empty(n, np.int64)
    seen = np.zeros(n, np.uint8)
    h = 0
    tail = 0
    for r in range(n):
        if seen[r]:
            continue
        seen[r] = 1
        bfs[tail] = r
        tail += 1
        while h < tail:
            v = bfs[h]
            h += 1
            p = adj_head[v]
            while p >= 0:
                u = adj_to[p]
                if not seen[u]:
                    seen[u] = 1
                    parent[u] = v
                    pw[u] = adj_w[p]
                    bfs[tail] = u
                    tail += 1
                p = adj_next[p]
    return parent, pw, bfs, deg


@njit(cache=True)
def _edge_weights(x, y, ea, eb, pi):
    m = ea.shape[0]
    w = np.empty(m, np.float64)
    for e in range(m):
        a = ea[e]
        b = eb[e]
        dx = x[a] - x[b]
        dy = y[a] - y[b]
        w[e] = math.sqrt(dx * dx + dy * dy) + pi[a] + pi[b]
    return w


@njit(cache=True)
def _tree_degrees(n, ea, eb, w, order, uf, deg, tw):
    """Kruskal over the edges in ``order``: fills ``deg`` with the tree degrees and ``tw`` (when it
    has ``n`` entries) with the weights of the tree edges, in joining order (``uf`` is scratch);
    returns the tree's weight."""
    for v in range(n):
        uf[v] = v
        deg[v] = 0
    total = 0.0
    joined = 0
    for t in range(order.shape[0]):
        e = order[t]
        a = ea[e]
        b = eb[e]
        ra = _find(uf, a)
        rb = _find(uf, b)
        if ra == rb:
            continue
        uf[ra] = rb
        deg[a] += 1
        deg[b] += 1
        total += w[e]
        if tw.shape[0] == n:
            tw[joined] = w[e]
        joined += 1
        if joined == n - 1:
            break
    return total


def _ascent(x, y, ea, eb, iterations):
    """A short Held-Karp subgradient ascent on node penalties pi over the sparse graph: the minimum
    spanning tree of d(i, j) + pi_i + pi_j is pushed towards degree 2 everywhere (more tour-like),
    with the mixed direction (0.7 / 0.3) and geometric step decrease of Helsgaun's LKH. Returns the
    pi of the best lower bound seen (zeros for ``iterations`` 0).

    The loop is numpy (its argsort is about 2.5 times numba's on 65k edges) around a compiled
    Kruskal pass: about 8 ms per iteration for 20k points."""
    n = x.shape[0]
    m = ea.shape[0]
    pi = np.zeros(n, np.float64)
    if iterations <= 0 or m == 0:
        return pi
    dist = np.hypot(x[ea] - x[eb], y[ea] - y[eb])
    uf = np.empty(n, np.int64)
    deg = np.zeros(n, np.int64)
    no_weights = np.zeros(0, np.float64)
    best_pi = pi.copy()
    best_bound = -np.inf
    last_g = np.zeros(n, np.float64)
    step = 0.0
    for it in range(iterations):
        w = dist + pi[ea] + pi[eb] if it > 0 else dist
        order = np.argsort(w)
        tree = _tree_degrees(n, ea, eb, w, order, uf, deg, no_weights)
        if it == 0:
            # step: a tenth of the mean tree edge, shrinking geometrically
            step = 0.1 * tree / max(n - 1, 1)
        bound = tree - 2.0 * pi.sum()
        if bound > best_bound:
            best_bound = bound
            best_pi[:] = pi
        g = deg - 2.0
        if not g.any():
            break
        pi += step * (0.7 * g + 0.3 * last_g)
        last_g = g
        step *= 0.93
    return best_pi


@njit(cache=True)
def _alpha_rank(x, y, ea, eb, pi, k, n_nearest_keep, knn):
    """For every node the ``k`` incident sparse-graph edges of least alpha (ties by distance), then
    sorted by distance; the ``n_nearest_keep`` nearest neighbours are always kept."""
    n = x.shape[0]
    m = ea.shape[0]
    w = _edge_weights(x, y, ea, eb, pi)
    parent, pw, bfs, _ = _mst(n, ea, eb, w, np.argsort(w, kind="mergesort"))
    # binary lifting: up[j, v] is the 2^j-th ancestor, mx[j, v] the heaviest edge on the way
    levels = 1
    while (1 << levels) < n:
        levels += 1
    depth = np.zeros(n, np.int64)
    up = np.empty((levels, n), np.int64)
    mx = np.zeros((levels, n), np.float64)
    for t in range(n):
        v = bfs[t]
        p = parent[v]
        if p >= 0:
            depth[v] = depth[p] + 1
            up[0, v] = p
            mx[0, v] = pw[v]
        else:
            up[0, v] = v
            mx[0, v] = 0.0
    for j in range(1, levels):
        for v in range(n):
            mid = up[j - 1, v]
            up[j, v] = up[j - 1, mid]
            mx[j, v] = max(mx[j - 1, v], mx[j - 1, mid])
    alpha = np.empty(m, np.float64)
    for e in range(m):
        a = ea[e]
        b = eb[e]
        heavy = 0.0
        if depth[a] < depth[b]:
            a, b = b, a
        diff = depth[a] - depth[b]
        j = 0
        while diff > 0:
            if diff & 1:
                heavy = max(heavy, mx[j, a])
                a = up[j, a]
            diff >>= 1
            j += 1
        if a != b:
            for j in range(levels - 1, -1, -1):
                if up[j, a] != up[j, b]:
                    heavy = max(heavy, mx[j, a], mx[j, b])
                    a = up[j, a]
                    b = up[j, b]
            # different trees of a forest: alpha undefined, rank last
            heavy = np.inf if up[0, a] != up[0, b] else max(heavy, mx[0, a], mx[0, b])
        alpha[e] = w[e] - heavy if heavy < np.inf else np.inf
    # incident edge lists (CSR)
    cnt = np.zeros(n + 1, np.int64)
    for e in range(m):
        cnt[ea[e] + 1] += 1
        cnt[eb[e] + 1] += 1
    ptr = np.cumsum(cnt)
    fill = ptr[:-1].copy()
    other = np.empty(2 * m, np.int64)
    eid = np.empty(2 * m, np.int64)
    for e in range(m):
        other[fill[ea[e]]] = eb[e]
        eid[fill[ea[e]]] = e
        fill[ea[e]] += 1
        other[fill[eb[e]]] = ea[e]
        eid[fill[eb[e]]] = e
        fill[eb[e]] += 1
    out = np.full((n, k), -1, np.int32)
    for i in range(n):
        s = ptr[i]
        c = ptr[i + 1] - s
        if c == 0:
            continue
        key_a = np.empty(c, np.float64)
        key_d = np.empty(c, np.float64)
        nodes = np.empty(c, np.int64)
        for q in range(c):
            u = other[s + q]
            nodes[q] = u
            dx = x[u] - x[i]
            dy = y[u] - y[i]
            key_d[q] = math.sqrt(dx * dx + dy * dy)
            key_a[q] = alpha[eid[s + q]]
        chosen = np.zeros(c, np.uint8)
        taken = 0
        # the nearest few first (they carry most tour edges and all coincident points)
        for j in range(min(n_nearest_keep, knn.shape[1])):
            u = knn[i, j]
            if u < 0:
                break
            for q in range(c):
                if nodes[q] == u and chosen[q] == 0 and taken < k:
                    chosen[q] = 1
                    taken += 1
                    break
        # then by alpha, ties by distance (two stable sorts)
        o1 = np.argsort(key_d, kind="mergesort")
        o2 = np.argsort(key_a[o1], kind="mergesort")
        for q in range(c):
            if taken >= k:
                break
            e = o1[o2[q]]
            if chosen[e] == 0:
                chosen[e] = 1
                taken += 1
        sel_d = np.empty(taken, np.float64)
        sel_n = np.empty(taken, np.int64)
        t = 0
        for q in range(c):
            if chosen[q]:
                sel_d[t] = key_d[q]
                sel_n[t] = nodes[q]
                t += 1
        o = np.argsort(sel_d, kind="mergesort")
        for q in range(taken):
            out[i, q] = sel_n[o[q]]
    return out


def long_edge_share(
    x: np.ndarray, y: np.ndarray, ea: np.ndarray, eb: np.ndarray, factor: float = 10.0
) -> float:
    """Share of the minimum spanning tree's length in edges longer than ``factor`` times its median
    edge (the tree of the sparse graph ``ea``-``eb``, which holds the Euclidean one when it holds
    the Delaunay edges): about 0.18 for tight Gaussian blobs, 0.03 for wider ones, at most 0.001
    for stipples, TSPLIB cities and VLSI grids. The solver reads it as a sign of clusters."""
    n = x.shape[0]
    if ea.shape[0] == 0:
        return 0.0
    w = np.hypot(x[ea] - x[eb], y[ea] - y[eb])
    tw = np.zeros(n, np.float64)
    _tree_degrees(n, ea, eb, w, np.argsort(w), np.empty(n, np.int64), np.zeros(n, np.int64), tw)
    e = tw[tw > 0.0]
    tot = float(e.sum())
    if e.size == 0 or tot <= 0.0:
        return 0.0
    return float(e[e > factor * np.median(e)].sum() / tot)


def _sparse_graph(points: np.ndarray, extra_nearest: int):
    n = points.shape[0]
    with ThreadPoolExecutor(max_workers=1) as pool:
        edges = pool.submit(delaunay_edges, points)
        near = nearest_neighbours(points, max(extra_nearest, 1))
        tri = delaunay_neighbours(points, edges.result())
    ea, eb = _sparse_edges(n, near, tri[0], tri[1])
    return near, tri, ea, eb


def alpha_candidate_lists(
    points: np.ndarray,
    k: int = 8,
    *,
    keep_nearest: int = 3,
    ascent: int = 30,
    extra_nearest: int = 10,
    graph=None,
) -> np.ndarray:
    """Candidate lists chosen by alpha-nearness over the Delaunay + nearest-neighbour graph.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
    k : int
        Candidates per point; the list is sorted by distance (closest first), like
        :func:`candidate_lists`, so only the set changes, not the search order within it.
    keep_nearest : int
        Nearest neighbours always kept, whatever their alpha (coincident points included).
    ascent : int
        Subgradient-ascent iterations on node penalties before rating (0: plain MST alpha).
    extra_nearest : int
        Nearest neighbours added to the Delaunay graph as rated edges.
    graph : tuple, optional
        ``(near, tri, ea, eb)`` from a previous call of the internal graph builder (reused).

    Returns
    -------
    ndarray, shape (N, k), int32, padded with -1.
    """
    n = points.shape[0]
    if n < 4:
        return candidate_lists(points, k)
    x = np.ascontiguousarray(points[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float64)
    near, tri, ea, eb = _sparse_graph(points, extra_nearest) if graph is None else graph
    if ascent > 0:
        # the ascent runs on the Delaunay + 3 nearest graph (half the edges; the nearest link the
        # coincident points that the triangulation merges), the rating on the larger one
        sa, sb = _sparse_edges(n, np.ascontiguousarray(near[:, :3]), tri[0], tri[1])
        pi = _ascent(x, y, sa, sb, int(ascent))
    else:
        pi = np.zeros(n, np.float64)
    return _alpha_rank(x, y, ea, eb, pi, int(k), int(keep_nearest), near)


def auto_candidate_lists(
    points: np.ndarray,
    k: int = 8,
    *,
    n_nearest: int = 5,
    ascent: int = 30,
    clustered: float = 0.05,
    extra_nearest: int = 10,
    keep_nearest: int = 3,
) -> tuple[np.ndarray, dict]:
    """Candidates chosen per instance: alpha-nearness (:func:`alpha_candidate_lists`) when the set
    is clustered (:func:`long_edge_share` at least ``clustered``), else exactly the Delaunay +
    nearest lists of :func:`candidate_lists`. Returns the (N, k) lists and
    ``{"kind", "long_edge_share"}``. The test costs one Kruskal pass over the Delaunay graph."""
    n = points.shape[0]
    if n < 4:
        return candidate_lists(points, k, n_nearest=n_nearest), {"kind": "delaunay"}
    x = np.ascontiguousarray(points[:, 0], dtype=np.float64)
    y = np.ascontiguousarray(points[:, 1], dtype=np.float64)
    with ThreadPoolExecutor(max_workers=1) as pool:
        edges = pool.submit(delaunay_edges, points)
        near = nearest_neighbours(points, max(n_nearest, 1))
        tri = delaunay_neighbours(points, edges.result())
    indptr, indices = tri
    if indptr.shape[0] > 1:
        # the Delaunay edges alone hold the Euclidean minimum spanning tree (coincident points,
        # merged by the triangulation, would only add zero-length edges)
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        up = indices > rows
        share = long_edge_share(x, y, rows[up], indices[up].astype(np.int64))
    else:
        share = 0.0
    info = {"long_edge_share": share}
    if share < clustered:
        info["kind"] = "delaunay"
        return merge_candidates(points, near, tri, k), info
    info["kind"] = "alpha"
    if extra_nearest > n_nearest:
        near = nearest_neighbours(points, extra_nearest)
    ea, eb = _sparse_edges(n, near, indptr, indices)
    return (
        alpha_candidate_lists(
            points, k, ascent=ascent, keep_nearest=keep_nearest, graph=(near, tri, ea, eb)
        ),
        info,
    )
