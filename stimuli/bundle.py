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

**manifest.json** (``format = "facestudy.manifest"``, ``schema_version = 1``)::

    study_id, stimulus_set (SHA-256 over the stimuli's ids and checksums), created_by,
    width, height, fps,
    stimuli: [ {id, item, file, duration_s, frames, fps, sha256, bytes} ]   sorted by id
    groups: [ {group: 1.., stimuli: [id, ...]} ]          one stimulus per item, in item order
    practice: {id, item, file, duration_s, frames, fps, sha256, bytes} | null
    instructions, consent,
    session: {phases: ["first", "repeated"], break_every, mark_key}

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
import os
from dataclasses import dataclass
from pathlib import Path

MANIFEST_FORMAT = "facestudy.manifest"
KEY_FORMAT = "facestudy.key"
SCHEMA_VERSION = 1


class BundleError(ValueError):
    """A manifest or key that is missing, malformed, or does not match its files."""


@dataclass(frozen=True)
class Stimulus:
    id: str
    item: str
    file: str
    duration_s: float
    frames: int
    fps: float
    sha256: str
    bytes: int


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
    session: dict
    raw: dict

    def stimulus(self, sid: str) -> Stimulus:
        for s in self.stimuli + ((self.practice,) if self.practice else ()):
            if s.id == sid:
                return s
        raise KeyError(f"no stimulus {sid!r} in the bundle")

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
    raw: dict


def sha256_path(path: os.PathLike | str, block: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def stimulus_set_id(stimuli: list[dict]) -> str:
    """SHA-256 over the sorted ``id  sha256`` lines of the stimuli (practice included)."""
    lines = "".join(f"{s['id']}  {s['sha256']}\n" for s in sorted(stimuli, key=lambda s: s["id"]))
    return hashlib.sha256(lines.encode()).hexdigest()


def interval_record(start: float, end: float, fps: float) -> dict:
    import math

    return {"start_s": round(float(start), 6), "end_s": round(float(end), 6),
            "start_frame": int(math.ceil(start * fps - 1e-9)), "end_frame": int(math.ceil(end * fps - 1e-9))}


def _load_json(path: Path, fmt: str, what: str) -> dict:
    if not path.is_file():
        raise BundleError(f"{path}: {what} not found")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise BundleError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise BundleError(f"{path}: not a {what} (format {doc.get('format') if isinstance(doc, dict) else None!r}, "
                          f"expected {fmt!r})")
    if doc.get("schema_version") != SCHEMA_VERSION:
        raise BundleError(f"{path}: {what} schema version {doc.get('schema_version')!r}; this version reads "
                          f"{SCHEMA_VERSION}")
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
        return Manifest(root, str(doc["study_id"]), str(doc["stimulus_set"]), stimuli, groups, practice,
                        str(doc.get("instructions", "")), str(doc.get("consent", "")), dict(doc.get("session", {})),
                        doc)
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
        elif p.stat().st_size != s.bytes or sha256_path(p) != s.sha256:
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
