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
from dataclasses import dataclass

from .intervals import Interval, intersect, length, shift, subtract


@dataclass(frozen=True)
class Counts:
    hits: int
    signals: int
    false_alarms: int
    noises: int


def segment_counts(marked: list[Interval], predicted: list[Interval], duration: float, *, lag: float = 0.0,
                   exclude: list[Interval] = (), segment_s: float = 1.0) -> Counts:
    u = shift(marked, -lag, 0.0, duration)
    hits = signals = fas = noises = 0
    n = int(math.ceil(duration / segment_s - 1e-9))
    for k in range(n):
        seg = subtract([(k * segment_s, min(duration, (k + 1) * segment_s))], exclude)
        scored = length(seg)
        if scored <= 0:
            continue
        p = length(intersect(seg, predicted)) / scored
        marked_seg = length(intersect(seg, u)) > 0
        if p >= 0.5:
            signals += 1
            hits += marked_seg
        elif p == 0:
            noises += 1
            fas += marked_seg
    return Counts(hits, signals, fas, noises)


@dataclass(frozen=True)
class SDT:
    d: float  # d' = z(H) - z(F)
    c: float  # criterion, -(z(H) + z(F)) / 2
    beta: float  # likelihood ratio at the criterion, phi(z(H)) / phi(z(F))
    hit_rate: float  # after the correction
    fa_rate: float


def dprime(hits: int, signals: int, false_alarms: int, noises: int, *, correction: str = "loglinear") -> SDT:
    """d', c and beta from counts; ``correction``: "loglinear" (Hautus 1995) or "none"."""
    from scipy.stats import norm

    if correction == "loglinear":
        h, f = (hits + 0.5) / (signals + 1), (false_alarms + 0.5) / (noises + 1)
    elif correction == "none":
        h, f = hits / signals, false_alarms / noises
    else:
        raise ValueError(f"unknown correction {correction!r}")
    zh, zf = norm.ppf(h), norm.ppf(f)
    return SDT(float(zh - zf), float(-(zh + zf) / 2), float(norm.pdf(zh) / norm.pdf(zf)), float(h), float(f))
