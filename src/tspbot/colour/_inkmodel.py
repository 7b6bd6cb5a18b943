"""Subtractive ink model: sRGB <-> optical density, and the per-pixel bounded least-squares solver.

Model (Beer-Lambert, optical densities add)::

    reflectance_c = paper_c * prod_k T_{k,c} ** x_k        c in {R, G, B} (linear light)

so in density space ``d_c = -ln(reflectance_c / paper_c) = sum_k x_k * A_{c,k}`` with
``A_{c,k} = -ln T_{k,c}``. The per-pixel problem is then the box-constrained quadratic programme ::

    minimise 0.5 * |A x - d|^2 + 0.5 * ridge * |x|^2 + economy * sum_k |a_k| x_k   on 0 <= x <= 1

which has the same Hessian ``Q = A^T A + ridge I`` for every pixel; only the linear term changes. The tiny
ridge makes the minimiser unique when there are more pens than colour channels. The economy term weighs
each pen's coverage by the length of its density vector ``a_k``: by the triangle inequality a colour that
one pen matches costs least drawn with that pen alone (a pure-ink pixel maps to its pen, a grey to black
rather than to cyan + magenta + yellow), ties only between pens of the same hue.
"""

from __future__ import annotations

import numba
import numpy as np

#: Smallest transmittance a pen (or a target pixel) may have: optical density 2 (log10), about the
#: darkest a fineliner gets. Keeps densities finite for pure #000000 / #00ffff colours.
T_MIN = 1e-2
RIDGE = 1e-6
ECONOMY = 1e-3


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear light (IEC 61966-2-1), same shape."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(v: np.ndarray) -> np.ndarray:
    """Linear light in [0, 1] to sRGB-encoded values, same shape."""
    v = np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0)
    return np.clip(np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1.0 / 2.4) - 0.055), 0.0, 1.0)


def pen_densities(colors_rgb: np.ndarray) -> np.ndarray:
    """Natural-log optical densities of pens, shape (3, K), from their sRGB colours, shape (K, 3)."""
    t = np.clip(srgb_to_linear(np.asarray(colors_rgb, dtype=np.float64)), T_MIN, 1.0)
    return np.ascontiguousarray(-np.log(t).T)


def image_densities(rgb: np.ndarray, paper_rgb: np.ndarray) -> np.ndarray:
    """Optical density over the paper of each pixel, shape (H*W, 3), from sRGB (H, W, 3)."""
    lin = srgb_to_linear(rgb.reshape(-1, 3))
    paper = np.clip(srgb_to_linear(np.asarray(paper_rgb, dtype=np.float64)), T_MIN, 1.0)
    rel = np.clip(lin / paper, T_MIN, 1.0)  # lighter than paper -> no ink; darker than T_MIN -> clipped
    return -np.log(rel)


def reconstruct_linear(A: np.ndarray, x: np.ndarray, paper_rgb: np.ndarray) -> np.ndarray:
    """Linear reflectance (N, 3) of coverages ``x`` (N, K) of pens with densities ``A`` (3, K)."""
    paper = np.clip(srgb_to_linear(np.asarray(paper_rgb, dtype=np.float64)), T_MIN, 1.0)
    return paper[None, :] * np.exp(-(x @ A.T))


def qp_terms(A: np.ndarray, d: np.ndarray, *, ridge: float = RIDGE,
             economy: float = ECONOMY) -> tuple[np.ndarray, np.ndarray]:
    """Hessian ``Q`` (K, K) and per-pixel linear terms ``b`` (N, K) of the coverage problem."""
    K = A.shape[1]
    Q = A.T @ A + ridge * np.eye(K)
    b = d @ A - economy * np.linalg.norm(A, axis=0)
    return np.ascontiguousarray(Q), np.ascontiguousarray(b)


# --- compiled kernel: primal active-set method, one small problem per pixel ---------------------------


