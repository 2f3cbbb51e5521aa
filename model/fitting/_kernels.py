"""Numba kernels of the exact fitting solver used by :mod:`model.fitting.fit`.

Kept apart so that importing :mod:`model` does not import numba; compiled on first use and cached
on disk by numba.

- :func:`linear_terms`: c = D^T (v - b0) and ||v - b0||^2 per frame, accumulated in float64 from
  float32 vertices without a float64 copy of them, as tiles of dot products held in vector
  registers (four frames x four shapes, or three x three where the host has 16 registers).
- :func:`solve_blocks`: box-constrained QPs, min 1/2 e^T H e - c^T e on [0, 1]^m, one per frame,
  by block principal pivoting (Judice & Pires, "A block principal pivoting algorithm for
  large-scale strictly monotone linear complementarity problems", Computers & OR 21(5), 1994),
  with Murty's single-index rule as the backup that guarantees termination. Each frame starts
  from the previous frame's partition (and reuses its Cholesky factor when the partition has not
  changed); frames are split into contiguous blocks, one per thread.
- :func:`adaptive_filter`: the adaptive moving average of :mod:`model.fitting.filtering`, parallel over
  frames.
- :func:`remove_rigid`: R^T (v - t) per frame, for :mod:`model.fitting.align`.
"""

import numba
import numpy as np

_PRIMAL_TOL = 1e-14  # a free weight this far outside [0, 1] counts as infeasible


def _wide_registers() -> bool:
    """Whether numba compiles for 32 vector registers (x86 with AVX-512, or not x86 at all)."""
    import platform

    import llvmlite.binding as llvm

    if platform.machine().lower() not in ("x86_64", "amd64", "i386", "i686"):
        return True
    features = numba.config.CPU_FEATURES or llvm.get_host_cpu_features().flatten()
    return "+avx512f" in features.split(",")


def linear_terms(v, offset, basis_t, out, norms):
    """out[t, j] = sum_k basis_t[j, k] (v[t, k] - offset[k]), norms[t] = ||v[t] - offset||^2, in
    float64 from float32 or float64 vertices ``v`` (T, K).

    ``basis_t`` is D^T (mp, K) with zero rows up to a multiple of :data:`SHAPE_TILE` (mp); ``out``
    is (T, mp). Tiles of dot products over K, as many as the host's vector registers hold: four
    frames x four shapes with 32 registers, three x three with 16 (x86 without AVX-512)."""
    (_terms_4x4 if SHAPE_TILE == 4 else _terms_3x3)(v, offset, basis_t, out, norms)


SHAPE_TILE = 4 if _wide_registers() else 3  # shapes (and frames) per tile of linear_terms


@numba.njit(cache=True, fastmath=True, inline="always")
def _norm(v, t, offset):
    sq = 0.0
    for k in range(v.shape[1]):
        x = np.float64(v[t, k]) - offset[k]
        sq += x * x
    return sq


@numba.njit(cache=True, fastmath=True, inline="always")
def _frame_terms(v, t, offset, basis_t, out, norms):
    """One frame's linear terms and norm, one dot product at a time (the frames after the tiles)."""
    norms[t] = _norm(v, t, offset)
    for j in range(basis_t.shape[0]):
        s = 0.0
        for k in range(v.shape[1]):
            s += (np.float64(v[t, k]) - offset[k]) * basis_t[j, k]
        out[t, j] = s


