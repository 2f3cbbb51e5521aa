"""The hidden key of a build: its file format (owned here), writer and reader. Standard library
only, like :mod:`stimuli.bundle.manifest` (the blinded bundle), whose tests and stimuli it refers to.

**key.json** (``format = "facestudy.key"``, ``schema_version = 1``; written readable by its owner
only)::

    study_id, stimulus_set, seed, versions, id_secret (hex: what the stimulus ids are derived from), created_by,
    conditions: [{name, source}]   the systems compared, in the study's order (absent in keys
                                   written before conditions: one condition, "model")
    inputs: {model: {path, sha256}, rig: {sha256, files}, takes: {name: {sha256, files}}},
    settings: {render, encode, idle},
    latin_square: [[version of item 1, ...] per group],
    stimuli: [ {id, item, clip (the study's name), version, practice, duration_s, frames, fps, sha256,
                render_digest (what the cached render's name is derived from),
                seed (the clip's SeedSequence entropy), schedule (parameters),
                predicted: [interval], transitions: [interval], catch: [interval + kind],
                segments: [{speaker, start_s, end_s}],
                speaking: [{start_s, end_s}] (the avatar's speaking time, stimuli.design.speech; absent in keys
                          written before it: the analysis then knows no speech state)} ]
    tests: [ the manifest's record of each test, with params (all of them) and
             conditions: {slot: condition name} ("captured": motion captured from the person) ]
    renderings: [ {id, item, clip, condition, duration_s, frames, fps, sha256, render_digest} ]
    pairs: [ {id, item, a, b (rendering ids, left/first and right/second), layout, sha256, pair_digest} ]

An interval is ``{start_s, end_s, start_frame, end_frame}``: seconds from the clip's start, and the
frames ``[start_frame, end_frame)`` whose times ``i / fps`` lie in ``[start_s, end_s)``; a predicted
interval also names its ``condition`` (read as the first condition when absent).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from conventions.files import private_dir, write_json_atomic
from conventions.formats import header
from conventions.paradigms import TYPES
from conventions.settings import from_table
from stimuli.bundle.manifest import (
    CAPTURED,
    DEFAULT_CONDITION,
    MAX_MANIFEST_BYTES,
    SCHEMA_VERSION,
    BundleError,
    Stimulus,
    TestSpec,
    _load_json,
    tests_from_records,
)

KEY_FORMAT = "facestudy.key"


@dataclass(frozen=True)
class Interval:
    start_s: float
    end_s: float
    start_frame: int
    end_frame: int


@dataclass(frozen=True)
class PredictedInterval(Interval):
    condition: str = DEFAULT_CONDITION


@dataclass(frozen=True)
class CatchInterval(Interval):
    kind: str = "freeze"


@dataclass(frozen=True)
class KeyEntry:
    id: str
    item: str
    clip: str
    version: int
    practice: bool
    duration_s: float
    frames: int
    fps: float
    predicted: tuple[PredictedInterval, ...]
    transitions: tuple[Interval, ...]
    catch: tuple[CatchInterval, ...]
    raw: dict
    sha256: str = ""  # the clip file's checksum (as in the manifest)
    speaking: tuple[tuple[float, float], ...] | None = None  # the avatar's speaking time (s); None: not recorded


@dataclass(frozen=True)
class Key:
    study_id: str
    stimulus_set: str
    seed: int
    entries: dict[str, KeyEntry]
    raw: dict = field(default_factory=dict)
    conditions: tuple[str, ...] = (DEFAULT_CONDITION,)  # in the study's order
    tests: tuple[KeyTest, ...] = ()  # the session's tests (empty in keys written before them: detection)
    renderings: dict[str, Rendering] = field(default_factory=dict)  # id -> whole-clip rendering
    pairs: dict[str, Pair] = field(default_factory=dict)  # id -> A/B pair video

    @property
    def videos(self) -> dict:
        """The judged tests' videos that a log may name (bundled renderings and pairs), by id."""
        return {i: v for i, v in {**self.renderings, **self.pairs}.items() if v.sha256}


@dataclass(frozen=True)
class KeyTest:
    """A test as the key records it: its manifest record, all its parameters, and which condition
    each slot is."""

    spec: TestSpec
    params: object
    conditions: dict[str, str]  # slot -> condition


@dataclass(frozen=True)
class Rendering:
    id: str
    item: str
    clip: str  # the study's clip name
    condition: str
    sha256: str = ""  # its file's, where the bundle holds it


