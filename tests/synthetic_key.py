"""A study key like ``stimuli.build`` writes, for N clips x V versions drawn with the real schedule
code, without rendering (for the analysis tests and benchmarks)."""

from __future__ import annotations

import json
from pathlib import Path

from stimuli.bundle import KEY_FORMAT, SCHEMA_VERSION, interval_record, read_key, stimulus_set_id
from stimuli.schedule import ScheduleParams, draw_versions, latin_square


def write_key(path: Path, n_items: int = 4, versions: int = 2, duration_s: float = 20.0, *, fps: float = 30.0,
              params: ScheduleParams = ScheduleParams(count=2, catch=1), seed: int = 7, practice: bool = True):
    """Write ``path`` (key.json) and return the key as :func:`stimuli.bundle.read_key` reads it."""
    h = params.crossfade / 2
    stimuli = []
    items = [f"c{k + 1:02d}" for k in range(n_items)]
    for k, item in enumerate(items + (["p01"] if practice else [])):
        is_practice = item == "p01"
        for s in draw_versions(duration_s, params, 1 if is_practice else versions, [seed, k]):
            sid = f"{item}v{s.version}x{seed:04d}"
            stimuli.append({"id": sid, "item": item, "clip": f"clip{k + 1}", "version": s.version,
                            "practice": is_practice, "duration_s": duration_s, "frames": int(duration_s * fps),
                            "fps": fps, "seed": [seed, k], "schedule": params.as_dict(),
                            "sha256": f"{sid:0>64}"[-64:],
                            "predicted": [interval_record(a, b, fps) for a, b in s.predicted],
                            "transitions": [interval_record(x - h, x + h, fps) for iv in s.predicted for x in iv],
                            "catch": [{**interval_record(c.start, c.end, fps), "kind": c.kind} for c in s.catch],
                            "segments": []})
    square = latin_square(n_items, versions)
    by = {(s["item"], s["version"]): s["id"] for s in stimuli if not s["practice"]}
    groups = [{"group": g + 1, "stimuli": [by[(item, v)] for item, v in zip(items, row)]}
              for g, row in enumerate(square)]
    key = {"format": KEY_FORMAT, "schema_version": SCHEMA_VERSION, "study_id": "synthetic",
           "stimulus_set": stimulus_set_id(stimuli), "seed": seed, "versions": versions, "latin_square": square,
           "groups": groups, "stimuli": stimuli}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(key))
    return read_key(path)