@numba.njit(cache=True, parallel=True, fastmath=True)
def _terms_4x4(v, offset, basis_t, out, norms):
    """:func:`linear_terms` by sixteen dot products at a time (mp a multiple of 4)."""
    t_count, k_count = v.shape
    for b in numba.prange((t_count + 3) // 4):
        t0 = 4 * b
        if t0 + 4 > t_count:
            for t in range(t0, t_count):
                _frame_terms(v, t, offset, basis_t, out, norms)
            continue
        for i in range(4):
            norms[t0 + i] = _norm(v, t0 + i, offset)
        for j in range(0, basis_t.shape[0], 4):
            a00 = a01 = a02 = a03 = 0.0
            a10 = a11 = a12 = a13 = 0.0
            a20 = a21 = a22 = a23 = 0.0
            a30 = a31 = a32 = a33 = 0.0
            for k in range(k_count):
                o = offset[k]
                x0 = np.float64(v[t0, k]) - o
                x1 = np.float64(v[t0 + 1, k]) - o
                x2 = np.float64(v[t0 + 2, k]) - o
                x3 = np.float64(v[t0 + 3, k]) - o
                d0 = basis_t[j, k]
                d1 = basis_t[j + 1, k]
                d2 = basis_t[j + 2, k]
                d3 = basis_t[j + 3, k]
                a00 += x0 * d0
                a01 += x0 * d1
                a02 += x0 * d2
                a03 += x0 * d3
                a10 += x1 * d0
                a11 += x1 * d1
                a12 += x1 * d2
                a13 += x1 * d3
                a20 += x2 * d0
                a21 += x2 * d1
                a22 += x2 * d2
                a23 += x2 * d3
                a30 += x3 * d0
                a31 += x3 * d1
                a32 += x3 * d2
                a33 += x3 * d3
            out[t0, j], out[t0, j + 1], out[t0, j + 2], out[t0, j + 3] = a00, a01, a02, a03
            out[t0 + 1, j], out[t0 + 1, j + 1], out[t0 + 1, j + 2], out[t0 + 1, j + 3] = a10, a11, a12, a13
            out[t0 + 2, j], out[t0 + 2, j + 1], out[t0 + 2, j + 2], out[t0 + 2, j + 3] = a20, a21, a22, a23
            out[t0 + 3, j], out[t0 + 3, j + 1], out[t0 + 3, j + 2], out[t0 + 3, j + 3] = a30, a31, a32, a33


@numba.njit(cache=True, parallel=True, fastmath=True)
def _terms_3x3(v, offset, basis_t, out, norms):
    """:func:`linear_terms` by nine dot products at a time (mp a multiple of 3)."""
    t_count, k_count = v.shape
    for b in numba.prange((t_count + 2) // 3):
        t0 = 3 * b
        if t0 + 3 > t_count:
            for t in range(t0, t_count):
                _frame_terms(v, t, offset, basis_t, out, norms)
            continue
        for i in range(3):
            norms[t0 + i] = _norm(v, t0 + i, offset)
        for j in range(0, basis_t.shape[0], 3):
            a00 = a01 = a02 = 0.0
            a10 = a11 = a12 = 0.0
            a20 = a21 = a22 = 0.0
            for k in range(k_count):
                o = offset[k]
                x0 = np.float64(v[t0, k]) - o
                x1 = np.float64(v[t0 + 1, k]) - o
                x2 = np.float64(v[t0 + 2, k]) - o
                d0 = basis_t[j, k]
                d1 = basis_t[j + 1, k]
                d2 = basis_t[j + 2, k]
                a00 += x0 * d0
                a01 += x0 * d1
                a02 += x0 * d2
                a10 += x1 * d0
                a11 += x1 * d1
                a12 += x1 * d2
                a20 += x2 * d0
                a21 += x2 * d1
                a22 += x2 * d2
            out[t0, j], out[t0, j + 1], out[t0, j + 2] = a00, a01, a02
            out[t0 + 1, j], out[t0 + 1, j + 1], out[t0 + 1, j + 2] = a10, a11, a12
            out[t0 + 2, j], out[t0 + 2, j + 1], out[t0 + 2, j + 2] = a20, a21, a22


@numba.njit(cache=True)
def _factor_free(h, state, free, chol):
    """Cholesky factor of h restricted to the free weights; returns their count."""
    m = state.shape[0]
    nf = 0
    for i in range(m):
        if state[i] == 0:
            free[nf] = i
            nf += 1
    for a in range(nf):
        for b in range(a + 1):
            s = h[free[a], free[b]]
            for k in range(b):
                s -= chol[a, k] * chol[b, k]
            if a == b:
                chol[a, a] = np.sqrt(max(s, 1e-300))
            else:
                chol[a, b] = s / chol[b, b]
    return nf


@numba.njit(cache=True, inline="always")
def _solve_free(h, c, e, state, chol, free, nf, x):
    """The minimiser over the free weights (``chol`` factors their block), the others at their
    bounds, into ``e``."""
    m = c.shape[0]
    for i in range(m):
        e[i] = 1.0 if state[i] > 0 else 0.0
    for a in range(nf):
        i = free[a]
        s = c[i]
        for j in range(m):
            if state[j] > 0:
                s -= h[i, j]
        for k in range(a):
            s -= chol[a, k] * x[k]
        x[a] = s / chol[a, a]
    for a in range(nf - 1, -1, -1):
        s = x[a]
        for k in range(a + 1, nf):
            s -= chol[k, a] * x[k]
        x[a] = s / chol[a, a]
        e[free[a]] = x[a]


@numba.njit(cache=True)
def solve_frame(h, c, e, state, factored, tol, max_iter, chol, free, nf0, x, g):
    """One frame by block principal pivoting. ``state`` (-1 at 0, +1 at 1, 0 free) is the starting
    partition and is updated; ``factored`` is the partition that ``chol`` currently factors (with
    ``nf0`` free weights). ``e`` receives the solution. Returns (iterations or -1, nf)."""
    m = c.shape[0]
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(c[i]))
    for i in range(m):
        scale = max(scale, abs(h[i, i]))
    gtol = tol * scale
    best = m + 1
    chances = 3
    nf = nf0
    for it in range(max_iter):
        same = True
        for i in range(m):
            if state[i] != factored[i]:
                same = False
                break
        if not same:
            nf = _factor_free(h, state, free, chol)
            for i in range(m):
                factored[i] = state[i]
        _solve_free(h, c, e, state, chol, free, nf, x)
        # primal infeasibility (free weights outside the box), dual (bound weights whose gradient
        # points into the box)
        violations = 0
        last = -1
        for i in range(m):
            if state[i] == 0:
                bad = e[i] < -_PRIMAL_TOL or e[i] > 1.0 + _PRIMAL_TOL
            else:
                s = -c[i]
                for j in range(m):
                    s += h[i, j] * e[j]
                g[i] = s
                bad = (s < -gtol) if state[i] < 0 else (s > gtol)
            if bad:
                violations += 1
                last = i
        if violations == 0:
            for i in range(m):
                e[i] = min(1.0, max(0.0, e[i]))
            return it + 1, nf
        if violations < best:
            best = violations
            chances = 3
            full = True
        elif chances > 0:
            chances -= 1
            full = True
        else:
            full = False  # Murty's rule: exchange only the last infeasible index
        for i in range(m):
            if not full and i != last:
                continue
            if state[i] == 0:
                if e[i] < -_PRIMAL_TOL:
                    state[i] = -1
                elif e[i] > 1.0 + _PRIMAL_TOL:
                    state[i] = 1
            elif (g[i] < -gtol) if state[i] < 0 else (g[i] > gtol):
                state[i] = 0
    return -1, nf


@numba.njit(cache=True, parallel=True)
def solve_blocks(h, cs, e_out, starts, state0, e0, mu, tol, max_iter):
    """Solve the frames of ``cs`` (T, m) in contiguous blocks, one per thread, each frame starting
    from the previous frame's partition. ``mu``: temporal smoothness (+ mu ||e_t - e_{t-1}||^2);
    ``state0`` / ``e0``: partition and weights before each block's first frame."""
    m = cs.shape[1]
    nblocks = starts.shape[0] - 1
    iters = np.zeros(cs.shape[0], np.int32)
    last_state = np.zeros((nblocks, m), np.int8)
    hm = h.copy()
    for i in range(m):
        hm[i, i] += mu
    for b in numba.prange(nblocks):
        state = state0[b].copy()
        factored = np.full(m, 2, np.int8)  # nothing factored yet
        e = e0[b].copy()
        chol = np.empty((m, m))
        free = np.empty(m, np.int64)
        x = np.empty(m)
        g = np.empty(m)
        c = np.empty(m)
        nf = 0
        for t in range(starts[b], starts[b + 1]):
            for i in range(m):
                c[i] = cs[t, i] + mu * e[i]
            iters[t], nf = solve_frame(hm, c, e, state, factored, tol, max_iter, chol, free, nf, x, g)
            for i in range(m):
                e_out[t, i] = e[i]
        last_state[b] = state
    return iters, last_state


@numba.njit(cache=True, parallel=True, fastmath=True)
def adaptive_filter(x, hist, k, h, out):
    """The adaptive moving average of :mod:`model.fitting.filtering` over flattened frames ``x`` (T, K),
    with ``hist`` (H, K) the raw frames before them (H <= k); float64 sums (a float64 row of
    work space per thread), written to ``out``. Parallel over blocks of 64 frames."""
    t_count, k_count = x.shape
    n_hist = hist.shape[0]
    for b in numba.prange((t_count + 63) // 64):
        acc = np.empty(k_count)
        w = np.empty(k + 1)
        for i in range(64 * b, min(64 * b + 64, t_count)):
            avail = min(k, i + n_hist)  # predecessors that exist
            d = 0.0
            for lag in range(1, avail + 1):
                prev = x[i - lag] if i - lag >= 0 else hist[n_hist + i - lag]
                s = 0.0
                for q in range(k_count):
                    diff = np.float64(x[i, q]) - np.float64(prev[q])
                    s += diff * diff
                d = max(d, np.sqrt(s))
            den = 0.0
            for j in range(avail + 1):
                w[j] = np.exp(-j * h * d)
                den += w[j]
            w0 = w[0]
            for q in range(k_count):
                acc[q] = w0 * np.float64(x[i, q])
            for j in range(1, avail + 1):
                prev = x[i - j] if i - j >= 0 else hist[n_hist + i - j]
                wj = w[j]
                for q in range(k_count):
                    acc[q] += wj * np.float64(prev[q])
            inv = 1.0 / den
            for q in range(k_count):
                out[i, q] = acc[q] * inv


@numba.njit(cache=True, parallel=True)
def remove_rigid(v, r, t, out):
    """out[f, n] = R_f^T (v[f, n] - t_f) for vertices v (T, n, 3): undo per-frame rigid motion."""
    for f in numba.prange(v.shape[0]):
        for n in range(v.shape[1]):
            x = np.float64(v[f, n, 0]) - t[f, 0]
            y = np.float64(v[f, n, 1]) - t[f, 1]
            z = np.float64(v[f, n, 2]) - t[f, 2]
            out[f, n, 0] = r[f, 0, 0] * x + r[f, 1, 0] * y + r[f, 2, 0] * z
            out[f, n, 1] = r[f, 0, 1] * x + r[f, 1, 1] * y + r[f, 2, 1] * z
            out[f, n, 2] = r[f, 0, 2] * x + r[f, 1, 2] * y + r[f, 2, 2] * z
