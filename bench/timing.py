"""Timing helpers shared by the benchmark scripts."""

from __future__ import annotations

import resource
import time
from pathlib import Path


def timings(fn, runs: int) -> list[float]:
    """Wall time of ``runs`` calls of ``fn``, in seconds."""
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def peak_rss_mb() -> float:
    """This process's peak resident memory. VmHWM belongs to the process image (ru_maxrss keeps
    the parent's peak across fork + exec, so a parent that has just written the large file would
    be counted)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
