"""Benchmark: the exact fitter's linear terms c = D^T (v - b0), float64 sums from float32 vertices
(K = 4038 coordinates, 22 shapes padded to 24, 16,384 frames): the shipped numba kernel
(model._kernels.linear_terms, four frames per row of D, with the norms) against other loop
blockings, a transposed dot product and numpy's float64 GEMM after a float64 copy. Frames per
second, median of 7 runs, side by side in one process (issue 3: where the solver's time goes).

    .venv/bin/python bench/linear_terms_kernels.py
"""

import numba, numpy as np, time, statistics
from model._kernels import linear_terms

@numba.njit(cache=False, parallel=True, fastmath=True)
def lt_block(v, offset, basis, out, nb):
    t_count, k_count = v.shape
    mp = basis.shape[1]
    for b in numba.prange((t_count + nb - 1) // nb):
        t0 = nb * b
        n = min(nb, t_count - t0)
        acc = np.zeros((nb, mp))
        for k in range(k_count):
            o = offset[k]
            for i in range(n):
                x = np.float64(v[t0 + i, k]) - o
                for j in range(mp):
                    acc[i, j] += x * basis[k, j]
        for i in range(n):
            for j in range(mp):
                out[t0 + i, j] = acc[i, j]

@numba.njit(cache=False, parallel=True, fastmath=True)
def lt_T(v, offset, basisT, out):
    # basisT (mp, K): per frame, 24 dot products over K, vectorised along K
    t_count, k_count = v.shape
    mp = basisT.shape[0]
    for t in numba.prange(t_count):
        x = np.empty(k_count)
        for k in range(k_count):
            x[k] = np.float64(v[t, k]) - offset[k]
        for j in range(mp):
            s = 0.0
            for k in range(k_count):
                s += x[k] * basisT[j, k]
            out[t, j] = s

rng = np.random.default_rng(0)
T, K, m = 16384, 4038, 22
v = rng.normal(size=(T, K)).astype(np.float32)
off = rng.normal(size=K)
basis = np.zeros((K, 24)); basis[:, :m] = rng.normal(size=(K, m))
out = np.empty((T, 24)); sq = np.empty(T)
def bench(name, fn, runs=7):
    fn()
    ts = []
    for _ in range(runs):
        t = time.perf_counter(); fn(); ts.append(time.perf_counter() - t)
    print(f"{name}: {T / statistics.median(ts):,.0f} frames/s")
bench("shipped kernel (4 frames, with norms)", lambda: linear_terms(v, off, basis, out, sq))
ref = out.copy()
for nb in (1, 2, 4, 8):
    bench(f"block {nb}", lambda: lt_block(v, off, basis, out, nb))
    assert np.allclose(out, ref)
bT = np.ascontiguousarray(basis.T)
bench("transposed dot", lambda: lt_T(v, off, bT, out)); assert np.allclose(out, ref)
b22 = np.ascontiguousarray(basis[:, :m])
bench("numpy float64 gemm", lambda: (v.astype(np.float64) - off) @ b22)