@dataclass(frozen=True)
class Pair:
    id: str
    item: str
    a: str  # rendering ids
    b: str
    sha256: str = ""


def interval_record(start: float, end: float, fps: float) -> dict:
    """``{start_s, end_s, start_frame, end_frame}`` (module docstring) of [start, end) seconds."""
    return {"start_s": round(float(start), 6), "end_s": round(float(end), 6),
            "start_frame": int(math.ceil(start * fps - 1e-9)), "end_frame": int(math.ceil(end * fps - 1e-9))}


def key_entry(sid: str, item: str, clip: str, version: int, practice: bool, duration_s: float, frames: int,
              fps: float, *, predicted: Sequence[tuple[float, float]] = (),
              transitions: Sequence[tuple[float, float]] = (), catch: Sequence[tuple[float, float, str]] = (),
              segments: Sequence[tuple[str, float, float]] = (), speaking: Sequence[tuple[float, float]] = (),
              seed: Sequence[int] | None = None,
              schedule: Mapping | None = None, sha256: str = "", render_digest: str | None = None,
              conditions: Sequence[str] = ()) -> dict:
    """One stimulus of the key: intervals as (start, end) seconds, catch intervals as (start, end,
    kind), dialogue segments as (speaker, start, end), the avatar's speaking time as (start, end);
    frames are derived at ``fps``.
    ``conditions``: the condition of each predicted interval (default: all :data:`DEFAULT_CONDITION`)."""
    conditions = list(conditions) or [DEFAULT_CONDITION] * len(predicted)
    if len(conditions) != len(predicted):
        raise ValueError(f"{len(conditions)} conditions for {len(predicted)} predicted intervals")
    return {"id": sid, "item": item, "clip": clip, "version": int(version), "practice": bool(practice),
            "duration_s": round(float(duration_s), 6), "frames": int(frames), "fps": fps,
            "seed": list(seed) if seed is not None else None, "schedule": dict(schedule or {}),
            "predicted": [{**interval_record(a, b, fps), "condition": c}
                          for (a, b), c in zip(predicted, conditions, strict=True)],
            "transitions": [interval_record(a, b, fps) for a, b in transitions],
            "catch": [{**interval_record(a, b, fps), "kind": kind} for a, b, kind in catch],
            "segments": [{"speaker": sp, "start_s": round(a, 6), "end_s": round(b, 6)} for sp, a, b in segments],
            "speaking": [{"start_s": round(a, 6), "end_s": round(b, 6)} for a, b in speaking],
            "sha256": sha256, "render_digest": render_digest}


def key_document(study_id: str, stimulus_set: str, seed: int, versions: int, entries: Sequence[Mapping], *,
                 latin_square: Sequence[Sequence[int]], groups: Sequence[Mapping], **provenance) -> dict:
    """The key (module docstring). ``provenance``: ``created_by``, ``study_file``, ``inputs``,
    ``driven_shapes``, ``settings`` as the build records them."""
    doc = {**header(KEY_FORMAT, SCHEMA_VERSION), "study_id": study_id, "stimulus_set": stimulus_set, "seed": seed,
           "versions": versions}
    doc.update(provenance)
    doc.update({"latin_square": [list(r) for r in latin_square], "groups": [dict(g) for g in groups],
                "stimuli": [dict(e) for e in entries]})
    return doc


def write_key(key_dir: os.PathLike | str, doc: Mapping) -> Path:
    """Write ``KEY_DIR/key.json`` (atomically, fsync-ed: the only record of the schedules; the folder
    0700 and the file 0600, readable by the experimenter's account only)."""
    return write_json_atomic(private_dir(key_dir) / "key.json", doc, durable=True, mode=0o600)


# --- the reader ---

def _interval(d: dict, where: str, catch: bool = False, condition: str | None = None):
    try:
        args = (float(d["start_s"]), float(d["end_s"]), int(d["start_frame"]), int(d["end_frame"]))
        if condition is not None:
            return PredictedInterval(*args, condition=str(d.get("condition", condition)))
        return CatchInterval(*args, kind=str(d["kind"])) if catch else Interval(*args)
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"{where}: malformed interval ({exc!r})") from None


