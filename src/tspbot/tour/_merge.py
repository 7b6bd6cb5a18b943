"""Partition crossover of two tours (after GPX, Whitley, Hains and Howe 2009), compiled.

Two good tours of the same points share most of their edges. Removing the shared edges from the
union of both tours leaves connected components, each touched by the shared edges at its *portals*.
Each tour crosses a component as a set of paths that join its portals in pairs. The child takes,
in every component of a chosen set, the other tour's paths there, and the first tour's elsewhere:
it is one Hamiltonian cycle exactly when the *portal graph* (the chosen pairings plus the shared
paths between portals) is one cycle, which is always so for a component with two portals (plain
GPX) and, for more, when both tours pair the portals alike or the neighbours chosen with it mend
the cycle. Components where the second tour is shorter are tried by decreasing gain, alone and then
with one neighbour, and kept when the portal graph stays one cycle (O(portals) a test); so the
child is never longer than the first tour, and shorter than both wherever each wins somewhere.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tspbot.errors import ParameterError

__all__ = ["partition_crossover"]


# the union-find of _construct, kept here: numba's cache of a kernel is not invalidated when a
# kernel it calls in another module changes, so compiled kernels here call only this module's own
@njit(cache=True)
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@njit(cache=True)
def _d(x, y, a, b):
    return math.sqrt((x[a] - x[b]) ** 2 + (y[a] - y[b]) ** 2)


@njit(cache=True)
def _gpx(x, y, ta, tb):
    n = ta.shape[0]
    sa = np.empty(n, np.int64)  # successor in a
    pa = np.empty(n, np.int64)
    sb = np.empty(n, np.int64)
    pb = np.empty(n, np.int64)
    for i in range(n):
        sa[ta[i]] = ta[(i + 1) % n]
        pa[ta[(i + 1) % n]] = ta[i]
        sb[tb[i]] = tb[(i + 1) % n]
        pb[tb[(i + 1) % n]] = tb[i]
    parent = np.arange(n)
    # union over the edges that only one tour has
    for u in range(n):
        v = sa[u]
        if sb[u] != v and pb[u] != v:
            ru, rv = _find(parent, u), _find(parent, v)
            if ru != rv:
                parent[ru] = rv
        v = sb[u]
        if sa[u] != v and pa[u] != v:
            ru, rv = _find(parent, u), _find(parent, v)
            if ru != rv:
                parent[ru] = rv
    label = np.empty(n, np.int64)
    for u in range(n):
        label[u] = _find(parent, u)
    cut = np.zeros(n, np.int64)  # shared edges leaving each component
    size = np.zeros(n, np.int64)
    in_a = np.zeros(n)  # length of each tour's edges inside each component
    in_b = np.zeros(n)
    for u in range(n):
        size[label[u]] += 1
        v = sa[u]
        if label[u] != label[v]:
            cut[label[u]] += 1
            cut[label[v]] += 1
        else:
            in_a[label[u]] += _d(x, y, u, v)
        v = sb[u]
        if label[u] == label[v]:
            in_b[label[u]] += _d(x, y, u, v)
    mate_a = _mates(sa, pa, label)
    mate_b = _mates(sb, pb, label)
    ext = _shared_ends(sa, pa, label, size, mate_a)
    take_b = np.zeros(n, np.uint8)
    gain, parts = _choose(label, size, in_a - in_b, mate_a, mate_b, ext, take_b)
    if parts == 0:
        return ta.copy(), 0.0, 0
    # the child: b's edges at nodes of the chosen components, a's elsewhere (shared at portals)
    out = np.empty(n, np.int64)
    prev = -1
    w = ta[0]
    for k in range(n):
        out[k] = w
        if take_b[label[w]]:
            nxt = sb[w] if sb[w] != prev else pb[w]
        else:
            nxt = sa[w] if sa[w] != prev else pa[w]
        prev = w
        w = nxt
    if w != ta[0]:
        return ta.copy(), 0.0, -1  # not one cycle: cannot happen; a guard, tested
    return out, gain, parts


@njit(cache=True)
def _choose(label, size, gain_b, mate_a, mate_b, ext, take_b):
    """Mark in ``take_b`` the components whose b paths the child takes; return (gain, count).

    Each tour's path through a component joins its portals in pairs; taking b's pairs in a set of
    components is allowed when the portal graph (the chosen pairs plus the shared paths between
    portals) stays one cycle. Components where b is shorter are tried by decreasing gain, alone
    and then together with one neighbour (a component a shared path joins them to, which may be
    longer in b if the two gain together), until a pass changes nothing.
    """
    n = label.shape[0]
    portals = np.flatnonzero(mate_a >= 0)
    n_portals = portals.shape[0]
    # the portals of every component, contiguous (CSR over component labels)
    by_comp = portals[np.argsort(label[portals], kind="mergesort")]
    first = np.full(n + 1, 0, np.int64)
    for p in by_comp:
        first[label[p] + 1] += 1
    for c in range(n):
        first[c + 1] += first[c]
    order = np.argsort(-gain_b, kind="mergesort")
    gain = 0.0
    parts = 0
    changed = True
    while changed:
        changed = False
        for c in order:
            gc = gain_b[c]
            if gc <= 1e-9:
                break
            if take_b[c] or size[c] < 3:
                continue
            take_b[c] = 1
            if _one_cycle(label, take_b, mate_a, mate_b, ext, portals, n_portals):
                gain += gc
                parts += 1
                changed = True
                continue
            best_d = -1
            best_g = 0.0
            for k in range(first[c], first[c + 1]):
                d = label[ext[by_comp[k]]]
                if d == c or take_b[d] or size[d] < 3 or gc + gain_b[d] <= best_g:
                    continue
                take_b[d] = 1
                if _one_cycle(label, take_b, mate_a, mate_b, ext, portals, n_portals):
                    best_d = d
                    best_g = gc + gain_b[d]
                take_b[d] = 0
            if best_d >= 0:
                take_b[best_d] = 1
                gain += best_g
                parts += 2
                changed = True
            else:
                take_b[c] = 0
    return gain, parts


@njit(cache=True)
def _shared_ends(succ, pred, label, size, mate):
    """For every portal, the portal at the far end of the shared path that leaves it (-1 else)."""
    n = succ.shape[0]
    ext = np.full(n, -1, np.int64)
    for p in range(n):
        if mate[p] < 0:
            continue
        c = label[p]
        w = succ[p] if label[succ[p]] != c else pred[p]
        prev = p
        while size[label[w]] == 1:  # nodes that only shared edges touch
            nxt = succ[w] if succ[w] != prev else pred[w]
            prev = w
            w = nxt
        ext[p] = w
    return ext


@njit(cache=True)
def _one_cycle(label, take_b, mate_a, mate_b, ext, portals, n_portals):
    """Whether the chosen pairs and the shared paths join every portal into one cycle."""
    if n_portals == 0:
        return True
    start = portals[0]
    p = start
    seen = 0
    while True:
        q = mate_b[p] if take_b[label[p]] else mate_a[p]
        seen += 2
        p = ext[q]
        if p == start or seen > n_portals:
            break
    return seen == n_portals


@njit(cache=True)
def _mates(succ, pred, label):
    """For every portal node (one tour edge leaving its component), the portal at the other end of
    the tour's path through the component; -1 for other nodes."""
    n = succ.shape[0]
    mate = np.full(n, -1, np.int64)
    for p in range(n):
        c = label[p]
        if mate[p] >= 0:
            continue
        if label[succ[p]] != c and label[pred[p]] == c:
            prev, w = p, pred[p]
        elif label[pred[p]] != c and label[succ[p]] == c:
            prev, w = p, succ[p]
        else:
            continue
        while True:
            nxt = succ[w] if succ[w] != prev else pred[w]
            if label[nxt] != c:
                break
            prev = w
            w = nxt
        mate[p] = w
        mate[w] = p
    return mate


