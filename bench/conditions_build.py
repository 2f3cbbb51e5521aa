"""Benchmark: a fresh build of a study with three conditions (the bundled model, the ridge
baseline, the mismatched control) against the same study with one condition (the model), in one
process, in turn: the three-condition build should take no more than the renders plus the
predictions. Same clips, versions, frames and render settings; each build into a new folder.

    .venv/bin/python -m bench.conditions_build [--runs 3] [--width 320 --height 180]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import tempfile
import time
from pathlib import Path

STUDY = """
study_id = "bench-conditions"
seed = 5
versions = 3
rig = "data:ict-facekit/FaceXModel"
model = "bundled"
{conditions}
[takes.a]
facegood = "1114_2_01"
[takes.b]
facegood = "1114_2_03"

[schedule]
count = 3
min_duration = 1.5
max_duration = 2.5
min_gap = 1.2
margin_start = 1.0
margin_end = 1.0
catch = 0

[render]
width = {width}
height = {height}
workers = 2

[[clips]]
name = "one"
take = "a"
start = 15.0
end = 42.0

[[clips]]
name = "two"
take = "b"
start = 20.0
end = 47.0
"""

ONE = ""
THREE = """
[conditions.model]
source = "model"
[conditions.ridge]
source = "ridge"
[conditions.control]
source = "mismatched"
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=180)
    a = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    from stimuli.build import build

    times: dict[str, list[float]] = {"1 condition": [], "3 conditions": []}
    stages: dict[str, dict] = {}
    frames = {}
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(a.runs):
            for name, conditions in (("1 condition", ONE), ("3 conditions", THREE)):
                folder = Path(tmp) / f"{name[0]}-{run}"
                folder.mkdir()
                study = folder / "study.toml"
                study.write_text(STUDY.format(conditions=conditions, width=a.width, height=a.height))
                t = time.perf_counter()
                report = build(study, folder / "out", progress=False, previews=False)
                times[name].append(time.perf_counter() - t)
                stages[name], frames[name] = report.seconds, report.frames_rendered
                print(f"run {run + 1}, {name}: {times[name][-1]:.1f} s ({report.frames_rendered} frames; " +
                      ", ".join(f"{k} {v:.1f} s" for k, v in report.seconds.items()) + ")")
    one, three = (statistics.median(times[k]) for k in ("1 condition", "3 conditions"))
    extra = three - one
    print(f"median build: 1 condition {one:.1f} s, 3 conditions {three:.1f} s ({three / one:.2f}x; +{extra:.1f} s); "
          f"frames rendered {frames['1 condition']} and {frames['3 conditions']}; the 3-condition build's "
          f"predict+compose {stages['3 conditions']['predict+compose']:.1f} s and plan "
          f"{stages['3 conditions']['plan']:.1f} s against {stages['1 condition']['predict+compose']:.1f} s and "
          f"{stages['1 condition']['plan']:.1f} s")


if __name__ == "__main__":
    main()