def _speaking(spans, where: str) -> tuple[tuple[float, float], ...] | None:
    """A stimulus's speaking time as (start, end) seconds; None when the key does not record it."""
    if spans is None:
        return None
    try:
        out = tuple((float(d["start_s"]), float(d["end_s"])) for d in spans)
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"{where}.speaking: malformed interval ({exc!r})") from None
    if any(not (math.isfinite(a) and math.isfinite(b) and a <= b) for a, b in out):
        raise BundleError(f"{where}.speaking: an interval that is not finite or ends before it starts")
    return out


def read_key(path: os.PathLike | str) -> Key:
    """The hidden key of a build (``OUT/key/key.json``)."""
    path = Path(path)
    if path.is_dir():
        path = path / "key.json"
    doc = _load_json(path, KEY_FORMAT, "stimulus key", MAX_MANIFEST_BYTES * 4)
    entries = {}
    try:
        conditions = tuple(str(c["name"]) for c in doc.get("conditions") or [{"name": DEFAULT_CONDITION}])
    except (KeyError, TypeError):
        raise BundleError(f"{path}: conditions: each needs a name") from None
    try:
        for k, e in enumerate(doc["stimuli"]):
            w = f"{path}: stimuli[{k}]"
            entries[e["id"]] = KeyEntry(
                str(e["id"]), str(e["item"]), str(e["clip"]), int(e["version"]), bool(e["practice"]),
                float(e["duration_s"]), int(e["frames"]), float(e["fps"]),
                tuple(_interval(i, w, condition=conditions[0]) for i in e["predicted"]),
                tuple(_interval(i, w) for i in e["transitions"]),
                tuple(_interval(i, w, catch=True) for i in e["catch"]), e, str(e.get("sha256", "")),
                _speaking(e.get("speaking"), w))
            unknown = {i.condition for i in entries[e["id"]].predicted} - set(conditions)
            if unknown:
                raise BundleError(f"{w}: predicted interval of unknown condition(s) {', '.join(sorted(unknown))} "
                                  f"(the key's conditions: {', '.join(conditions)})")
        tests, renderings, pairs = _key_tests(doc, path, conditions)
        return Key(str(doc["study_id"]), str(doc["stimulus_set"]), int(doc["seed"]), entries, doc, conditions, tests,
                   renderings, pairs)
    except KeyError as exc:
        raise BundleError(f"{path}: missing field {exc}") from None


def _key_tests(doc: dict, path: Path, conditions: tuple[str, ...]):
    """(tests, renderings, pairs) of a key (module docstring); absent in keys written before them."""
    renderings = {str(r["id"]): Rendering(str(r["id"]), str(r["item"]), str(r["clip"]), str(r["condition"]),
                                          str(r.get("sha256") or "")) for r in doc.get("renderings") or []}
    pairs = {str(r["id"]): Pair(str(r["id"]), str(r["item"]), str(r["a"]), str(r["b"]), str(r.get("sha256") or ""))
             for r in doc.get("pairs") or []}
    raw = doc.get("tests")
    if raw is None:
        return (), renderings, pairs
    by_id = {i: Stimulus(i, r.item, f"clips/{i}.mp4", 1.0, 1, 1.0, "0" * 64, 1) for i, r in renderings.items()}
    by_id |= {i: Stimulus(i, r.item, f"clips/{i}.mp4", 1.0, 1, 1.0, "0" * 64, 1) for i, r in pairs.items()}
    problems: list[str] = []
    shown = [{k: v for k, v in t.items() if k not in ("conditions", "params")} | (
        {"params": {k: v for k, v in t["params"].items() if k in TYPES[t["type"]].SHOWN}} if "params" in t else {})
        for t in raw if isinstance(t, dict) and t.get("type") in TYPES]
    specs = tests_from_records(shown, by_id, f"{path}: tests", problems)
    if problems or len(specs) != len(raw):
        raise BundleError("; ".join(problems) or f"{path}: tests: an unknown test type")
    out = []
    for spec, t in zip(specs, raw, strict=True):
        params, bad = from_table(TYPES[spec.type].Params, t.get("params") or {}, f"{path}: tests {spec.type}.params")
        slot_map = t.get("conditions") or {}
        if bad or set(slot_map) != set(spec.slots) or not set(slot_map.values()) <= {*conditions, CAPTURED}:
            raise BundleError(f"{path}: test {spec.type}: its parameters or its slots' conditions are malformed "
                              f"({'; '.join(bad) or slot_map})")
        out.append(KeyTest(spec, params, {str(k): str(v) for k, v in slot_map.items()}))
    return tuple(out), renderings, pairs
