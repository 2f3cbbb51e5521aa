"""Benchmark: LVE, MVE and FDD over a 2-minute BIWI-sized pair (23,370 vertices, 3,000 frames at
25 fps: 0.84 GB each as float32), read memory-mapped from .npy files and streamed in chunks
(analysis.metrics.vertex.metrics), side by side in one process with a per-frame loop of the same
definitions (the baseline). Prints medians, the ratio and each one's peak memory (the process's
anonymous resident memory over the run, sampled every 10 ms). Targets: <= 5 s and <= 1 GB.

    .venv/bin/python -m bench.metrics_speed [--runs 3] [--frames 3000] [--vertices 23370]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def _rss_mb() -> float:
    """The process's anonymous resident memory (MB): what it allocated, not the file pages of the
    memory-mapped inputs (the page cache, which the kernel reclaims)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("RssAnon:"):
                return int(line.split()[1]) / 1024
    return 0.0


def _peak(fn):
    """(seconds, peak resident MB above the start) of ``fn()``, sampling every 10 ms."""
    base, peak, done = _rss_mb(), [0.0], threading.Event()

    def watch():
        while not done.is_set():
            peak[0] = max(peak[0], _rss_mb())
            time.sleep(0.01)

    t = threading.Thread(target=watch)
    t.start()
    t0 = time.perf_counter()
    fn()
    dt = time.perf_counter() - t0
    done.set()
    t.join()
    return dt, max(peak[0], _rss_mb()) - base


def per_frame(gt, pred, tpl, lips, upper):
    """The baseline: the same definitions, one frame at a time."""
    lve = mve = 0.0
    sq_gt, sq_pred = [], []
    for t in range(len(gt)):
        x, y = np.asarray(gt[t], float), np.asarray(pred[t], float)
        e = ((x - y) ** 2).sum(axis=1)
        lve += e[lips].max()
        mve += np.sqrt(e).mean()
        sq_gt.append(((x[upper] - tpl[upper]) ** 2).sum(axis=1))
        sq_pred.append(((y[upper] - tpl[upper]) ** 2).sum(axis=1))
    fdd = np.std(sq_gt, axis=0).mean() - np.std(sq_pred, axis=0).mean()
    return lve / len(gt), mve / len(gt), fdd


def main() -> None:
    from analysis.metrics.vertex import metrics

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--frames", type=int, default=3000)
    p.add_argument("--vertices", type=int, default=23370)
    args = p.parse_args()
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        tpl = rng.normal(scale=50, size=(args.vertices, 3))
        for name, scale in (("gt", 1.0), ("pred", 1.2)):
            arr = np.lib.format.open_memmap(Path(tmp) / f"{name}.npy", "w+", np.float32,
                                            (args.frames, args.vertices * 3))
            for a in range(0, args.frames, 250):
                b = min(a + 250, args.frames)
                arr[a:b] = (tpl.reshape(1, -1) + rng.normal(scale=scale, size=(b - a, args.vertices * 3)))
            arr.flush()
            del arr
        gt = np.load(Path(tmp) / "gt.npy", mmap_mode="r").reshape(args.frames, args.vertices, 3)
        pred = np.load(Path(tmp) / "pred.npy", mmap_mode="r").reshape(args.frames, args.vertices, 3)
        lips, upper = np.arange(0, 400), np.arange(5000, 9000)
        cand, base, mem_c, mem_b = [], [], [], []
        for _ in range(args.runs):
            dt, mb = _peak(lambda: metrics(gt, pred, tpl, lips, upper))
            cand.append(dt)
            mem_c.append(mb)
            dt, mb = _peak(lambda: per_frame(gt, pred, tpl, lips, upper))
            base.append(dt)
            mem_b.append(mb)
        m = metrics(gt, pred, tpl, lips, upper)
        lve, mve, fdd = per_frame(gt, pred, tpl, lips, upper)
        agree = np.allclose([m.lve, m.mve, m.fdd], [lve, mve, fdd], rtol=1e-9)
    c, b = statistics.median(cand), statistics.median(base)
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"pair: {args.frames} frames x {args.vertices} vertices, float32 .npy memory-mapped "
          f"({args.frames * args.vertices * 12 / 1e9:.2f} GB each); runs: {args.runs}")
    print(f"streamed in chunks: median {c:.2f} s (runs {', '.join(f'{x:.2f}' for x in cand)}), "
          f"peak memory {max(mem_c):.0f} MB above the start")
    print(f"per-frame loop:     median {b:.2f} s (runs {', '.join(f'{x:.2f}' for x in base)}), "
          f"peak memory {max(mem_b):.0f} MB")
    print(f"ratio (loop / chunks): {b / c:.1f}x; figures agree: {agree}; "
          f"targets <= 5 s: {'met' if c <= 5 else 'NOT met'}, <= 1 GB: {'met' if max(mem_c) <= 1024 else 'NOT met'}")


if __name__ == "__main__":
    main()
