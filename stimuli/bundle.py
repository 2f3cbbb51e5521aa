"""The blinded bundle and the hidden key: file formats (owned here), writers and readers.

This module uses only the standard library, so that the participant app (``study_app``) and the
analysis (``analysis``) can read what ``stimuli`` writes without torch, pyrender or the rig.

A build writes ``OUT/bundle/`` (copied to participant machines) and ``OUT/key/`` (kept by the
experimenter)::

    OUT/bundle/manifest.json
    OUT/bundle/clips/<stimulus id>.mp4
    OUT/key/key.json
    OUT/key/schedules.csv, OUT/key/previews/...   (experimenter previews)
    OUT/key/archive/key-<stimulus set>.json       (keys of replaced builds; never deleted)

Writers and readers sit side by side: :func:`manifest_document` / :func:`write_manifest` /
:func:`read_manifest`, :func:`key_entry` / :func:`key_document` / :func:`write_key` /
:func:`read_key`. Every manifest and key, the build's and the test and timing bundles', is made
by them.

**manifest.json** (``format = "facestudy.manifest"``, ``schema_version = 1``)::

    study_id, stimulus_set (SHA-256 over the stimuli's ids and checksums), created_by,
    width, height, fps,
    stimuli: [ {id, item, file, duration_s, frames, fps, sha256, bytes} ]   sorted by id
    groups: [ {group: 1.., stimuli: [id, ...]} ]          one stimulus per item, in item order
    practice: {id, item, file, duration_s, frames, fps, sha256, bytes} | null
    instructions, consent,
    session: {phases: ["first", "repeated"], break_every, mark_key}   (:class:`SessionSettings`)

``item`` names the clip content (``c01``, ``c02``, ... in the study's order), so the app knows which
stimuli show the same speech; ``id`` is an opaque digest of study id, seed, item and version.
Nothing in the manifest depends on a schedule.

**key.json** (``format = "facestudy.key"``, ``schema_version = 1``)::

    study_id, stimulus_set, seed, versions, created_by,
    inputs: {model: {path, sha256}, rig: {sha256, files}, takes: {name: {sha256, files}}},
    settings: {render, encode, idle},
    latin_square: [[version of item 1, ...] per group],
    stimuli: [ {id, item, clip (the study's name), version, practice, duration_s, frames, fps, sha256,
                render_digest (what the cached render's name is derived from),
                seed (the clip's SeedSequence entropy), schedule (parameters),
                predicted: [interval], transitions: [interval], catch: [interval + kind],
                segments: [{speaker, start_s, end_s}]} ]

An interval is ``{start_s, end_s, start_frame, end_frame}``: seconds from the clip's start, and the
frames ``[start_frame, end_frame)`` whose times ``i / fps`` lie in ``[start_s, end_s)``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from conventions.errors import InputError, NotFoundError
from conventions.files import sha256_file, write_json_atomic
from conventions.formats import check_header, header

MANIFEST_FORMAT = "facestudy.manifest"
KEY_FORMAT = "facestudy.key"
SCHEMA_VERSION = 1
PHASES = ("first", "repeated")


class BundleError(InputError):
    """A manifest or key that is missing, malformed, or does not match its files."""


@dataclass(frozen=True)
class SessionSettings:
    """What the participant app does in a session (the manifest's ``session``; the study file's
    ``[session]``). Defaults are written here only."""

    phases: tuple[str, ...] = PHASES  # viewing phases of every clip, in order
    break_every: int = 4  # clips between breaks (0: no breaks)
    mark_key: str = "Space"  # the key held in the first viewing (a Qt key name without Key_)

    def as_dict(self) -> dict:
        return {"phases": list(self.phases), "break_every": self.break_every, "mark_key": self.mark_key}

    @classmethod
    def from_dict(cls, d: Mapping | None) -> SessionSettings:
        """Settings from a manifest's ``session`` (missing fields take the defaults)."""
        d = dict(d or {})
        if "phases" in d and isinstance(d["phases"], list):
            d["phases"] = tuple(d["phases"])
        known = {k: v for k, v in d.items() if k in ("phases", "break_every", "mark_key")}
        return cls(**known)


@dataclass(frozen=True)
class Stimulus:
    id: str
    item: str
    file: str  # path in the bundle, e.g. clips/<id>.mp4
    duration_s: float
    frames: int
    fps: float
    sha256: str
    bytes: int

    @classmethod
    def from_file(cls, sid: str, item: str, path: os.PathLike | str, file: str, duration_s: float, frames: int,
                  fps: float) -> Stimulus:
        """The record of a clip file (its SHA-256 and size read from ``path``), to be placed at ``file``."""
        return cls(sid, item, file, round(float(duration_s), 6), int(frames), float(fps), sha256_file(path),
                   Path(path).stat().st_size)

    def as_record(self) -> dict:
        return {"id": self.id, "item": self.item, "file": self.file, "duration_s": self.duration_s,
                "frames": self.frames, "fps": self.fps, "sha256": self.sha256, "bytes": self.bytes}


