"""The field's objective metrics of a predicted vertex sequence against the captured one, as
CodeTalker's ``main/cal_metric.py`` and FaceDiffuser's ``evaluation/compute_objective_metrics.py``
define them (positions in the template's units; ``x_t,v``: vertex ``v`` at frame ``t``):

- **LVE** (lip vertex error): per frame the largest squared L2 error over the lip vertices,
  ``max_v |x_t,v - y_t,v|^2``, averaged over frames; ``lve_root`` is its square root, as some
  papers report it;
- **MVE** (mean vertex error): the L2 error ``|x_t,v - y_t,v|`` averaged over all vertices and
  frames;
- **FDD** (upper-face dynamics deviation): per upper-face vertex, the standard deviation over time
  (population, ``ddof = 0``) of its squared displacement from the template, ``|x_t,v - template_v|^2``;
  averaged over those vertices, for the capture minus for the prediction. Signed (a prediction
  with too little upper-face motion scores above 0); ``fdd_abs`` is its absolute value.

Sequences of unequal length are cut to the shorter, as those scripts do (:func:`metrics` says so
in its result). Everything is computed in chunks of frames, in float64, so a sequence that does
not fit in memory (a memory-mapped ``.npy``) is streamed: the standard deviations are merged
chunk by chunk (Chan, Golub and LeVeque's pairwise update), not taken from sums of squares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHUNK_FRAMES = 32  # frames per chunk: 32 x 23,370 vertices x 3 x 8 bytes = 18 MB per array


@dataclass(frozen=True)
class VertexMetrics:
    frames: int  # frames compared (the shorter sequence's)
    cut: int  # frames cut from the longer one
    lve: float
    lve_root: float
    mve: float
    fdd: float
    fdd_abs: float

    def as_dict(self) -> dict:
        return {"frames": self.frames, "cut": self.cut, "lve": self.lve, "lve_root": self.lve_root, "mve": self.mve,
                "fdd": self.fdd, "fdd_abs": self.fdd_abs}


class _RunningStd:
    """Mean and variance of each column over rows added chunk by chunk (Chan et al.'s merge)."""

    def __init__(self, width: int):
        self.n, self.mean, self.m2 = 0, np.zeros(width), np.zeros(width)

    def add(self, x: np.ndarray) -> None:
        n_b = len(x)
        if not n_b:
            return
        mean_b = x.mean(axis=0)
        m2_b = ((x - mean_b) ** 2).sum(axis=0)
        n = self.n + n_b
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (n_b / n)
        self.m2 = self.m2 + m2_b + delta ** 2 * (self.n * n_b / n)
        self.n = n

    def std(self) -> np.ndarray:
        return np.sqrt(self.m2 / self.n)


def metrics(captured: np.ndarray, predicted: np.ndarray, template: np.ndarray, lips: np.ndarray,
            upper: np.ndarray, chunk_frames: int = CHUNK_FRAMES) -> VertexMetrics:
    """LVE, MVE and FDD of ``predicted`` against ``captured`` (each (frames, V, 3); module
    docstring), over the frames both have; ``lips`` and ``upper``: vertex indices."""
    if captured.shape[1:] != predicted.shape[1:] or captured.shape[1:] != template.shape:
        raise ValueError(f"vertex counts differ: captured {captured.shape[1]}, predicted {predicted.shape[1]}, "
                         f"template {template.shape[0]}")
    n = min(len(captured), len(predicted))
    cut = max(len(captured), len(predicted)) - n
    lve_sum = mve_sum = 0.0
    gt_std, pred_std = _RunningStd(len(upper)), _RunningStd(len(upper))
    tpl = np.asarray(template, float)
    for a in range(0, n, chunk_frames):
        b = min(a + chunk_frames, n)
        x = np.asarray(captured[a:b], float)
        y = np.asarray(predicted[a:b], float)
        err = ((x - y) ** 2).sum(axis=2)  # squared L2 error per frame and vertex
        lve_sum += float(err[:, lips].max(axis=1).sum())
        mve_sum += float(np.sqrt(err).mean(axis=1).sum())
        for seq, acc in ((x, gt_std), (y, pred_std)):
            d = seq[:, upper] - tpl[upper]
            acc.add((d * d).sum(axis=2))
    fdd = float(gt_std.std().mean() - pred_std.std().mean())
    lve = lve_sum / n
    return VertexMetrics(n, cut, lve, float(np.sqrt(lve)), mve_sum / n, fdd, abs(fdd))
