"""Numba kernels of the exact box-constrained QP solver used by :mod:`model.fit`.

Kept apart so that importing :mod:`model` does not import numba; compiled once, then cached.
"""

import numba
import numpy as np



@numba.njit(cache=True, fastmath=False)
def solve_frame(h, c, e, w, tol, max_iter, chol, rhs, x, free):
    """Primal active-set method for min 1/2 e^T h e - c^T e, 0 <= e <= 1, from the feasible
    point e with working set w (-1 at 0, +1 at 1, 0 free). Returns iterations (-1: gave up)."""
    m = c.shape[0]
    scale = 0.0
    for i in range(m):
        scale = max(scale, abs(c[i]))
        for j in range(m):
            scale = max(scale, abs(h[i, j]))
    thresh = tol * scale
    for it in range(max_iter):
        nf = 0
        for i in range(m):
            if w[i] == 0:
                free[nf] = i
                nf += 1
        # minimiser over the free weights with the others fixed at their bounds
        for a in range(nf):
            i = free[a]
            s = c[i]
            for j in range(m):
                if w[j] != 0:
                    s -= h[i, j] * e[j]
            rhs[a] = s
        for a in range(nf):
            for b in range(a + 1):
                s = h[free[a], free[b]]
                for k in range(b):
                    s -= chol[a, k] * chol[b, k]
                if a == b:
                    chol[a, a] = np.sqrt(max(s, 1e-300))
                else:
                    chol[a, b] = s / chol[b, b]
        for a in range(nf):
            s = rhs[a]
            for k in range(a):
                s -= chol[a, k] * x[k]
            x[a] = s / chol[a, a]
        for a in range(nf - 1, -1, -1):
            s = x[a]
            for k in range(a + 1, nf):
                s -= chol[k, a] * x[k]
            x[a] = s / chol[a, a]
        # step towards it as far as the box allows
        alpha = 1.0
        block = -1
        side = 0
        for a in range(nf):
            i = free[a]
            d = x[a] - e[i]
            if x[a] < 0.0 and d < 0.0:
                step = -e[i] / d
                if step < alpha:
                    alpha, block, side = step, i, -1
            elif x[a] > 1.0 and d > 0.0:
                step = (1.0 - e[i]) / d
                if step < alpha:
                    alpha, block, side = step, i, 1
        for a in range(nf):
            i = free[a]
            e[i] = min(1.0, max(0.0, e[i] + alpha * (x[a] - e[i])))
        if block >= 0:
            e[block] = 0.0 if side < 0 else 1.0
            w[block] = side
            continue
        # at the minimiser of this face: release the bound with the most negative multiplier
        worst = -thresh
        release = -1
        for i in range(m):
            if w[i] != 0:
                g = -c[i]
                for j in range(m):
                    g += h[i, j] * e[j]
                lam = g if w[i] < 0 else -g
                if lam < worst:
                    worst = lam
                    release = i
        if release < 0:
            return it + 1
        w[release] = 0
    return -1

@numba.njit(cache=True, parallel=True)
def solve_blocks(h, cs, e_out, starts, e0, w0, mu, tol, max_iter):
    """Solve frames in contiguous blocks (one per thread), each warm-started in sequence."""
    m = cs.shape[1]
    nblocks = starts.shape[0] - 1
    iters = np.zeros(cs.shape[0], np.int32)
    last_w = np.zeros((nblocks, m), np.int8)
    last_e = np.zeros((nblocks, m))
    hm = h.copy()
    for i in range(m):
        hm[i, i] += mu
    for b in numba.prange(nblocks):
        e = e0[b].copy()
        w = w0[b].copy()
        chol = np.empty((m, m))
        rhs = np.empty(m)
        x = np.empty(m)
        free = np.empty(m, np.int64)
        c = np.empty(m)
        for t in range(starts[b], starts[b + 1]):
            for i in range(m):
                c[i] = cs[t, i] + mu * e[i]
            iters[t] = solve_frame(hm, c, e, w, tol, max_iter, chol, rhs, x, free)
            for i in range(m):
                e_out[t, i] = e[i]
        last_w[b] = w
        last_e[b] = e
    return iters, last_e, last_w
