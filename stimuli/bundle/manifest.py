"""The blinded bundle: its file format (owned here), writer and reader; the hidden key's is
:mod:`stimuli.bundle.key`.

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
:func:`read_manifest` here, :func:`~stimuli.bundle.key.key_entry` / :func:`~stimuli.bundle.key.key_document` /
:func:`~stimuli.bundle.key.write_key` / :func:`~stimuli.bundle.key.read_key` in :mod:`stimuli.bundle.key`. Every
manifest and key, the build's and the test and timing bundles', is made by them.

**manifest.json** (``format = "facestudy.manifest"``, ``schema_version = 1``)::

    study_id, stimulus_set (SHA-256 over the stimuli's ids and checksums), created_by,
    width, height, fps,
    stimuli: [ {id, item, file, duration_s, frames, fps, sha256, bytes} ]   sorted by id
    groups: [ {group: 1.., stimuli: [id, ...]} ]          one stimulus per item, in item order
    practice: {id, item, file, duration_s, frames, fps, sha256, bytes} | null
    instructions, consent,
    session: {phases: ["first", "repeated"], break_every, mark_key}   (:class:`SessionSettings`)
    tests: [ {type: "detection"}                                        the paper's test: groups, practice
           | {type: a judged type (conventions.paradigms.JUDGED),
              params: {the type's participant-facing parameters: conventions.paradigms.<type>.SHOWN},
              slots: ["v1", "v2", ...]          the systems compared, as opaque labels
              clips: [ {clip (a stimulus id), item, a (slot), b (slot; a PAIRED type's only),
                        stimulus_a, stimulus_b (PAIRED: the ids of the renderings shown left/first
                        and right/second; else stimulus_a = clip)} ],
              reference: {item: clip}   a REFERENCE type's only (MUSHRA's): the labelled reference
                                        (captured motion; the same clip is among the samples: the
                                        hidden reference)} ]
           PAIRED, REFERENCE: what each type's build plugin declares (stimuli.paradigms)
           in the order the session runs them (absent in bundles written before: detection alone)
    subset: {groups: [g]}    only in a group bundle (stimuli.assemble.write_group_bundle)

Limits the reader enforces (so that a bundle that passes ``stimuli verify`` is one the app can
run): at most 16 MB of manifest and 10,000 stimuli, texts of at most 20,000 characters, every
stimulus's ``file`` = ``clips/<id>.mp4``, finite durations up to an hour, at least one group, each
group showing every item at most once, and session settings in their ranges.

A judged test's videos (whole-clip renderings, one per item and system, and for a paired type
the pairs composed into one video, both orders of every pair) are stimuli like the rest; their slots are assigned to
the systems in an order drawn from the id secret, so neither a slot nor an id names a condition.
Which trials a participant gets, in which order and orientation, follows from this record and the
participant's code alone (``study_app.protocol.session.test_steps``).

``item`` names the clip content (``c01``, ``c02``, ... in the study's order), so the app knows which
stimuli show the same speech; ``id`` is an HMAC of item and version under the key's secret
(``stimuli.build_plan.stimulus_id``), and the Latin square's rows are given to the groups in an order drawn
from it. Nothing in the manifest depends on a schedule or names a version.

"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from conventions.errors import InputError, NotFoundError
from conventions.files import sha256_file, write_json_atomic
from conventions.formats import check_header, header
from conventions.paradigms import CAPTURED as CAPTURED  # re-exported: the key and the analysis name it so
from conventions.paradigms import JUDGED, TYPES
from conventions.settings import from_table, setting, show
from stimuli.paradigms import PLUGINS

MANIFEST_FORMAT = "facestudy.manifest"
SCHEMA_VERSION = 1
PHASES = ("first", "repeated")
DEFAULT_CONDITION = "model"  # the one condition of a study that names none


class BundleError(InputError):
    """A manifest or key that is missing, malformed, or does not match its files."""


#: Keys a study may choose as the mark key (Qt key names without ``Key_``; the browser's ``code``
#: names them ``Space``, ``KeyA``, ``Digit1``, ...).
MARK_KEYS = ("Space", "Return", "Shift", "Control", "Alt", *(chr(c) for c in range(ord("A"), ord("Z") + 1)),
             *(str(d) for d in range(10)))
MAX_TEXT = 20_000  # characters of instructions or consent text
MAX_STIMULI = 10_000  # stimuli in one manifest
MAX_MANIFEST_BYTES = 16 << 20
MAX_CLIP_S = 3600.0
ID_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}"


@dataclass(frozen=True)
class SessionSettings:
    """What the participant app does in a session (the manifest's ``session``; the study file's
    ``[session]``). Defaults and ranges are written here only (:mod:`conventions.settings`)."""

    phases: tuple[str, ...] = setting(PHASES, choices=PHASES, min_len=1, unique=True)  # viewing phases, in order
    break_every: int = setting(4, ge=0, le=1000, unit="clips")  # clips between breaks (0: no breaks)
    mark_key: str = setting("Space", choices=MARK_KEYS,  # the key held in the first viewing
                            choices_text="'Space', 'Return', 'Shift', 'Control', 'Alt', a letter A-Z or a digit 0-9")

    def as_dict(self) -> dict:
        return {"phases": list(self.phases), "break_every": self.break_every, "mark_key": self.mark_key}

    @classmethod
    def from_dict(cls, d: Mapping | None, where: str = "session") -> SessionSettings:
        """Settings from a manifest's ``session`` (missing fields take the defaults); raises
        :class:`BundleError` listing every problem."""
        out, problems = from_table(cls, d if d is not None else {}, where)
        if problems:
            raise BundleError("; ".join(problems))
        return out


def text_problems(instructions, consent, where: str) -> list[str]:
    """Problems of the participant-facing texts (text, at most :data:`MAX_TEXT` characters)."""
    out = []
    for name, value in (("instructions", instructions), ("consent", consent)):
        if not isinstance(value, str):
            out.append(f"{where}{name} = {show(value)}: must be text")
        elif len(value) > MAX_TEXT:
            out.append(f"{where}{name}: {len(value):,} characters; at most {MAX_TEXT:,} are shown to participants")
    return out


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
class TestClip:
    """One video of a judged test (module docstring: ``tests[].clips``)."""

    clip: str
    item: str
    a: str
    b: str | None
    stimulus_a: str
    stimulus_b: str | None

    def as_record(self) -> dict:
        d = {"clip": self.clip, "item": self.item, "a": self.a, "stimulus_a": self.stimulus_a}
        if self.b is not None:
            d |= {"b": self.b, "stimulus_b": self.stimulus_b}
        return d


@dataclass(frozen=True)
class TestSpec:
    """One test of a session, as the bundle carries it: its type, the parameters shown to
    participants (the rest at their defaults), and for a judged test its slots and videos."""

    type: str
    params: object
    slots: tuple[str, ...] = ()
    clips: tuple[TestClip, ...] = ()
    reference: dict = field(default_factory=dict)  # a REFERENCE type's: item -> the labelled reference's clip

    def as_record(self) -> dict:
        if self.type not in JUDGED:
            return {"type": self.type}
        shown = {k: getattr(self.params, k) for k in TYPES[self.type].SHOWN}
        out = {"type": self.type, "params": {k: list(v) if isinstance(v, tuple) else v for k, v in shown.items()},
               "slots": list(self.slots), "clips": [c.as_record() for c in self.clips]}
        if PLUGINS[self.type].REFERENCE:
            out["reference"] = dict(self.reference)
        return out


DETECTION_ONLY = (TestSpec("detection", TYPES["detection"].Params()),)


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
    tests: tuple[TestSpec, ...] = DETECTION_ONLY

    def stimulus(self, sid: str) -> Stimulus:
        for s in self.stimuli + ((self.practice,) if self.practice else ()):
            if s.id == sid:
                return s
        raise NotFoundError(f"no stimulus {sid!r} in the bundle")

    def path(self, s: Stimulus) -> Path:
        return self.root / s.file


def stimulus_set_id(stimuli: Sequence[Mapping | Stimulus]) -> str:
    """SHA-256 over the sorted ``id  sha256`` lines of the stimuli (practice included)."""
    pairs = sorted((s.id, s.sha256) if isinstance(s, Stimulus) else (s["id"], s["sha256"]) for s in stimuli)
    return hashlib.sha256("".join(f"{i}  {h}\n" for i, h in pairs).encode()).hexdigest()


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
                      width: int | None = None, height: int | None = None, fps: float | None = None,
                      tests: Sequence[TestSpec] = DETECTION_ONLY) -> dict:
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
    if tuple(tests) != DETECTION_ONLY:
        doc["tests"] = [t.as_record() for t in tests]
    return doc


def write_manifest(bundle_dir: os.PathLike | str, doc: Mapping) -> Path:
    """Write ``BUNDLE_DIR/manifest.json`` (atomically)."""
    return write_json_atomic(Path(bundle_dir) / "manifest.json", doc)


# --- readers ---

def _load_json(path: Path, fmt: str, what: str, max_bytes: int) -> dict:
    if not path.is_file():
        raise BundleError(f"{path}: {what} not found")
    size = path.stat().st_size
    if size > max_bytes:
        raise BundleError(f"{path}: {size:,} bytes; a {what} is at most {max_bytes:,}")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except RecursionError:
        raise BundleError(f"{path}: nested too deeply to be a {what}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise BundleError(f"{path}: not valid JSON ({exc})") from None
    check_header(doc, fmt, SCHEMA_VERSION, str(path), what, BundleError)
    return doc


def _stimulus(d, where: str, problems: list[str]) -> Stimulus | None:
    """A manifest's stimulus record, checked: everything the app uses, in range."""
    if not isinstance(d, dict):
        problems.append(f"{where}: must be a stimulus record, not {show(d)}")
        return None
    bad = []
    sid = d.get("id")
    if not (isinstance(sid, str) and re.fullmatch(ID_PATTERN, sid)):
        bad.append(f"id = {show(sid)}: must be letters, digits, - and _")
    elif d.get("file") != f"clips/{sid}.mp4":
        bad.append(f"file = {show(d.get('file'))}: must be clips/{sid}.mp4 (a clip inside the bundle's clips folder)")
    if not (isinstance(d.get("item"), str) and re.fullmatch(ID_PATTERN, d["item"])):
        bad.append(f"item = {show(d.get('item'))}: must be letters, digits, - and _")
    for name, ok, rule in (
            ("duration_s", _number(d.get("duration_s"), 0, MAX_CLIP_S), f"a number of seconds in (0, {MAX_CLIP_S:g}]"),
            ("fps", _number(d.get("fps"), 0, 240), "a number of frames/s in (0, 240]"),
            ("frames", _whole(d.get("frames")), "a whole number >= 1"),
            ("bytes", _whole(d.get("bytes")), "a whole number >= 1"),
            ("sha256", isinstance(d.get("sha256"), str) and re.fullmatch("[0-9a-f]{64}", d["sha256"]) is not None,
             "64 hexadecimal digits")):
        if not ok:
            bad.append(f"{name} = {show(d.get(name))}: must be {rule}")
    if bad:
        problems += [f"{where}.{b}" for b in bad]
        return None
    return Stimulus(sid, d["item"], d["file"], float(d["duration_s"]), int(d["frames"]), float(d["fps"]),
                    d["sha256"], int(d["bytes"]))


