"""Signal detection on 1 s segments: hit and false-alarm rates, d' and criterion c.

A clip (minus excluded zones) is cut into segments of ``segment_s`` seconds. A segment is a
*signal* segment when at least half of its scored time is predicted, a *noise* segment when none
of it is, and is left out otherwise. It is *marked* when the participant's (lag-shifted) marks
overlap it. Hit rate = marked signal segments / signal segments; false-alarm rate = marked noise
segments / noise segments. d' = z(H) - z(F) and c = -(z(H) + z(F)) / 2, with the log-linear
correction of Hautus (1995, Behavior Research Methods, Instruments & Computers 27(1), 46-51):
H = (hits + 0.5) / (signals + 1), F = (false alarms + 0.5) / (noises + 1), which keeps rates of 0
and 1 finite.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from dataclasses import dataclass

import numpy as np

from analysis.scoring.intervals import Interval, intersect, intersect_normal, shift, subtract


@dataclass(frozen=True)
class Counts:
    hits: int
    signals: int
    false_alarms: int
    noises: int


def coverage(intervals: list[Interval], t) -> np.ndarray:
    """Seconds of the normal set ``intervals`` inside [-inf, t) for each time in ``t`` (vectorised)."""
    t = np.asarray(t, float)
    if not intervals:
        return np.zeros_like(t)
    x = np.asarray(intervals, float).ravel()  # s1 e1 s2 e2 ... (strictly increasing for a normal set)
    steps = np.diff(x)
    steps[1::2] = 0.0  # flat between intervals
    y = np.concatenate([[0.0], np.cumsum(steps)])
    return np.interp(t, x, y, left=0.0, right=y[-1])


def segment_counts(marked: list[Interval], predicted: list[Interval], duration: float, *, lag: float = 0.0,
                   exclude: list[Interval] = (), segment_s: float = 1.0) -> Counts:
    """Signal/noise segment counts and how many of each are marked (the rule is in the module docstring)."""
    return Segments.of(predicted, duration, exclude, segment_s).counts(shift(marked, -lag, 0.0, duration))


@dataclass(frozen=True)
class Segments:
    """The segments of one clip version (prepared once per version, then :meth:`counts` per
    participant): the scored time (a normal set, seconds), the segment edges (s) and which
    segments are signal and which noise."""

    scored: list[Interval]
    edges: list[float]
    signal: list[bool]  # per segment
    noise: list[bool]

    @classmethod
    def of(cls, predicted: list[Interval], duration: float, exclude: list[Interval] = (),
           segment_s: float = 1.0) -> Segments:
        scored = subtract([(0.0, duration)], exclude)
        p = intersect(predicted, scored)
        n = int(math.ceil(duration / segment_s - 1e-9))
        edges = np.minimum(np.arange(n + 1) * segment_s, duration)
        seg_scored, seg_p = (np.diff(coverage(s, edges)) for s in (scored, p))
        ok = seg_scored > 0
        frac = np.divide(seg_p, seg_scored, out=np.zeros_like(seg_p), where=ok)
        return cls(scored, edges.tolist(), (ok & (frac >= 0.5)).tolist(), (ok & (seg_p == 0)).tolist())

    def counts(self, u: list[Interval]) -> Counts:
        """Counts for the marks U (lag-shifted, within the clip, a normal set). A segment
        [e_i, e_i+1) is marked when a piece (a, b) of U within the scored time overlaps it:
        a < e_i+1 and e_i < b."""
        edges, marked, n = self.edges, set(), len(self.signal)
        for a, b in intersect_normal(u, self.scored):  # past the last edge (within 1e-9 segments): none
            marked.update(range(bisect_right(edges, a) - 1, min(bisect_left(edges, b), n)))
        hits = sum(1 for i in marked if self.signal[i])
        false_alarms = sum(1 for i in marked if self.noise[i])
        return Counts(hits, sum(self.signal), false_alarms, sum(self.noise))


@dataclass(frozen=True)
class SDT:
    d: float  # d' = z(H) - z(F)
    c: float  # criterion, -(z(H) + z(F)) / 2
    beta: float  # likelihood ratio at the criterion, phi(z(H)) / phi(z(F))
    hit_rate: float  # after the correction
    fa_rate: float


def dprime(hits: int, signals: int, false_alarms: int, noises: int, *, correction: str = "loglinear") -> SDT:
    """d', c and beta from counts; ``correction``: "loglinear" (Hautus 1995) or "none"."""
    d, c, beta, h, f = _sdt(hits, signals, false_alarms, noises, correction)
    return SDT(float(d), float(c), float(beta), float(h), float(f))


def dprimes(hits, signals, false_alarms, noises, *, correction: str = "loglinear") -> tuple[np.ndarray, np.ndarray]:
    """(d', c) as arrays, for arrays of counts (:func:`dprime` elementwise, in one call)."""
    d, c, *_ = _sdt(*(np.asarray(x, float) for x in (hits, signals, false_alarms, noises)), correction)
    return np.asarray(d, float), np.asarray(c, float)


def _sdt(hits, signals, false_alarms, noises, correction: str):
    from scipy.stats import norm

    if correction == "loglinear":
        h, f = (hits + 0.5) / (signals + 1), (false_alarms + 0.5) / (noises + 1)
    elif correction == "none":
        h, f = hits / signals, false_alarms / noises
    else:
        raise ValueError(f"unknown correction {correction!r}")
    zh, zf = norm.ppf(h), norm.ppf(f)
    return zh - zf, -(zh + zf) / 2, norm.pdf(zh) / norm.pdf(zf), h, f
