"""Benchmark: how rendering scales with worker processes and rasteriser threads. Renders the
same real clip (the ICT rig driven by FACEGOOD take 1114_2_01, 640x480, the pipeline's look)
four ways, in turn, several times, each in a fresh process with a :class:`~stimuli.rendering.render.RenderPool`
started once and warmed up (as a build keeps it for all its clips; the start-up is timed apart),
and measures the steady state's wall time and the CPU time of every process involved (from
``/proc``, over that phase only):

- one process, Mesa llvmpipe with 2 rasteriser threads (``workers = 1``);
- one process, 1 rasteriser thread;
- two worker processes, 1 rasteriser thread each (``workers = 2``, the default, as the pool sets them);
- two worker processes, 2 threads each.

It also measures the machine itself: the same pure-Python loop, and the same numpy loop, in one
process and in two processes at once (the speed-up two cores give to work that does not share
anything), and splits one frame's time into its stages (rig, normals, upload, the scene at 1x
and at 1.5x, readback and the box filter) with one rasteriser thread.

    .venv/bin/python -m bench.render_scaling [--frames 60] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import os, sys, time, resource, json
os.environ["PYOPENGL_PLATFORM"] = "egl"
os.environ["LP_NUM_THREADS"] = sys.argv[2]
from model import load_rig
from bench.render_speed import weights_for
from stimuli.rendering.render import RenderPool, RenderSettings

def cpu_of(pids):  # seconds of CPU (user + system) of these processes so far, from /proc
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick
    return total

def main():
    rig = load_rig()
    workers, frames = int(sys.argv[1]), int(sys.argv[3])
    w, poses = weights_for(rig, frames + 16)
    st = RenderSettings(width=640, height=480, workers=workers)
    t0 = time.perf_counter()
    with RenderPool(rig, st) as pool:  # started once, as a build starts it for all its clips
        for _ in pool.frames(w[:16], poses[:16]):  # start-up: contexts, shaders, a first chunk each
            pass
        startup = time.perf_counter() - t0
        pids = [os.getpid()] + (list(pool._pool._processes) if pool._pool is not None else [])
        t, c = time.perf_counter(), cpu_of(pids)
        n = sum(1 for _ in pool.frames(w[16:], poses[16:]))
        wall, cpu = time.perf_counter() - t, cpu_of(pids) - c
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(json.dumps({"frames": n, "wall": wall, "cpu": cpu, "startup": startup,
                      "peak_mb": (own.ru_maxrss + (workers * kids.ru_maxrss if workers > 1 else 0)) / 1024}))

if __name__ == "__main__":
    main()
"""


def _child(workers: int, lp: int, frames: int) -> dict:
    import json

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:  # spawned workers re-import it
        f.write(CHILD)
    try:
        out = subprocess.run([sys.executable, f.name, str(workers), str(lp), str(frames)], capture_output=True,
                             text=True, env=env, cwd=ROOT, check=True, timeout=1800)
    finally:
        os.unlink(f.name)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _py_loop(n: int) -> float:
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i * i % 7
    return time.perf_counter() - t


def _np_loop(n: int) -> float:
    import numpy as np

    a = np.random.default_rng(0).random((400, 400))
    t = time.perf_counter()
    for _ in range(n):
        a = np.sin(a) * 1.0001
    return time.perf_counter() - t


def machine_scaling(runs: int) -> dict[str, float]:
    """Speed-up of two processes over one on independent work (2.0: two full cores)."""
    import multiprocessing as mp

    out = {}
    with mp.get_context("spawn").Pool(2) as pool:
        for name, f, n in (("pure Python", _py_loop, 4_000_000), ("numpy", _np_loop, 200)):
            ratios = []
            for _ in range(runs):
                one = f(n)
                t = time.perf_counter()
                pool.map(f, [n, n])
                ratios.append(2 * one / (time.perf_counter() - t))
            out[name] = statistics.median(ratios)
    return out


def stages(frames: int) -> dict[str, float]:
    """Milliseconds per frame of each stage, one rasteriser thread (this process)."""
    os.environ["LP_NUM_THREADS"] = "1"
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from model import load_rig
    from stimuli.rendering import pyrender_adapter as adapter
    from stimuli.rendering.kernels import vertex_normals
    from stimuli.rendering.render import FaceRenderer, RenderSettings

    from .render_speed import weights_for

    rig = load_rig()
    w, poses = weights_for(rig, frames)
    out = {}

    def per_frame(fn) -> float:
        t = time.perf_counter()
        for k in range(len(w)):
            fn(k)
        return 1000 * (time.perf_counter() - t) / len(w)

    for ss in (1.0, 1.5):
        with FaceRenderer(rig, RenderSettings(width=640, height=480, workers=1, supersample=ss)) as r:
            r.render(w[0], poses[0])
            if ss == 1.0:
                out["rig (weights to vertices)"] = per_frame(lambda k: r.vertices(w[k]))
                v = r.vertices(w[0])
                out["vertex normals"] = per_frame(lambda k, v=v: vertex_normals(v, rig.faces))

                def upload(k, v=v):
                    adapter.make_current(r.renderer)
                    for prim, ids, data in r._parts:
                        data[:, 0:3] = v[ids]
                        adapter.upload_vertices(prim, data)
                out["vertex upload"] = per_frame(upload)
            out[f"scene, drawn and read back at {ss:g}x"] = per_frame(lambda k: r._render_scene())
            if r._downsample is not None:
                gl = r._render_scene()
                out[f"box filter from {ss:g}x"] = per_frame(lambda k, gl=gl: r._downsample(gl, flip=True))
            out[f"whole frame at {ss:g}x"] = per_frame(lambda k: r.render(w[k], poses[k]))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--runs", type=int, default=3)
    a = p.parse_args()
    print(f"machine: {platform.node()} ({os.cpu_count()} cores), python {platform.python_version()}; "
          f"{a.frames} frames at 640x480 per run, {a.runs} runs, medians")
    for name, ratio in machine_scaling(a.runs).items():
        print(f"two processes against one, {name}: {ratio:.2f}x", flush=True)
    layouts = [(1, 2), (1, 1), (2, 1), (2, 2)]
    res: dict[tuple[int, int], list[dict]] = {k: [] for k in layouts}
    for _ in range(a.runs):
        for workers, lp in layouts:
            res[(workers, lp)].append(_child(workers, lp, a.frames))
    for (workers, lp), runs in res.items():
        fps = statistics.median(r["frames"] / r["wall"] for r in runs)
        cpu = statistics.median(r["cpu"] / r["frames"] for r in runs)
        peak = statistics.median(r["peak_mb"] for r in runs)
        startup = statistics.median(r["startup"] for r in runs)
        print(f"{workers} process(es) x {lp} rasteriser thread(s): {fps:5.1f} frames/s, "
              f"{1000 * cpu:6.1f} ms CPU per frame (all processes), start-up {startup:.1f} s, peak RSS {peak:.0f} MB")
    for name, ms in stages(min(a.frames, 30)).items():
        print(f"stage: {name}: {ms:.1f} ms")


if __name__ == "__main__":
    main()