@dataclass(frozen=True)
class Manifest:
    root: Path  # the bundle directory
    study_id: str
    stimulus_set: str
    stimuli: tuple[Stimulus, ...]
    groups: dict[int, tuple[str, ...]]
    practice: Stimulus | None
    instructions: str
    consent: str
    session: SessionSettings
    raw: dict

    def stimulus(self, sid: str) -> Stimulus:
        for s in self.stimuli + ((self.practice,) if self.practice else ()):
            if s.id == sid:
                return s
        raise NotFoundError(f"no stimulus {sid!r} in the bundle")

    def path(self, s: Stimulus) -> Path:
        return self.root / s.file


@dataclass(frozen=True)
class Interval:
    start_s: float
    end_s: float
    start_frame: int
    end_frame: int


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
    predicted: tuple[Interval, ...]
    transitions: tuple[Interval, ...]
    catch: tuple[CatchInterval, ...]
    raw: dict
    sha256: str = ""  # the clip file's checksum (as in the manifest)


@dataclass(frozen=True)
class Key:
    study_id: str
    stimulus_set: str
    seed: int
    entries: dict[str, KeyEntry]
    raw: dict = field(default_factory=dict)


def stimulus_set_id(stimuli: Sequence[Mapping | Stimulus]) -> str:
    """SHA-256 over the sorted ``id  sha256`` lines of the stimuli (practice included)."""
    pairs = sorted((s.id, s.sha256) if isinstance(s, Stimulus) else (s["id"], s["sha256"]) for s in stimuli)
    return hashlib.sha256("".join(f"{i}  {h}\n" for i, h in pairs).encode()).hexdigest()


def interval_record(start: float, end: float, fps: float) -> dict:
    """``{start_s, end_s, start_frame, end_frame}`` (module docstring) of [start, end) seconds."""
    return {"start_s": round(float(start), 6), "end_s": round(float(end), 6),
            "start_frame": int(math.ceil(start * fps - 1e-9)), "end_frame": int(math.ceil(end * fps - 1e-9))}


def group_records(items: Sequence[str], square: Sequence[Sequence[int]],
                  ids: Mapping[tuple[str, int], str]) -> list[dict]:
    """``groups`` of the manifest and key: group g + 1 sees, of each item in order, the version that
    row g of the Latin square gives it (``ids[(item, version)]`` is that stimulus)."""
    return [{"group": g + 1, "stimuli": [ids[(item, v)] for item, v in zip(items, row, strict=True)]}
            for g, row in enumerate(square)]


# --- writers ---

def manifest_document(study_id: str, stimuli: Sequence[Stimulus], groups: Sequence[Mapping], *,
                      practice: Stimulus | None = None, instructions: str = "", consent: str = "",
                      session: SessionSettings = SessionSettings(), created_by: Mapping | None = None,
                      width: int | None = None, height: int | None = None, fps: float | None = None) -> dict:
    """A manifest (module docstring); ``stimulus_set`` is computed from the stimuli and the practice."""
    doc = {**header(MANIFEST_FORMAT, SCHEMA_VERSION), "study_id": study_id,
           "stimulus_set": stimulus_set_id([*stimuli, *([practice] if practice else [])])}
    if created_by is not None:
        doc["created_by"] = dict(created_by)
    for name, value in (("width", width), ("height", height), ("fps", fps)):
        if value is not None:
            doc[name] = value
    doc.update({"stimuli": [s.as_record() for s in sorted(stimuli, key=lambda s: s.id)],
                "groups": [dict(g) for g in groups], "practice": practice.as_record() if practice else None,
                "instructions": instructions, "consent": consent, "session": session.as_dict()})
    return doc


def write_manifest(bundle_dir: os.PathLike | str, doc: Mapping) -> Path:
    """Write ``BUNDLE_DIR/manifest.json`` (atomically)."""
    return write_json_atomic(Path(bundle_dir) / "manifest.json", doc)


