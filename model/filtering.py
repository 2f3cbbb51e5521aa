"""The paper's adaptive moving-average filter for vertex captures (eqs. 1-2).

For frame i, with the k previous frames:

    d_i     = max_{l = 1..k} || t_i - t_{i-l} ||          (Frobenius norm of the whole frame's
                                                          vertex matrix, in the capture's units)
    w_j     = exp(-j * H * d_i),  j = 0..k
    t*_i    = sum_j w_j t_{i-j} / sum_j w_j

Still frames are averaged over k + 1 frames; a frame far from its predecessors (fast motion)
keeps mostly itself. The filter is causal (past raw frames only). For the first k frames only the
available predecessors enter (j, l <= i); frame 0 is returned unchanged. Defaults k = 5,
H = 0.01 as in the paper (H is per unit of the norm, so it depends on the capture's units).
"""

from __future__ import annotations

import numpy as np


def adaptive_moving_average(frames: np.ndarray, k: int = 5, h: float = 0.01, *, history: np.ndarray | None = None) -> np.ndarray:
    """Filter (frames, ...) vertex data along axis 0 (see the module docstring).

    ``history``: up to k raw frames that precede ``frames`` (for filtering a stream in chunks:
    pass the last k raw frames of the previous chunk). NaN is not allowed: fill missing vertices
    first (:func:`model.capture.fill_missing`).
    """
    if k < 0 or h < 0:
        raise ValueError(f"k and H must be >= 0, got k={k}, H={h}")
    x = np.asarray(frames)
    if np.isnan(x).any():
        raise ValueError("the filter got NaN coordinates; fill missing vertices first (model.capture.fill_missing)")
    n_hist = 0 if history is None else min(len(history), k)
    full = x if not n_hist else np.concatenate([np.asarray(history)[-n_hist:], x])
    flat = full.reshape(len(full), -1).astype(np.float64)
    n = len(flat)
    idx = np.arange(n)
    d = np.zeros(n)
    for lag in range(1, k + 1):
        if lag >= n:
            break
        norm = np.linalg.norm(flat[lag:] - flat[:-lag], axis=1)
        d[lag:] = np.maximum(d[lag:], norm)
    num = flat.copy()  # j = 0, weight 1
    den = np.ones(n)
    for j in range(1, k + 1):
        if j >= n:
            break
        w = np.where(idx >= j, np.exp(-j * h * d), 0.0)
        num[j:] += w[j:, None] * flat[:-j]
        den += w
    out = (num / den[:, None])[n_hist:]
    return out.reshape(x.shape).astype(x.dtype if np.issubdtype(x.dtype, np.floating) else np.float64)
