"""Timing helpers shared by the benchmark scripts."""

from __future__ import annotations

import time


def timings(fn, runs: int) -> list[float]:
    """Wall time of ``runs`` calls of ``fn``, in seconds."""
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out
