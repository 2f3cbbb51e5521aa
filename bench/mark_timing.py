"""Benchmark: error of a mark's logged media time against the frame on screen (frames), for
marks posted through the event queue while a clip plays offscreen in the real app
(``study_app.desktop.timing.measure``). Prints the distribution over several runs.

    QT_QPA_PLATFORM=offscreen .venv/bin/python -m bench.mark_timing [--runs 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
from collections import Counter
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=5)
    args = p.parse_args()
    import numpy as np

    from study_app.desktop.timing import measure, write_timing_bundle

    print(f"machine: {platform.node()} ({os.cpu_count()} cores); Qt platform {os.environ['QT_QPA_PLATFORM']}")
    runs = {"logged": [], "position": []}
    with tempfile.TemporaryDirectory() as tmp:
        manifest = write_timing_bundle(Path(tmp) / "bundle")
        for k in range(args.runs):
            res = measure(manifest, Path(tmp) / f"logs{k}")
            for name, e in res.items():
                runs[name].append(e)
            e = res["logged"]
            print(f"run {k + 1}: {len(e)} marks, logged time within one frame: {np.mean(np.abs(e) <= 1):.1%}, "
                  f"exact: {np.mean(e == 0):.1%}")
    for name, what in (("logged", "logged media time (QVideoFrame.startTime)"),
                       ("position", "QMediaPlayer.position() at the same moment")):
        e = np.concatenate(runs[name])
        dist = ", ".join(f"{d:+d}: {c}" for d, c in sorted(Counter(e.tolist()).items()))
        print(f"{what}: {len(e)} marks; error (frames): {dist}; within one frame {np.mean(np.abs(e) <= 1):.2%}")


if __name__ == "__main__":
    main()
