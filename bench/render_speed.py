"""Benchmark: render + encode throughput (frames/s) of the stimulus pipeline vs a naive baseline,
side by side in one process, at 640x480 and 1280x720; and peak memory against clip length.

- candidate: a :class:`stimuli.rendering.render.RenderPool` of 2 worker processes (one GL context each,
  one rasteriser thread each, vertex buffers updated in place, the project's skin shader, back
  faces culled, 1.5x supersampling and the compiled box filter), streamed into
  ``stimuli.rendering.encode.write_mp4`` in the main process. The pool is started once and kept warm, as a
  build keeps it for all its clips; its start-up is timed apart;
- baseline (the issue's naive pipeline): one process, a new pyrender mesh per frame with pyrender's
  default shader and 4x MSAA, each frame written as a PNG, then the PNGs encoded;
- also the candidate with one worker (same look, no parallelism), to separate the two gains.

Targets: candidate >= 2x the baseline and >= 30 frames/s at 640x480 on 2 cores (issue 25). Memory: the
candidate's peak RSS (main process + workers) for clips of 150 and 600 frames. And what ICT's eye
layers (cornea, lacrimal fluid, eye blend, occlusion, lashes: transparent, blended) cost: one
:class:`stimuli.rendering.render.FaceRenderer` with them and one without, rendering the same frames in
turn in this process; target at most 15% more time per frame.

    .venv/bin/python -m bench.render_speed [--frames 90] [--runs 3]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def weights_for(rig, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """A real FACEGOOD weight track (take 1114_2_01) on the rig, and small head motion."""
    from model import FacegoodCorpus
    from stimuli.composition.compose import rig_weights
    from stimuli.composition.idle import synthetic_head_motion
    from stimuli.design.study import IdleParams

    take = FacegoodCorpus().load("1114_2_01")
    track = take.track.slice_frames(300, 300 + frames)
    poses = synthetic_head_motion(frames, 30.0, IdleParams(), np.random.default_rng(0))
    return rig_weights(rig, track), poses


def candidate(pool, w, poses, settings, out: Path) -> float:
    """Seconds to render and encode one clip with a started ``pool``."""
    from stimuli.rendering.encode import write_mp4

    audio = np.zeros(int(len(w) / settings.fps * 48000), np.float32)
    t = time.perf_counter()
    write_mp4(out, pool.frames(w, poses), len(w), settings.fps, audio, 48000)
    return time.perf_counter() - t


@contextlib.contextmanager
def started_pool(rig, w, poses, settings):
    """A :class:`~stimuli.rendering.render.RenderPool`, started and warmed up (a first chunk per worker
    rendered), with the seconds that took: ``with started_pool(...) as (pool, seconds)``."""
    from stimuli.rendering.render import RenderPool

    t = time.perf_counter()
    with RenderPool(rig, settings) as pool:
        n = 8 * max(1, settings.workers)
        for _ in pool.frames(w[:n], poses[:n]):
            pass
        yield pool, time.perf_counter() - t


def baseline(rig, w, poses, settings, out: Path) -> float:
    """One process; a new pyrender mesh per frame; PNGs on disk; then encoded."""
    import av
    import pyrender
    from PIL import Image

    from stimuli.rendering.render import FaceRenderer, rotation_about

    t = time.perf_counter()
    probe = FaceRenderer.__new__(FaceRenderer)  # only for the same camera and lights
    probe.rig, probe.settings = rig, settings
    from stimuli.rendering.framing import framing

    probe.framing = framing(rig, settings)
    probe.scene = pyrender.Scene(bg_color=(*settings.background, 1.0), ambient_light=(0.12, 0.12, 0.12))
    probe._add_camera_and_lights(pyrender)
    scene = probe.scene
    r = pyrender.OffscreenRenderer(settings.width, settings.height)
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=(0.7, 0.48, 0.38, 1.0), roughnessFactor=0.6)
    with tempfile.TemporaryDirectory() as tmp:
        for i, (wi, pose) in enumerate(zip(w, poses, strict=True)):
            v = rig.evaluate(wi)[rig.render.vertex]
            import trimesh

            mesh = pyrender.Mesh.from_trimesh(trimesh.Trimesh(v, rig.render.faces, process=False), material=material)
            node = scene.add(mesh, pose=rotation_about(pose, probe.framing.pivot))
            color, _ = r.render(scene)
            scene.remove_node(node)
            Image.fromarray(color).save(Path(tmp) / f"{i:06d}.png")
        with av.open(str(out), "w") as c:
            s = c.add_stream("libx264", rate=int(settings.fps))
            s.width, s.height, s.pix_fmt = settings.width, settings.height, "yuv420p"
            for i in range(len(w)):
                img = np.asarray(Image.open(Path(tmp) / f"{i:06d}.png").convert("RGB"))
                c.mux(s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
            c.mux(s.encode(None))
    from stimuli.rendering.pyrender_adapter import release

    release(r)  # not r.delete(): that ends the process's EGL display, and the 1-worker pool's context with it
    return time.perf_counter() - t


def peak_rss_mb(frames: int) -> float:
    """Peak RSS (MB) of a fresh process rendering ``frames`` frames at 640x480, workers included."""
    code = f"from bench.render_speed import _memory_child; _memory_child({frames})"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    return float(out.stdout.strip().splitlines()[-1])


def _memory_child(frames: int) -> None:
    from model import load_rig
    from stimuli.rendering.render import RenderSettings

    rig = load_rig()
    w, poses = weights_for(rig, frames)
    st = RenderSettings(width=640, height=480, workers=2)
    with started_pool(rig, w, poses, st) as (pool, _), tempfile.TemporaryDirectory() as tmp:
        candidate(pool, w, poses, st, Path(tmp) / "m.mp4")
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(f"{(own + 2 * kids) / 1024:.1f}")  # workers: two children, each at most ru_maxrss


def eye_layer_cost(rig, w, poses, settings, runs: int) -> tuple[float, float]:
    """Median seconds per frame with and without ICT's eye layers, one renderer each, taking
    turns frame by frame (so that this machine's drift falls on both alike)."""
    from stimuli.rendering.render import FaceRenderer

    times = {True: [], False: []}
    with FaceRenderer(rig, settings, eye_layers=True) as on, FaceRenderer(rig, settings, eye_layers=False) as off:
        for r in (on, off):
            r.render(w[0], poses[0])  # warm up
        for _ in range(runs):
            for wi, pose in zip(w, poses, strict=True):
                for layers, r in ((True, on), (False, off)):
                    t = time.perf_counter()
                    r.render(wi, pose)
                    times[layers].append(time.perf_counter() - t)
    return statistics.median(times[True]), statistics.median(times[False])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=90)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--sizes", default="640x480,1280x720")
    args = p.parse_args()
    from model import load_rig
    from stimuli.rendering.render import RenderSettings

    rig = load_rig()
    w, poses = weights_for(rig, args.frames)
    print(f"machine: {platform.node()} ({os.cpu_count()} cores), python {platform.python_version()}; "
          f"{args.frames} frames per run, {args.runs} runs, medians")
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes.split(","):
            width, height = map(int, size.split("x"))
            st = RenderSettings(width=width, height=height, workers=2)
            with started_pool(rig, w, poses, st) as (two, start2), \
                    started_pool(rig, w, poses, replace(st, workers=1)) as (one, start1):
                res = {"candidate (2 workers)": [], "candidate (1 worker)": [], "baseline (naive)": []}
                for _ in range(args.runs):
                    res["candidate (2 workers)"].append(candidate(two, w, poses, st, Path(tmp) / "a.mp4"))
                    res["candidate (1 worker)"].append(candidate(one, w, poses, st, Path(tmp) / "b.mp4"))
                    res["baseline (naive)"].append(baseline(rig, w, poses, st, Path(tmp) / "c.mp4"))
            fps = {k: args.frames / statistics.median(v) for k, v in res.items()}
            for k, v in fps.items():
                runs = ", ".join(f"{args.frames / x:.1f}" for x in res[k])
                print(f"{size} {k:24s} {v:6.1f} frames/s  (runs: {runs})")
            print(f"{size} start-up, once per build (warm-up chunk included): 2 workers {start2:.1f} s, "
                  f"1 worker {start1:.1f} s")
            print(f"{size} ratio candidate / baseline: {fps['candidate (2 workers)'] / fps['baseline (naive)']:.2f}x")
        for size in args.sizes.split(","):
            width, height = map(int, size.split("x"))
            with_layers, without = eye_layer_cost(rig, w, poses, RenderSettings(width=width, height=height,
                                                                                workers=1), args.runs)
            print(f"{size} eye layers: {1000 * with_layers:.1f} ms/frame with, {1000 * without:.1f} without: "
                  f"+{100 * (with_layers / without - 1):.1f}%")
    for frames in (150, 600):
        print(f"peak RSS, {frames}-frame clip at 640x480 (main + 2 workers): {peak_rss_mb(frames):.0f} MB")


if __name__ == "__main__":
    main()
