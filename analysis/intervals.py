"""Exact interval arithmetic on sets of half-open time intervals [start, end) in seconds.

A set is a list of ``(start, end)`` pairs; every function returns it *normal*: sorted, disjoint,
non-touching (touching intervals merge) and without empty intervals. No sampling: lengths are
sums of exact differences.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

Interval = tuple[float, float]


def normalize(intervals: Iterable[Interval]) -> list[Interval]:
    """The union of ``intervals`` as a normal set (pairs given backwards are turned round)."""
    items = intervals if isinstance(intervals, list) else list(intervals)
    prev = -math.inf
    for a, b in items:  # fast path: most sets arrive normal already (each function returns one)
        if not prev < a < b:
            break
        prev = b
    else:
        return [(float(a), float(b)) for a, b in items]
    out: list[list[float]] = []
    for a, b in sorted(tuple(sorted((float(a), float(b)))) for a, b in items):
        if b <= a:
            continue
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def length(intervals: Iterable[Interval]) -> float:
    """Total seconds covered."""
    return float(sum(b - a for a, b in normalize(intervals)))


def intersect(x: Iterable[Interval], y: Iterable[Interval]) -> list[Interval]:
    """x ∩ y."""
    x, y = normalize(x), normalize(y)
    out, i, j = [], 0, 0
    while i < len(x) and j < len(y):
        a, b = max(x[i][0], y[j][0]), min(x[i][1], y[j][1])
        if a < b:
            out.append((a, b))
        if x[i][1] < y[j][1]:
            i += 1
        else:
            j += 1
    return normalize(out)


def subtract(x: Iterable[Interval], y: Iterable[Interval]) -> list[Interval]:
    """x minus y."""
    out = []
    y = normalize(y)
    for a, b in normalize(x):
        cur = a
        for c, d in y:
            if d <= cur or c >= b:
                continue
            if c > cur:
                out.append((cur, c))
            cur = max(cur, d)
            if cur >= b:
                break
        if cur < b:
            out.append((cur, b))
    return normalize(out)


def clip(intervals: Iterable[Interval], lo: float, hi: float) -> list[Interval]:
    """The parts of ``intervals`` inside [lo, hi)."""
    return intersect(intervals, [(lo, hi)])


def shift(intervals: Iterable[Interval], by: float, lo: float = 0.0, hi: float | None = None) -> list[Interval]:
    """``intervals`` moved by ``by`` seconds (negative: earlier), then clipped to [lo, hi)."""
    moved = [(a + by, b + by) for a, b in intervals]
    return clip(moved, lo, float("inf") if hi is None else hi)


def complement(intervals: Iterable[Interval], lo: float, hi: float) -> list[Interval]:
    """[lo, hi) minus ``intervals``."""
    return subtract([(lo, hi)], intervals)
