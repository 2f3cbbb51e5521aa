"""A synthetic study key: the key ``stimuli.build`` writes, for N clips x V versions drawn with the
real schedule code, but without any rendering or input files (for the analysis tests, the report
benchmark and planning). Its clips' SHA-256 are placeholders: it goes with simulated logs only."""

from __future__ import annotations

from pathlib import Path

from stimuli.bundle.key import key_document, key_entry, read_key
from stimuli.bundle.key import write_key as write
from stimuli.bundle.manifest import group_records, stimulus_set_id
from stimuli.design.schedule import ScheduleParams, draw_versions, latin_square


def write_key(path: Path, n_items: int = 4, versions: int = 2, duration_s: float = 20.0, *, fps: float = 30.0,
              params: ScheduleParams = ScheduleParams(count=2, catch=1), seed: int = 7, practice: bool = True,
              conditions: tuple[str, ...] = ("model",), speaking: tuple[tuple[float, float], ...] = ()):
    """Write ``path`` (key.json) and return the key as :func:`stimuli.bundle.key.read_key` reads it;
    ``conditions``: the conditions' names, given to the intervals as a build does; ``speaking``:
    the avatar's speaking time (start, end seconds) recorded for every clip (default: none)."""
    h = params.crossfade / 2
    stimuli = []
    items = [f"c{k + 1:02d}" for k in range(n_items)]
    for k, item in enumerate(items + (["p01"] if practice else [])):
        is_practice = item == "p01"
        for s in draw_versions(duration_s, params, 1 if is_practice else versions, [seed, k],
                               conditions=len(conditions)):
            sid = f"{item}v{s.version}x{seed:04d}"
            stimuli.append(key_entry(sid, item, f"clip{k + 1}", s.version, is_practice, duration_s,
                                     int(duration_s * fps), fps, seed=[seed, k], schedule=params.as_dict(),
                                     sha256=f"{sid:0>64}"[-64:], predicted=s.predicted,
                                     transitions=[(x - h, x + h) for iv in s.predicted for x in iv], speaking=speaking,
                                     catch=[(c.start, c.end, c.kind) for c in s.catch],
                                     conditions=[conditions[s.condition_of(j)] for j in range(len(s.predicted))]))
    square = latin_square(n_items, versions)
    groups = group_records(items, square, {(s["item"], s["version"]): s["id"] for s in stimuli if not s["practice"]})
    key = key_document("synthetic", stimulus_set_id(stimuli), seed, versions, stimuli, latin_square=square,
                       groups=groups, conditions=[{"name": c, "source": "synthetic"} for c in conditions])
    assert path.name == "key.json"
    write(path.parent, key)
    return read_key(path)
