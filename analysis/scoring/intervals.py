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
    return length_normal(normalize(intervals))


def intersect(x: Iterable[Interval], y: Iterable[Interval]) -> list[Interval]:
    """x ∩ y."""
    return intersect_normal(normalize(x), normalize(y))


def length_normal(x: list[Interval]) -> float:
    """:func:`length` of a set known to be normal (any function's result here), without checking it."""
    return float(sum(b - a for a, b in x))


def intersect_normal(x: list[Interval], y: list[Interval]) -> list[Interval]:
    """:func:`intersect` of two sets known to be normal, without checking them; the result is
    normal (pieces of disjoint, non-touching intervals can neither overlap nor touch)."""
    out, i, j = [], 0, 0
    nx, ny = len(x), len(y)
    while i < nx and j < ny:
        (xa, xb), (ya, yb) = x[i], y[j]
        a, b = (xa if xa > ya else ya), (xb if xb < yb else yb)
        if a < b:
            out.append((a, b))
        if xb < yb:
            i += 1
        else:
            j += 1
    return out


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