def key_entry(sid: str, item: str, clip: str, version: int, practice: bool, duration_s: float, frames: int,
              fps: float, *, predicted: Sequence[tuple[float, float]] = (),
              transitions: Sequence[tuple[float, float]] = (), catch: Sequence[tuple[float, float, str]] = (),
              segments: Sequence[tuple[str, float, float]] = (), seed: Sequence[int] | None = None,
              schedule: Mapping | None = None, sha256: str = "", render_digest: str | None = None) -> dict:
    """One stimulus of the key: intervals as (start, end) seconds, catch intervals as (start, end,
    kind), dialogue segments as (speaker, start, end); frames are derived at ``fps``."""
    return {"id": sid, "item": item, "clip": clip, "version": int(version), "practice": bool(practice),
            "duration_s": round(float(duration_s), 6), "frames": int(frames), "fps": fps,
            "seed": list(seed) if seed is not None else None, "schedule": dict(schedule or {}),
            "predicted": [interval_record(a, b, fps) for a, b in predicted],
            "transitions": [interval_record(a, b, fps) for a, b in transitions],
            "catch": [{**interval_record(a, b, fps), "kind": kind} for a, b, kind in catch],
            "segments": [{"speaker": sp, "start_s": round(a, 6), "end_s": round(b, 6)} for sp, a, b in segments],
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
    """Write ``KEY_DIR/key.json`` (atomically, and fsync-ed: the only record of the schedules)."""
    Path(key_dir).mkdir(parents=True, exist_ok=True)
    return write_json_atomic(Path(key_dir) / "key.json", doc, durable=True)


# --- readers ---

def _load_json(path: Path, fmt: str, what: str) -> dict:
    if not path.is_file():
        raise BundleError(f"{path}: {what} not found")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise BundleError(f"{path}: not valid JSON ({exc})") from None
    check_header(doc, fmt, SCHEMA_VERSION, str(path), what, BundleError)
    return doc


def _stimulus(d: dict, where: str) -> Stimulus:
    try:
        return Stimulus(str(d["id"]), str(d["item"]), str(d["file"]), float(d["duration_s"]), int(d["frames"]),
                        float(d["fps"]), str(d["sha256"]), int(d["bytes"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"{where}: malformed stimulus record ({exc!r})") from None


def read_manifest(bundle_dir: os.PathLike | str) -> Manifest:
    """The manifest of a bundle directory (checks its structure, not the files' checksums)."""
    root = Path(bundle_dir)
    path = root / "manifest.json"
    doc = _load_json(path, MANIFEST_FORMAT, "bundle manifest")
    try:
        stimuli = tuple(_stimulus(d, f"{path}: stimuli[{k}]") for k, d in enumerate(doc["stimuli"]))
        practice = _stimulus(doc["practice"], f"{path}: practice") if doc.get("practice") else None
        groups = {int(g["group"]): tuple(g["stimuli"]) for g in doc["groups"]}
        ids = {s.id for s in stimuli}
        for g, members in groups.items():
            unknown = [m for m in members if m not in ids]
            if unknown:
                raise BundleError(f"{path}: group {g} lists unknown stimuli {', '.join(unknown)}")
        try:
            session = SessionSettings.from_dict(doc.get("session"))
        except TypeError as exc:
            raise BundleError(f"{path}: malformed session settings ({exc})") from None
        return Manifest(root, str(doc["study_id"]), str(doc["stimulus_set"]), stimuli, groups, practice,
                        str(doc.get("instructions", "")), str(doc.get("consent", "")), session, doc)
    except KeyError as exc:
        raise BundleError(f"{path}: missing field {exc}") from None


def verify_bundle(manifest: Manifest) -> None:
    """Raise BundleError naming every missing, extra or altered clip file of the bundle."""
    expected = {s.file: s for s in manifest.stimuli + ((manifest.practice,) if manifest.practice else ())}
    problems = []
    present = {p.relative_to(manifest.root).as_posix() for p in (manifest.root / "clips").rglob("*") if p.is_file()} \
        if (manifest.root / "clips").is_dir() else set()
    for f, s in sorted(expected.items()):
        p = manifest.root / f
        if not p.is_file():
            problems.append(f"missing clip {f}")
        elif p.stat().st_size != s.bytes or sha256_file(p) != s.sha256:
            problems.append(f"altered clip {f} (its SHA-256 differs from the manifest's)")
    for f in sorted(present - set(expected)):
        problems.append(f"extra file {f} (not in the manifest)")
    if problems:
        raise BundleError(f"{manifest.root}: the bundle does not match its manifest: " + "; ".join(problems))


def _interval(d: dict, where: str, catch: bool = False):
    try:
        args = (float(d["start_s"]), float(d["end_s"]), int(d["start_frame"]), int(d["end_frame"]))
        return CatchInterval(*args, kind=str(d["kind"])) if catch else Interval(*args)
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f"{where}: malformed interval ({exc!r})") from None


def read_key(path: os.PathLike | str) -> Key:
    """The hidden key of a build (``OUT/key/key.json``)."""
    path = Path(path)
    if path.is_dir():
        path = path / "key.json"
    doc = _load_json(path, KEY_FORMAT, "stimulus key")
    entries = {}
    try:
        for k, e in enumerate(doc["stimuli"]):
            w = f"{path}: stimuli[{k}]"
            entries[e["id"]] = KeyEntry(
                str(e["id"]), str(e["item"]), str(e["clip"]), int(e["version"]), bool(e["practice"]),
                float(e["duration_s"]), int(e["frames"]), float(e["fps"]),
                tuple(_interval(i, w) for i in e["predicted"]), tuple(_interval(i, w) for i in e["transitions"]),
                tuple(_interval(i, w, catch=True) for i in e["catch"]), e, str(e.get("sha256", "")))
        return Key(str(doc["study_id"]), str(doc["stimulus_set"]), int(doc["seed"]), entries, doc)
    except KeyError as exc:
        raise BundleError(f"{path}: missing field {exc}") from None