@numba.njit(cache=True, nogil=True)
def _solve_one(Q, b, x, state, z, L, rhs, idx, warm):
    """Minimise 0.5 x'Qx - b'x on the box [0, 1]^K, in place on ``x``; return iterations used.

    ``state[i]``: 0 free, 1 at the lower bound, 2 at the upper bound. Starts from x = 0 (all at the
    lower bound) or, with ``warm``, from the ``x``/``state`` passed in (the previous pixel's answer,
    usually one or two steps from this one's); either is feasible, and x stays feasible throughout.
    """
    K = Q.shape[0]
    if not warm:
        for i in range(K):
            x[i] = 0.0
            state[i] = 1
    tol = 1e-12
    it = 0
    max_it = 6 * K + 20
    while it < max_it:
        it += 1
        # free-variable subproblem: Q_FF z_F = b_F - Q_FB x_B
        nf = 0
        for i in range(K):
            if state[i] == 0:
                idx[nf] = i
                nf += 1
        if nf > 0:
            for a in range(nf):
                ia = idx[a]
                s = b[ia]
                for j in range(K):
                    if state[j] != 0:
                        s -= Q[ia, j] * x[j]
                rhs[a] = s
            # Cholesky of Q_FF (Q is SPD, so every principal submatrix is)
            for a in range(nf):
                for c in range(a + 1):
                    s = Q[idx[a], idx[c]]
                    for e in range(c):
                        s -= L[a, e] * L[c, e]
                    if a == c:
                        L[a, a] = np.sqrt(max(s, 1e-300))
                    else:
                        L[a, c] = s / L[c, c]
            for a in range(nf):  # forward
                s = rhs[a]
                for e in range(a):
                    s -= L[a, e] * z[e]
                z[a] = s / L[a, a]
            for a in range(nf - 1, -1, -1):  # backward
                s = z[a]
                for e in range(a + 1, nf):
                    s -= L[e, a] * z[e]
                z[a] = s / L[a, a]
            # largest feasible step towards z
            alpha = 1.0
            block = -1
            for a in range(nf):
                ia = idx[a]
                if z[a] < 0.0:
                    t = x[ia] / (x[ia] - z[a])
                    if t < alpha:
                        alpha = t
                        block = a
                elif z[a] > 1.0:
                    t = (1.0 - x[ia]) / (z[a] - x[ia])
                    if t < alpha:
                        alpha = t
                        block = a
            for a in range(nf):
                ia = idx[a]
                x[ia] = x[ia] + alpha * (z[a] - x[ia])
            if block >= 0:
                ib = idx[block]
                if z[block] < 0.0:
                    x[ib] = 0.0
                    state[ib] = 1
                else:
                    x[ib] = 1.0
                    state[ib] = 2
                continue
        # optimal on this working set: release the bound variable whose multiplier is most wrong
        worst = -1
        wval = tol
        for i in range(K):
            if state[i] == 0:
                continue
            g = -b[i]
            for j in range(K):
                g += Q[i, j] * x[j]
            if state[i] == 1 and -g > wval:
                wval = -g
                worst = i
            elif state[i] == 2 and g > wval:
                wval = g
                worst = i
        if worst < 0:
            break
        state[worst] = 0
    for i in range(K):
        x[i] = min(1.0, max(0.0, x[i]))
    return it


@numba.njit(cache=True, nogil=True, parallel=True)
def solve_box_qp(Q, B):
    """Coverages (N, K) minimising 0.5 x'Qx - B[n]'x on [0, 1]^K for each row of ``B`` (N, K)."""
    N, K = B.shape
    X = np.empty((N, K))
    n_chunks = 64
    chunk = (N + n_chunks - 1) // n_chunks
    for c in numba.prange(n_chunks):
        x = np.empty(K)
        state = np.empty(K, np.int64)
        z = np.empty(K)
        L = np.zeros((K, K))
        rhs = np.empty(K)
        idx = np.empty(K, np.int64)
        for n in range(c * chunk, min(N, (c + 1) * chunk)):
            _solve_one(Q, B[n], x, state, z, L, rhs, idx, n > c * chunk)
            for k in range(K):
                X[n, k] = x[k]
    return X


@numba.njit(cache=True, nogil=True, inline="always")
def _srgb_to_linear1(v):
    if v <= 0.04045:
        return v / 12.92
    return ((v + 0.055) / 1.055) ** 2.4


@numba.njit(cache=True, nogil=True, parallel=True)
def coverages_from_rgb(rgb, A, Q, weights, paper_lin):
    """Fused pipeline for an image: sRGB (N, 3) -> densities -> coverages, returned as (K, N).

    Same result as ``solve_box_qp(*qp_terms(A, image_densities(rgb, paper)))`` transposed, without the
    (N, K) temporaries: on a megapixel image memory traffic, not arithmetic, is what costs.
    ``weights`` (K,) is ``economy * |a_k|``.
    """
    N = rgb.shape[0]
    K = A.shape[1]
    X = np.empty((K, N))
    lo = np.log(T_MIN)
    n_chunks = 64
    chunk = (N + n_chunks - 1) // n_chunks
    for c in numba.prange(n_chunks):
        x = np.empty(K)
        state = np.empty(K, np.int64)
        z = np.empty(K)
        L = np.zeros((K, K))
        rhs = np.empty(K)
        idx = np.empty(K, np.int64)
        b = np.empty(K)
        d = np.empty(3)
        for n in range(c * chunk, min(N, (c + 1) * chunk)):
            for ch in range(3):
                r = _srgb_to_linear1(rgb[n, ch]) / paper_lin[ch]
                d[ch] = -max(lo, np.log(min(1.0, max(r, 1e-300))))
            for k in range(K):
                b[k] = A[0, k] * d[0] + A[1, k] * d[1] + A[2, k] * d[2] - weights[k]
            _solve_one(Q, b, x, state, z, L, rhs, idx, n > c * chunk)
            for k in range(K):
                X[k, n] = x[k]
    return X


# --- plain numpy reference (used by the tests to check the kernel) ------------------------------------


def solve_box_qp_reference(Q: np.ndarray, B: np.ndarray, *, iterations: int = 20000) -> np.ndarray:
    """Same problem as :func:`solve_box_qp`, by accelerated projected gradient (FISTA), vectorised.

    Slow to converge when ``Q`` is ill-conditioned; meant for small test instances.
    """
    N, K = B.shape
    step = 1.0 / np.linalg.eigvalsh(Q).max()
    x = np.zeros((N, K))
    y = x.copy()
    t = 1.0
    for _ in range(iterations):
        x_new = np.clip(y - step * (y @ Q - B), 0.0, 1.0)
        t_new = 0.5 * (1.0 + np.sqrt(1.0 + 4.0 * t * t))
        y = x_new + ((t - 1.0) / t_new) * (x_new - x)
        x, t = x_new, t_new
    return x
