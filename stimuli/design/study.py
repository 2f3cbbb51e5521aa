"""The study definition: a TOML file the experimenter writes (format owned here).

Paths are relative to the TOML file, or start with ``data:`` for the data directory
(:func:`model.datadir.data_dir`). Times are in seconds. Unknown keys are errors (a typo must not
silently fall back to a default). Example: ``examples/demo-study.toml``.

Top level::

    study_id = "demo"            # letters, digits, - and _
    seed = 7                     # every random draw (schedules, idle layer) derives from it
    versions = 2                 # versions per clip = participant groups (Latin square)
    rig = "data:ict-facekit/FaceXModel"   # FaceXModel folder or .gltf/.glb/.vrm
    model = "bundled"            # or the path of a checkpoint (NAME.pt + NAME.json)
    driven_shapes = "model"      # shapes switched to the prediction: "model" (all it outputs),
                                 # a set name (paper22, facegood27) or a list of ARKit names
    instructions = "..."         # shown to participants before the practice clip
    consent = "..."              # consent text the app shows first

    [takes.NAME]                 # a recorded take: audio plus captured motion
    facegood = "1114_2_01"       # a FACEGOOD take in the data directory, or:
    audio = "take.wav"           # WAV/FLAC/OGG ...
    capture = "take.csv"         # Live Link Face CSV, track .npz, or a vertex capture .npy
    index_map = "map.txt"        # vertex captures only: rig vertex of each captured vertex
    fit_shapes = "facegood27"    # vertex captures only: shapes to fit (a set name or a list)
    fps = 30.0                   # vertex captures only: the capture's frame rate

    [schedule]                   # defaults for every clip (stimuli.design.schedule.ScheduleParams)
    count = 2
    min_duration = 2.0 ...

    [render]                     # stimuli.rendering.render.RenderSettings: width, height, fps, supersample, workers
    [encode]                     # stimuli.rendering.encode.EncodeSettings: crf, preset
    [idle]                       # IdleParams: blink_rate_per_min, head_motion_deg ...
    [session]                    # for the app: phases, break_every, mark_key

    [conditions.NAME]            # optional: the systems compared, in this order (default: one
                                 # condition "model", the `model` above); see ConditionSpec
    source = "model"             # "model", "ridge", "tracks", "command" or "mismatched"

    [[tests]]                    # optional: the perceptual tests, in the order they run (default:
    type = "detection"           # the paper's detection test alone); or a judged type with its
                                 # parameters (conventions.paradigms: "ab", "rating", "mushra",
                                 # "real_or_generated", "ccr"; their stimuli: stimuli.paradigms)

    [practice]                   # one clip, same keys as a [[clips]] table
    [[clips]]
    name = "monologue"           # the experimenter's label; never shown to participants
    take = "NAME"
    start = 5.0                  # seconds in the take
    end = 25.0
    [clips.schedule]             # optional per-clip overrides of [schedule]

A two-person dialogue gives ``other_audio`` (the other party's voice) and ``turns`` instead of
``start``/``end``: the clip is the turns played one after another; an avatar turn is a stretch of
the take, an other turn a stretch of ``other_audio`` during which the avatar listens (captured
mouth at rest, blended over the crossfade at each turn edge)::

    other_audio = "data:librispeech/198-209-0000.ogg"
    turns = [{speaker = "avatar", start = 40.0, end = 48.0},
             {speaker = "other", start = 0.0, end = 6.5},
             {speaker = "avatar", start = 48.0, end = 56.0}]
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from conventions.errors import InputError
from conventions.paradigms import TYPES as paradigm_types
from conventions.paradigms import parse_tests
from conventions.settings import from_table, problems, setting, show
from stimuli.bundle.manifest import DEFAULT_CONDITION, SessionSettings, text_problems
from stimuli.design.schedule import ScheduleError, ScheduleParams
from stimuli.rendering.encode import EncodeSettings
from stimuli.rendering.render import RenderSettings

ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


class StudyError(InputError):
    """A study definition that is malformed or names inputs that cannot be used; lists every problem."""

    def __init__(self, path, problems: list[str]):
        self.problems = list(problems)
        head = f"{path}: {len(self.problems)} problem(s) in the study definition:"
        super().__init__("\n  - ".join([head, *self.problems]))


@dataclass(frozen=True)
class IdleParams:
    """The idle layer's settings (:mod:`stimuli.composition.idle` draws blinks and head motion from
    them)."""

    blink_rate_per_min: float = setting(17.0, ge=0, le=60, unit="blinks/min")
    blink_min_s: float = setting(0.15, ge=0.05, le=1, unit="seconds")
    blink_max_s: float = setting(0.30, ge=0.05, le=1, unit="seconds")
    head_motion_deg: float = setting(1.2, ge=0, le=10, unit="degrees")  # sd of each rotation angle
    head_motion_hz: float = setting(0.5, gt=0, le=5, unit="Hz")  # highest frequency of the synthetic head motion

    def as_dict(self) -> dict:
        return asdict(self)

    def check(self, where: str = "idle") -> None:
        """Raise InputError naming every setting out of its type or range."""
        bad = problems(self, where)
        if not bad and self.blink_min_s > self.blink_max_s:
            bad.append(f"{where}: blink_min_s ({self.blink_min_s:g} s) must not exceed blink_max_s "
                       f"({self.blink_max_s:g} s)")
        if bad:
            raise InputError("; ".join(bad))


@dataclass(frozen=True)
class Turn:
    speaker: str  # "avatar" or "other"
    start: float  # seconds in that speaker's source
    end: float

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class ClipSpec:
    """One clip: a stretch of a take, or a dialogue of turns."""

    name: str
    take: str
    turns: tuple[Turn, ...]
    other_audio: Path | None
    schedule: ScheduleParams
    where: str = ""  # "clips[0]" for messages

    @property
    def duration(self) -> float:
        """Nominal seconds (before snapping each turn to whole frames)."""
        return sum(t.duration for t in self.turns)

    @property
    def is_dialogue(self) -> bool:
        return self.other_audio is not None


@dataclass(frozen=True)
class TakeSpec:
    name: str
    facegood: str | None = None
    audio: Path | None = None
    capture: Path | None = None
    index_map: Path | None = None
    fit_shapes: str | tuple[str, ...] = "facegood27"
    fps: float = 30.0

    @property
    def kind(self) -> str:
        if self.facegood:
            return "facegood"
        return "vertices" if self.capture is not None and self.capture.suffix.lower() == ".npy" else "track"


CONDITION_SOURCES = ("model", "ridge", "tracks", "command", "mismatched")
CONDITION_KEYS = {"model": {"source", "model"}, "ridge": {"source", "ridge"}, "tracks": {"source", "tracks", "fps"},
                  "command": {"source", "command", "output", "timeout_s"},
                  "mismatched": {"source", "of", "take"}}


@dataclass(frozen=True)
class ConditionSpec:
    """A source of predicted tracks (a ``[conditions.NAME]`` table)::

        source = "model"        model = "bundled" or a checkpoint (default: the study's `model`)
        source = "ridge"        the ridge-regression baseline on the study model's features
                                (model/ridge.py); ridge = a baseline .npz (default: the bundled one,
                                fitted for the bundled model)
        source = "tracks"       tracks = {TAKE = "file", ...}: a precomputed track for every take a
                                clip uses (.npz, Audio2Face .json, Live Link Face .csv or a plain CSV
                                with a time or frame column); fps = frame rate of frame-numbered files
        source = "command"      command = "my-model {audio} {out}": run once per take's audio (a WAV
                                at the take's rate), writing a track to {out}; output = "npz", "json"
                                or "csv" ({out}'s extension); timeout_s = 600
        source = "mismatched"   a positive control: another take's speech motion; of = "capture"
                                (default) or "prediction" (the model's prediction of that take);
                                take = the other take (default: the next take in the file, cyclically)
    """

    name: str
    source: str = "model"
    model: Path | None = None  # source "model": None = the study's model
    ridge: Path | None = None  # source "ridge": None = the bundled baseline
    tracks: dict[str, Path] = field(default_factory=dict)
    fps: float | None = None
    command: str = ""
    output: str = "npz"
    timeout_s: float = 600.0
    of: str = "capture"
    take: str | None = None
    where: str = ""


@dataclass(frozen=True)
class Study:
    path: Path
    study_id: str
    seed: int
    versions: int
    rig: Path
    model: Path | None  # None: the bundled model
    driven_shapes: str | tuple[str, ...]
    takes: dict[str, TakeSpec]
    clips: tuple[ClipSpec, ...]
    practice: ClipSpec | None
    render: RenderSettings = RenderSettings()
    encode: EncodeSettings = EncodeSettings()
    idle: IdleParams = IdleParams()
    session: SessionSettings = SessionSettings()
    instructions: str = ""
    consent: str = ""
    data_dir: Path | None = None
    schedule: ScheduleParams = field(default_factory=ScheduleParams)
    conditions: tuple[ConditionSpec, ...] = (ConditionSpec(DEFAULT_CONDITION),)
    # the perceptual tests in the order they run: (type, its Params) (conventions.paradigms)
    tests: tuple[tuple[str, object], ...] = (("detection", paradigm_types["detection"].Params()),)


def _dataclass_from(cls, table, where: str, problems: list[str], base=None):
    """An instance of the settings dataclass ``cls`` from a TOML table, every problem (unknown key,
    wrong type, out of range) listed with its table and key (:mod:`conventions.settings`). For
    schedules, giving one of ``count`` and ``fraction`` unsets the other."""
    if isinstance(table, dict) and cls is ScheduleParams:
        table = dict(table)
        if "fraction" in table and "count" not in table:
            table["count"] = None
        if "count" in table and "fraction" not in table:
            table["fraction"] = None
    value, found = from_table(cls, table, where, base=base)
    problems += found
    return value


def _number(table, key, where, problems, kind=float, required=True, default=None):
    if key not in table:
        if required:
            problems.append(f"{where}.{key}: missing")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (kind is int and not isinstance(v, int)) \
            or not math.isfinite(v):
        problems.append(f"{where}.{key} = {show(v)}: must be a {'whole number' if kind is int else 'finite number'}")
        return default
    return kind(v)


class _Resolver:
    def __init__(self, base: Path, data_dir: Path | None):
        self.base, self.data = base, data_dir

    def __call__(self, value, where: str, problems: list[str], must_exist: bool = True) -> Path | None:
        if not isinstance(value, str) or not value:
            problems.append(f"{where} = {value!r}: must be a path (text)")
            return None
        if value.startswith("data:"):
            if self.data is None:
                from model.datadir import data_dir

                try:
                    self.data = data_dir()
                except Exception as exc:  # noqa: BLE001 - report, do not crash
                    problems.append(f"{where} = {value!r}: no data directory ({exc})")
                    return None
            path = self.data / value[5:].lstrip("/")
        else:
            path = Path(value).expanduser()
            path = path if path.is_absolute() else self.base / path
        if must_exist and not path.exists():
            problems.append(f"{where} = {value!r}: file not found ({path})")
        return path


def _clip(table: dict, where: str, default: ScheduleParams, resolve: _Resolver, problems: list[str]) -> ClipSpec | None:
    allowed = {"name", "take", "start", "end", "other_audio", "turns", "schedule"}
    for key in table:
        if key not in allowed:
            problems.append(f"{where}.{key}: unknown key (known: {', '.join(sorted(allowed))})")
    name = table.get("name", where)
    if not isinstance(name, str) or not ID_PATTERN.match(name):
        problems.append(f"{where}.name = {name!r}: use letters, digits, - and _ (up to 64)")
    take = table.get("take")
    if not isinstance(take, str):
        problems.append(f"{where}.take: missing (the name of a [takes.NAME] table)")
    sched = _dataclass_from(ScheduleParams, table.get("schedule", {}), f"{where}.schedule", problems, base=default)
    other = None
    if "turns" in table:
        if "start" in table or "end" in table:
            problems.append(f"{where}: give either start/end or turns, not both")
        if "other_audio" not in table:
            problems.append(f"{where}: turns need other_audio (the other party's voice)")
        else:
            other = resolve(table["other_audio"], f"{where}.other_audio", problems)
        turns = []
        for k, t in enumerate(table["turns"] if isinstance(table["turns"], list) else []):
            w = f"{where}.turns[{k}]"
            if not isinstance(t, dict) or t.get("speaker") not in ("avatar", "other"):
                problems.append(f"{w}: needs speaker = \"avatar\" or \"other\", start and end")
                continue
            s, e = _number(t, "start", w, problems), _number(t, "end", w, problems)
            if s is not None and e is not None:
                if not (0 <= s < e):
                    problems.append(f"{w}: start {s:g} and end {e:g} must satisfy 0 <= start < end")
                turns.append(Turn(t["speaker"], s, e))
        if not any(t.speaker == "avatar" for t in turns):
            problems.append(f"{where}.turns: no avatar turn")
    else:
        if "other_audio" in table:
            problems.append(f"{where}.other_audio needs turns (when each party speaks)")
        s, e = _number(table, "start", where, problems), _number(table, "end", where, problems)
        turns = []
        if s is not None and e is not None:
            if not (0 <= s < e):
                problems.append(f"{where}: start {s:g} and end {e:g} must satisfy 0 <= start < end")
            turns = [Turn("avatar", s, e)]
    try:
        sched.check(f"{where}.schedule")
    except ScheduleError as exc:
        problems.append(str(exc))
    return ClipSpec(name if isinstance(name, str) else where, take if isinstance(take, str) else "", tuple(turns),
                    other, sched, where)


TOP_KEYS = {"study_id", "seed", "versions", "rig", "model", "driven_shapes", "instructions", "consent", "takes",
            "schedule", "render", "encode", "idle", "session", "practice", "clips", "conditions", "tests"}
TAKE_KEYS = ("facegood", "audio", "capture", "index_map", "fit_shapes", "fps")


def load_study(path, *, data_dir=None) -> Study:
    """Parse and check a study TOML (files named must exist); raises :class:`StudyError`."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(path, ["file not found"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(path, [f"not valid TOML: {exc}"]) from None
    problems: list[str] = []
    resolve = _Resolver(path.parent.resolve(), Path(data_dir) if data_dir else None)
    for key in doc:
        if key not in TOP_KEYS:
            problems.append(f"{key}: unknown key (known: {', '.join(sorted(TOP_KEYS))})")
    top = _top(doc, resolve, problems)
    takes = _takes(doc.get("takes") or {}, resolve, problems)
    schedule = _dataclass_from(ScheduleParams, doc.get("schedule", {}), "schedule", problems, base=ScheduleParams())
    clips, practice = _clips(doc, schedule, resolve, takes, problems)
    settings = _settings(doc, problems)
    conditions = _conditions(doc.get("conditions"), resolve, takes, clips, practice, problems)
    tests = _tests(doc.get("tests"), [c.name for c in conditions], problems)
    if problems:
        raise StudyError(path, problems)
    return Study(path=path, **top, takes=takes, clips=tuple(clips), practice=practice, **settings,
                 instructions=doc.get("instructions", ""), consent=doc.get("consent", ""), data_dir=resolve.data,
                 schedule=schedule, conditions=conditions, tests=tuple(tests))


def _tests(entries, conditions: list[str], problems: list[str]) -> list:
    """The ``[[tests]]`` list (conventions.paradigms); the conditions they name must be the study's,
    and each judged type's plugin checks its own (:mod:`stimuli.paradigms`)."""
    from stimuli.paradigms import PLUGINS

    tests, found = parse_tests(entries)
    problems += found
    for i, (test_type, params) in enumerate(tests, 1):
        unknown = [c for c in getattr(params, "conditions", ()) if c not in conditions]
        if unknown:
            problems.append(f"tests[{i}].conditions: {', '.join(map(repr, unknown))} not among the study's "
                            f"conditions ({', '.join(conditions)})")
        if test_type in PLUGINS:
            problems += PLUGINS[test_type].study_problems(params, conditions, f"tests[{i}]")
    return tests


def _conditions(tables, resolve: _Resolver, takes: dict, clips: list, practice, problems: list[str]
                ) -> tuple[ConditionSpec, ...]:
    """The [conditions.NAME] tables, checked (every take a clip uses needs a track from each)."""
    if tables is None:
        return (ConditionSpec(DEFAULT_CONDITION),)
    if not isinstance(tables, dict) or not tables:
        problems.append("conditions: must hold at least one [conditions.NAME] table")
        return (ConditionSpec(DEFAULT_CONDITION),)
    used = sorted({c.take for c in [*clips, *([practice] if practice else [])] if c.take})
    out = []
    for name, t in tables.items():
        where = f"conditions.{name}"
        if not ID_PATTERN.match(name):
            problems.append(f"{where}: use letters, digits, - and _ (up to 64) in a condition's name")
        elif name == "captured":
            problems.append(f"{where}: 'captured' is reserved (the analysis's name for the captured motion)")
        if not isinstance(t, dict):
            problems.append(f"{where}: must be a table")
            continue
        source = t.get("source")
        if source not in CONDITION_SOURCES:
            problems.append(f"{where}.source = {show(source)}: must be one of {', '.join(CONDITION_SOURCES)}")
            continue
        for key in sorted(set(t) - CONDITION_KEYS[source]):
            problems.append(f"{where}.{key}: unknown key for source = {source!r} "
                            f"(known: {', '.join(sorted(CONDITION_KEYS[source]))})")
        spec = ConditionSpec(name, source, where=where)
        if source == "model" and t.get("model", "bundled") != "bundled":
            p = resolve(t["model"], f"{where}.model", problems, must_exist=False)
            if p is not None:
                p = p.with_suffix(".pt") if p.suffix != ".pt" else p
                if not p.exists():
                    problems.append(f"{where}.model = {t['model']!r}: checkpoint not found ({p})")
            spec = ConditionSpec(name, source, model=p, where=where)
        elif source == "ridge" and "ridge" in t:
            spec = ConditionSpec(name, source, ridge=resolve(t["ridge"], f"{where}.ridge", problems), where=where)
        elif source == "tracks":
            files = t.get("tracks")
            if not isinstance(files, dict):
                problems.append(f"{where}.tracks: missing (a table: take name = track file)")
                files = {}
            for take in sorted(set(files) - set(takes)):
                problems.append(f"{where}.tracks.{take}: no such take (takes: {', '.join(takes) or 'none'})")
            for take in used:
                if take not in files:
                    problems.append(f"{where}.tracks: no track for take {take!r}, which a clip uses")
            paths = {k: resolve(v, f"{where}.tracks.{k}", problems) for k, v in files.items() if k in takes}
            fps = _number(t, "fps", where, problems, required=False)
            if fps is not None and not 0 < fps <= 1000:
                problems.append(f"{where}.fps = {fps!r}: must be a frame rate in (0, 1000]")
            spec = ConditionSpec(name, source, tracks={k: v for k, v in paths.items() if v is not None}, fps=fps,
                                 where=where)
        elif source == "command":
            command, output = t.get("command"), t.get("output", "npz")
            if not isinstance(command, str) or "{audio}" not in command or "{out}" not in command:
                problems.append(f"{where}.command = {show(command)}: must be text with {{audio}} and {{out}} in it")
                command = ""
            if output not in ("npz", "json", "csv"):
                problems.append(f"{where}.output = {show(output)}: must be 'npz', 'json' or 'csv'")
            timeout = _number(t, "timeout_s", where, problems, required=False, default=600.0)
            if timeout is not None and not 0 < timeout <= 86400:
                problems.append(f"{where}.timeout_s = {timeout!r}: must be in (0, 86400] seconds")
            spec = ConditionSpec(name, source, command=command, output=str(output), timeout_s=float(timeout or 600),
                                 where=where)
        elif source == "mismatched":
            of, take = t.get("of", "capture"), t.get("take")
            if of not in ("capture", "prediction"):
                problems.append(f"{where}.of = {show(of)}: must be 'capture' or 'prediction'")
            if take is not None and take not in takes:
                problems.append(f"{where}.take = {show(take)}: no such take (takes: {', '.join(takes) or 'none'})")
            if take is None and len(takes) < 2:
                problems.append(f"{where}: a mismatched control needs a second take whose speech it shows")
            spec = ConditionSpec(name, source, of=str(of), take=take, where=where)
        out.append(spec)
    return tuple(out)


def _top(doc: dict, resolve: _Resolver, problems: list[str]) -> dict:
    """study_id, seed, versions, rig, model and driven_shapes."""
    study_id = doc.get("study_id")
    if not isinstance(study_id, str) or not ID_PATTERN.match(study_id):
        problems.append(f"study_id = {study_id!r}: use letters, digits, - and _ (up to 64)")
    seed = _number(doc, "seed", "study", problems, int)
    versions = _number(doc, "versions", "study", problems, int)
    if versions is not None and versions < 1:
        problems.append(f"versions = {versions}: must be >= 1")
    rig = resolve(doc.get("rig", "data:ict-facekit/FaceXModel"), "rig", problems)
    model_path = None
    if doc.get("model", "bundled") != "bundled":
        p = resolve(doc["model"], "model", problems, must_exist=False)
        if p is not None:
            p = p.with_suffix(".pt") if p.suffix != ".pt" else p
            if not p.exists():
                problems.append(f"model = {doc['model']!r}: checkpoint not found ({p})")
            model_path = p
    driven = doc.get("driven_shapes", "model")
    driven = tuple(driven) if isinstance(driven, list) else driven
    return {"study_id": study_id, "seed": seed, "versions": versions, "rig": rig, "model": model_path,
            "driven_shapes": driven}


def _takes(tables: dict, resolve: _Resolver, problems: list[str]) -> dict[str, TakeSpec]:
    takes = {}
    for name, t in tables.items():
        where = f"takes.{name}"
        if not isinstance(t, dict):
            problems.append(f"{where}: must be a table")
            continue
        for key in sorted(set(t) - set(TAKE_KEYS)):
            problems.append(f"{where}.{key}: unknown key (known: {', '.join(TAKE_KEYS)})")
        if "facegood" in t:
            if "audio" in t or "capture" in t:
                problems.append(f"{where}: give facegood or audio + capture, not both")
            for key in sorted(set(t) & {"index_map", "fit_shapes", "fps"}):
                problems.append(f"{where}.{key} = {show(t[key])}: applies to vertex captures (audio + capture) only; "
                                "a FACEGOOD take has its own frame rate and shapes")
            takes[name] = TakeSpec(name, facegood=str(t["facegood"]))
        elif "audio" in t and "capture" in t:
            takes[name] = TakeSpec(name, audio=resolve(t["audio"], f"{where}.audio", problems),
                                   capture=resolve(t["capture"], f"{where}.capture", problems),
                                   index_map=resolve(t["index_map"], f"{where}.index_map", problems)
                                   if "index_map" in t else None,
                                   fit_shapes=tuple(t["fit_shapes"]) if isinstance(t.get("fit_shapes"), list)
                                   else str(t.get("fit_shapes", "facegood27")),
                                   fps=_take_fps(t, where, problems))
        else:
            problems.append(f"{where}: needs facegood = \"TAKE\" or both audio and capture")
    return takes


def _take_fps(t: dict, where: str, problems: list[str]) -> float:
    fps = _number(t, "fps", where, problems, required=False, default=30.0)
    if not 0 < fps <= 240:
        problems.append(f"{where}.fps = {fps!r}: must be a number of frames/s in (0, 240]")
    return fps


def _clips(doc: dict, schedule: ScheduleParams, resolve: _Resolver, takes: dict,
           problems: list[str]) -> tuple[list[ClipSpec], ClipSpec | None]:
    raw_clips = doc.get("clips", [])
    if not isinstance(raw_clips, list) or not raw_clips:
        problems.append("clips: no [[clips]] tables")
        raw_clips = []
    clips = [_clip(c, f"clips[{k}]", schedule, resolve, problems) for k, c in enumerate(raw_clips)]
    practice = _clip(doc["practice"], "practice", schedule, resolve, problems) if "practice" in doc else None
    names = [c.name for c in clips]
    for n in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"clips: the name {n!r} is used more than once")
    for c in clips + ([practice] if practice else []):
        if c.take and c.take not in takes:
            problems.append(f"{c.where}.take = {c.take!r}: no such take (takes: {', '.join(takes) or 'none'})")
    return clips, practice


def _settings(doc: dict, problems: list[str]) -> dict:
    """The [render], [idle], [session] and [encode] tables, checked."""
    render = _dataclass_from(RenderSettings, doc.get("render", {}), "render", problems)
    idle = _dataclass_from(IdleParams, doc.get("idle", {}), "idle", problems)
    for settings in (render, idle):
        try:
            settings.validate() if settings is render else settings.check()
        except InputError as exc:
            problems.append(str(exc))
    session = _dataclass_from(SessionSettings, doc.get("session", {}), "session", problems)
    problems += text_problems(doc.get("instructions", ""), doc.get("consent", ""), "")
    encode = _dataclass_from(EncodeSettings, doc.get("encode", {}), "encode", problems)
    return {"render": render, "idle": idle, "session": session, "encode": encode}