def partition_crossover(
    x: np.ndarray, y: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, float, int]:
    """The GPX child of tours ``a`` and ``b`` (node orders, shape (N,), int64) through ``x, y``.

    Both tours must be permutations of ``range(N)`` (not checked: the solver's own tours).
    Returns ``(child, gain, parts)``: the child tour (a new array, starting anywhere), how much
    shorter than ``a`` it is (>= 0, Euclidean), and how many components took ``b``'s paths.

    Raises
    ------
    ParameterError
        When the tours and coordinates do not all have the same length.
    """
    a = np.ascontiguousarray(a, dtype=np.int64)
    b = np.ascontiguousarray(b, dtype=np.int64)
    n = a.shape[0]
    if a.ndim != 1 or a.shape != b.shape or np.shape(x) != (n,) or np.shape(y) != (n,):
        raise ParameterError(
            f"tours and coordinates must all have shape (N,); got tours {a.shape} and {b.shape}, "
            f"coordinates {np.shape(x)} and {np.shape(y)}"
        )
    if n < 4:
        return a.copy(), 0.0, 0
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    child, gain, parts = _gpx(x, y, a, b)
    if parts < 0:  # the cycle guard tripped (not seen): hand back the first tour unchanged
        return a.copy(), 0.0, 0
    return child, float(gain), int(parts)