def _number(v, lo: float, hi: float) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo < v <= hi


def _whole(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 1


def manifest_problems(doc: dict, where: str) -> tuple[list[str], dict]:
    """Every problem of a manifest document that would stop or mislead the app (module docstring's
    fields, sizes, paths, groups, session settings); and the parsed parts when there are none."""
    problems: list[str] = []
    raw_stimuli = doc.get("stimuli")
    if not isinstance(raw_stimuli, list) or len(raw_stimuli) > MAX_STIMULI:
        problems.append(f"{where}: stimuli must be a list of at most {MAX_STIMULI:,} records")
        raw_stimuli = []
    stimuli = [_stimulus(d, f"{where}: stimuli[{k}]", problems) for k, d in enumerate(raw_stimuli)]
    practice = _stimulus(doc["practice"], f"{where}: practice", problems) if doc.get("practice") else None
    ids = [s.id for s in stimuli if s is not None] + ([practice.id] if practice else [])
    if len(set(ids)) != len(ids):
        problems.append(f"{where}: stimulus ids repeat")
    by_id = {s.id: s for s in stimuli if s is not None}
    groups: dict[int, tuple[str, ...]] = {}
    raw_groups = doc.get("groups")
    if not isinstance(raw_groups, list) or not raw_groups:
        problems.append(f"{where}: groups must list at least one participant group")
        raw_groups = []
    for k, g in enumerate(raw_groups):
        if not (isinstance(g, dict) and _whole(g.get("group")) and isinstance(g.get("stimuli"), list) and g["stimuli"]
                and all(isinstance(m, str) for m in g["stimuli"])):
            problems.append(f"{where}: groups[{k}] must be {{group: 1.., stimuli: [id, ...]}} with at least one id")
            continue
        unknown = [m for m in g["stimuli"] if m not in by_id]
        items = [by_id[m].item for m in g["stimuli"] if m in by_id]
        if unknown:
            problems.append(f"{where}: group {g['group']} lists unknown stimuli {', '.join(unknown[:5])}")
        elif len(set(items)) != len(items):
            problems.append(f"{where}: group {g['group']} shows one clip's content twice (items {', '.join(items)})")
        if g["group"] in groups:
            problems.append(f"{where}: group {g['group']} appears twice")
        groups[g["group"]] = tuple(g["stimuli"])
    if not isinstance(doc.get("study_id"), str) or not isinstance(doc.get("stimulus_set"), str):
        problems.append(f"{where}: study_id and stimulus_set must be text")
    problems += text_problems(doc.get("instructions", ""), doc.get("consent", ""), f"{where}: ")
    session = None
    try:
        session = SessionSettings.from_dict(doc.get("session"), f"{where}: session")
    except BundleError as exc:
        problems.append(str(exc))
    tests = tests_from_records(doc.get("tests"), by_id, f"{where}: tests", problems)
    return problems, {"stimuli": tuple(s for s in stimuli if s is not None), "practice": practice, "groups": groups,
                      "session": session, "tests": tests}


MAX_TESTS = 16


def tests_from_records(raw, by_id: Mapping[str, Stimulus], where: str, problems: list[str]) -> tuple[TestSpec, ...]:
    """The manifest's ``tests`` (module docstring), each checked on its own: known types the app
    runs, parameters in range, videos that are stimuli of the bundle, slots that exist, and for
    each item every slot once, or every pair of slots both ways for a PAIRED type
    (:mod:`stimuli.paradigms`)."""
    from conventions.paradigms import RUNNABLE

    if raw is None:
        return DETECTION_ONLY
    if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_TESTS:
        problems.append(f"{where}: must be a list of 1 to {MAX_TESTS} tests")
        return ()
    out = []
    for k, t in enumerate(raw):
        w = f"{where}[{k}]"
        test_type = t.get("type") if isinstance(t, dict) else None
        if test_type not in RUNNABLE:
            problems.append(f"{w}.type = {show(test_type)}: must be one of {', '.join(RUNNABLE)}")
            continue
        if test_type not in JUDGED:
            if set(t) != {"type"}:
                problems.append(f"{w}: the detection test takes its settings from session, not {sorted(t)}")
            out.append(TestSpec(test_type, TYPES[test_type].Params()))
            continue
        spec = _judged_test(t, test_type, by_id, w, problems)
        if spec is not None:
            out.append(spec)
    if [t.type for t in out].count("detection") > 1:
        problems.append(f"{where}: the detection test can run once per session")
    return tuple(out)


def _judged_test(t: dict, test_type: str, by_id: Mapping[str, Stimulus], w: str,
                 problems: list[str]) -> TestSpec | None:
    import itertools

    found: list[str] = []
    plugin = PLUGINS[test_type]  # what its record holds (stimuli.paradigms)
    extra = set(t) - {"type", "params", "slots", "clips"} - ({"reference"} if plugin.REFERENCE else set())
    if extra:
        found.append(f"{w}: unknown field(s) {', '.join(sorted(map(str, extra)))}")
    raw_params = t.get("params") if isinstance(t.get("params"), dict) else None
    if raw_params is None or set(raw_params) - set(TYPES[test_type].SHOWN):
        found.append(f"{w}.params: must be an object of {', '.join(TYPES[test_type].SHOWN)}")
        raw_params = {}
    params, bad = from_table(TYPES[test_type].Params, raw_params, f"{w}.params")
    found += bad
    slots = t.get("slots")
    if not (isinstance(slots, list) and 1 <= len(slots) <= 26 and all(
            isinstance(x, str) and re.fullmatch(ID_PATTERN, x) for x in slots) and len(set(slots)) == len(slots)):
        found.append(f"{w}.slots: must be a list of 1 to 26 distinct labels")
        slots = []
    clips, seen = [], set()
    raw_clips = t.get("clips")
    if not isinstance(raw_clips, list) or not 1 <= len(raw_clips) <= MAX_STIMULI:
        found.append(f"{w}.clips: must be a list of 1 to {MAX_STIMULI:,} videos")
        raw_clips = []
    for j, c in enumerate(raw_clips):
        cw = f"{w}.clips[{j}]"
        keys = {"clip", "item", "a", "stimulus_a"} | ({"b", "stimulus_b"} if plugin.PAIRED else set())
        if not isinstance(c, dict) or set(c) != keys or not all(
                isinstance(c[x], str) and re.fullmatch(ID_PATTERN, c[x]) for x in keys):
            found.append(f"{cw}: must be {{{', '.join(sorted(keys))}}}, each an id")
            continue
        stim = by_id.get(c["clip"])
        if stim is None:
            found.append(f"{cw}.clip = {show(c['clip'])}: not a stimulus of this bundle")
        elif stim.item != c["item"]:
            found.append(f"{cw}.item = {show(c['item'])}: the clip shows item {stim.item}")
        shown = (c["a"], c["b"]) if plugin.PAIRED else (c["a"],)
        if any(x not in slots for x in shown) or len(set(shown)) != len(shown):
            found.append(f"{cw}: slots {', '.join(shown)} must be distinct slots of the test")
        if not plugin.PAIRED and c["stimulus_a"] != c["clip"]:
            found.append(f"{cw}.stimulus_a: must be the clip itself")
        if (c["item"], shown) in seen:
            found.append(f"{cw}: item {c['item']} with {'/'.join(shown)} appears twice")
        seen.add((c["item"], shown))
        clips.append(TestClip(c["clip"], c["item"], c["a"], c.get("b"), c["stimulus_a"], c.get("stimulus_b")))
    items = sorted({c.item for c in clips})
    want = {(i, p) for i in items for p in (itertools.permutations(slots, 2) if plugin.PAIRED else
                                           ((x,) for x in slots))}
    if not found and seen != want:
        found.append(f"{w}.clips: every item needs {'every pair of slots both ways' if plugin.PAIRED else 'every slot'}"
                     f" once ({len(want - seen)} missing)")
    if plugin.PAIRED and len(slots) < 2:
        found.append(f"{w}.slots: a paired comparison needs at least two")
    reference = t.get("reference") if plugin.REFERENCE else {}
    if plugin.REFERENCE and not (isinstance(reference, dict) and set(reference) == set(items) and all(
            (i, c) in {(x.item, x.clip) for x in clips} for i, c in reference.items())):
        found.append(f"{w}.reference: must name, for each item, one of its clips")
    problems += found
    return None if found else TestSpec(test_type, params, tuple(slots), tuple(clips), dict(reference))


def read_manifest(bundle_dir: os.PathLike | str) -> Manifest:
    """The manifest of a bundle directory, checked (:func:`manifest_problems`; not the files'
    checksums: :func:`verify_bundle`)."""
    root = Path(bundle_dir)
    path = root / "manifest.json"
    doc = _load_json(path, MANIFEST_FORMAT, "bundle manifest", MAX_MANIFEST_BYTES)
    problems, parts = manifest_problems(doc, str(path))
    if problems:
        raise BundleError(f"{path}: {len(problems)} problem(s): " + "; ".join(problems[:20])
                          + ("; ..." if len(problems) > 20 else ""))
    return Manifest(root, doc["study_id"], doc["stimulus_set"], parts["stimuli"], parts["groups"], parts["practice"],
                    doc.get("instructions", ""), doc.get("consent", ""), parts["session"], doc, parts["tests"])


#: Names that belong with the experimenter, never in a bundle.
KEY_MATERIAL = ("key.json", "schedules.csv", "builds.jsonl", "previews", "archive", "key")


def _looks_like_key(p: Path) -> bool:
    from stimuli.bundle.key import KEY_FORMAT

    if p.name in KEY_MATERIAL or p.name.startswith("key-"):
        return True
    if p.is_file() and p.suffix == ".json" and p.stat().st_size < MAX_MANIFEST_BYTES * 4:
        try:
            return json.loads(p.read_text(encoding="utf-8")).get("format") == KEY_FORMAT
        except (ValueError, UnicodeDecodeError, AttributeError, RecursionError):
            return False
    return False


def verify_bundle(manifest: Manifest) -> None:
    """Raise BundleError naming every missing, extra, altered or misplaced file of the bundle:
    every clip must be the manifest's, a regular file inside the bundle's own ``clips`` folder
    (no links), and nothing else may be there; anything that looks like the key is named loudly.
    The manifest's ``stimulus_set`` must be the one its stimuli give (:func:`stimulus_set_id`)."""
    root = manifest.root
    clips = root / "clips"
    expected = {s.file: s for s in manifest.stimuli + ((manifest.practice,) if manifest.practice else ())}
    problems, key_like = [], []
    computed = stimulus_set_id(list(expected.values()))
    if manifest.stimulus_set != computed:  # logs and the key name the set: an edited one would pass for another build
        problems.append(f"stimulus_set {show(manifest.stimulus_set, 20)} is not the SHA-256 of the stimuli's ids and "
                        f"checksums ({computed[:12]}...): the manifest was edited")
    if clips.is_symlink() or root.is_symlink():
        problems.append(f"{'clips' if clips.is_symlink() else 'the bundle folder'} is a link; copy the files instead")
    for f, s in sorted(expected.items()):
        p = root / f
        if p.is_symlink():
            problems.append(f"clip {f} is a link, not a file of the bundle")
        elif not p.is_file():
            problems.append(f"missing clip {f}")
        elif not p.resolve().is_relative_to(clips.resolve()):
            problems.append(f"clip {f} lies outside the bundle's clips folder")
        elif p.stat().st_size != s.bytes or sha256_file(p) != s.sha256:
            problems.append(f"altered clip {f} (its SHA-256 differs from the manifest's)")
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if rel == "manifest.json" or rel in expected or (p.is_dir() and rel == "clips"):
            continue
        if _looks_like_key(p):
            key_like.append(rel)
        elif not p.is_dir() or not any(e.startswith(rel + "/") for e in expected):
            problems.append(f"extra file {rel} (not in the manifest)")
    if key_like:
        problems.insert(0, "KEY MATERIAL IN THE BUNDLE: " + ", ".join(key_like) + " (the key and the previews reveal "
                        "which intervals are predicted; remove them and keep them with the experimenter)")
    if problems:
        raise BundleError(f"{root}: the bundle does not match its manifest: " + "; ".join(problems))
