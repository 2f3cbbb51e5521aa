"""Loading a study's key and session logs, with the checks an analyst needs before scoring.

A *session* is one participant's session number: all the logs of one start of the app and of its
resumptions. Every log is checked on its own, whatever its hash chain says (a forger can recompute
the chain): :func:`study_app.protocol.log.read_log` checks each record's fields, and each log is replayed
through the session plan (:class:`study_app.protocol.machine.SessionMachine`) that the app and the server
follow. One bad log never stops the analysis of the others. Rules, applied by
:func:`load_sessions` (``docs/guide-analyst.md`` explains them):

**Excluded**, with the reason, the file and, where it applies, the line, in
:attr:`Sessions.excluded` (the report lists them); the rest is analysed. With ``strict=True``
(``python -m analysis report --strict``) the problems marked *(refused when strict)* stop the
report instead, naming the file:

- a log that cannot be read, is larger than a session writes, is not UTF-8 or not strict JSON,
  whose hash chain breaks, whose participant field is not a pseudonymous code (a name), or with a
  malformed record *(refused when strict)*;
- a log recorded with another stimulus set, or naming a clip the key lacks or with another
  SHA-256 (a log of another build) *(refused when strict)*;
- a copy: a log with the same records as another, or the same records apart from the participant
  and session fields (a log copied under another participant code); the later one in name order
  is excluded *(refused when strict)*;
- a ``session_start`` whose clip order does not follow from its participant code and group (the
  seeded order of :mod:`study_app.protocol.session`): the log was copied under another code, or edited
  *(refused when strict)*;
- a log that leaves the session plan: an event the plan does not allow where it stands (the
  repeated viewing before the first, a second first viewing, a release without a press, a clip
  never started, anything after ``session_end``), for keys that record their groups (every build
  does) *(refused when strict)*;
- a conflicting log: a later log of a session that does not name the earlier ones it resumes (the
  session was run twice, or opened in two windows at once), a log that resumes a log which is not
  among the inputs, or one that resumes an excluded log *(refused when strict)*;
- a session in which a clip was shown before an accepted consent was recorded (ethics: its data
  may not be used); the file and line of the first such clip are named;
- a *silent* session, recorded without sound (``audio.required`` false in ``session_start``: the
  app's ``--without-audio``), unless ``include_silent`` (``--include-silent``): a speech study
  heard without sound is not the study; simulations and demos ask for it;
- a later session of a participant: a participant's first session (the lowest session number
  with clip viewings) is scored; the first viewing of a clip already seen cannot be a first
  impression, so later sessions are left out whole.

**Not scored** (one clip viewing; the ``excluded`` column of the score table says why):

- a first viewing cut short (``clip_interrupted``, or started and never ended); practice clips;
  one the online server refused as not watched is recorded as interrupted with the reason, which
  :attr:`Sessions.refused` lists;
- a viewing with an invalid mark: a press or release without a media time, with a media time
  before the clip's start or more than one frame past its end, a release earlier than its press, or
  a confirmed interval that is empty or outside the clip; the reason names the file and line.

**Clamped**: a mark time up to one frame period past the clip's end (the last frame is on screen
until the end) is set to the clip's duration; :attr:`Sessions.clamped` counts them.

**Incomplete**: a session without ``session_end`` (reason ``completed``): its completed clips are
scored, and it is listed in :attr:`Sessions.incomplete`. Logs written before the hash chain
existed (schema version 1) are read, and listed in :attr:`Sessions.unchained`.

**Flagged** (scored, and listed for the analyst to judge): sessions of different participants
started from one network address (the online server records a salted hash of it), in
:attr:`Sessions.shared_addresses`: one person with several platform accounts, or a household or
lab behind one address.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from conventions.errors import InputError
from stimuli.bundle.key import Key, read_key
from study_app.protocol.log import LogData, LogError, read_log
from study_app.protocol.machine import PlanError, SessionMachine, replay
from study_app.protocol.session import clip_order, session_steps

IDENTITY = ("participant", "session", "wall_time", "prev_sha256", "seq", "app_version")
_NAME = re.compile(r"^([A-Za-z]{1,4}[0-9]{1,6})-s([0-9]{2,})-")


class StudyMismatchError(InputError):
    """A log that does not belong to the key's stimulus set, a copied or edited log, or an
    incomplete set of logs."""


@dataclass(frozen=True)
class SessionId:
    participant: str
    session: int

    def __str__(self) -> str:
        return f"{self.participant} session {self.session}"


class Exclusion(NamedTuple):
    """A session or a log left out, and why (the reason names the file, and the line where it applies)."""

    session: str  # "P017 session 1"; for a log that cannot be read, what its file name says
    files: tuple[Path, ...]
    reason: str


@dataclass
class Sessions:
    key: Key
    logs: list[LogData] = field(default_factory=list)  # the logs to score
    incomplete: list[SessionId] = field(default_factory=list)
    truncated: list[Path] = field(default_factory=list)
    excluded: list[Exclusion] = field(default_factory=list)
    invalid: dict[tuple[str, str, str], str] = field(default_factory=dict)  # (participant, clip, phase) -> why
    clamped: int = 0
    unchained: list[Path] = field(default_factory=list)
    files: int = 0  # log files read and scored
    silent: list[SessionId] = field(default_factory=list)  # silent sessions scored (include_silent)
    refused: list[tuple[str, str, str]] = field(default_factory=list)  # (participant, clip, why): first viewings
    # the online server refused as not watched (recorded as interrupted, with why)
    shared_addresses: list[tuple[str, tuple[str, ...]]] = field(default_factory=list)  # address hash, participants

    @property
    def sessions(self) -> list[SessionId]:
        """The sessions scored (one per participant)."""
        return sorted({_sid(lg) for lg in self.logs}, key=lambda s: (s.participant, s.session))


def _sid(log: LogData) -> SessionId:
    return SessionId(log.participant, int(log.records[0]["session"]))


def _digest(log: LogData, *, identity: bool) -> str:
    recs = log.records if identity else [{k: v for k, v in r.items() if k not in IDENTITY} for r in log.records]
    return hashlib.sha256(json.dumps(recs, sort_keys=True).encode()).hexdigest()


def _session_of_file(path: Path) -> str:
    """What a log's file name says of its session (for a log that cannot be read)."""
    m = _NAME.match(path.name)
    return str(SessionId(m.group(1), int(m.group(2)))) if m else path.name


class _Refusals:
    """Exclusions, or (strict) refusals: one place decides which."""

    def __init__(self, out: Sessions, strict: bool):
        self.out, self.strict = out, strict

    def log(self, session: str, paths, exc: InputError) -> None:
        if self.strict:
            raise exc
        self.out.excluded.append(Exclusion(session, tuple(paths), str(exc)))

    def session(self, sid: SessionId, paths, why: str) -> None:
        self.out.excluded.append(Exclusion(str(sid), tuple(paths), why))


def load_sessions(key_path, logs_dirs, *, strict: bool = False, include_silent: bool = False) -> Sessions:
    """The key and every ``*.jsonl`` log under ``logs_dirs`` (one folder or several), checked (see
    the module docstring). ``strict``: refuse instead of excluding a log; ``include_silent``: score
    sessions recorded without sound."""
    key = read_key(key_path)
    out = Sessions(key)
    refuse = _Refusals(out, strict)
    dirs = [logs_dirs] if isinstance(logs_dirs, (str, Path)) else list(logs_dirs)
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such folder of session logs")
    paths = sorted({p for d in dirs for p in Path(d).rglob("*.jsonl")})
    if not paths:
        raise FileNotFoundError(f"no session logs (*.jsonl) under {', '.join(map(str, dirs))}")
    logs = []
    for path in paths:
        try:
            log = read_log(path)
            if log.records:
                _check_belongs(log, key)
        except (InputError, OSError) as exc:
            error = exc if isinstance(exc, InputError) else LogError(f"{path}: cannot be read ({exc})")
            refuse.log(_session_of_file(path), [path], error)
            continue
        if log.records:
            logs.append(log)
    logs = _without_copies(logs, refuse)
    by_session = _sessions(logs)
    first = {}
    for sid in sorted(by_session, key=lambda s: (s.participant, s.session)):
        group = by_session[sid]
        why = _consent_problem(group)
        if why is not None:
            refuse.session(sid, [lg.path for lg in group], why)
            continue
        group = _consistent(sid, group, key, refuse)
        if not group:
            continue
        if _silent(group) and not include_silent:
            refuse.session(sid, [lg.path for lg in group], "recorded without sound (the app's --without-audio): a "
                           "speech study must be heard; --include-silent scores it")
            continue
        if sid.participant in first and _has_clips(group):
            refuse.session(sid, [lg.path for lg in group],
                           f"a later session of {sid.participant}, whose session {first[sid.participant]} is scored")
            continue
        if _has_clips(group):
            first.setdefault(sid.participant, sid.session)
        if _silent(group):
            out.silent.append(sid)
        if not any(r["event"] == "session_end" and r["data"].get("reason") == "completed"
                   for lg in group for r in lg.records):
            out.incomplete.append(sid)
        for lg in group:
            out.logs.append(_validated(lg, key, out))
            out.refused += [(lg.participant, r["clip"], r["data"]["why"]) for r in lg.records
                            if r["event"] == "clip_interrupted" and isinstance(r["data"].get("why"), str)]
            out.truncated += [lg.path] if lg.truncated else []
            out.unchained += [] if lg.chained else [lg.path]
    out.files = len(out.logs)
    out.shared_addresses = _shared_addresses(out.logs)
    return out


def _consistent(sid: SessionId, group: list[LogData], key: Key, refuse: _Refusals) -> list[LogData]:
    """The session's logs that form one consistent chain of starts, in order: each resumes exactly
    the earlier ones kept, follows its clip order and the session plan; the others are excluded."""
    kept: list[LogData] = []
    dropped: dict[str, Path] = {}
    names = {lg.path.name for lg in group}
    for log in group:
        try:
            _check_resumes(sid, log, kept, names, dropped)
            _check_order(log, key)
            _check_plan(log, kept, key)
        except InputError as exc:
            refuse.log(str(sid), [log.path], exc)
            dropped[log.path.name] = log.path
            continue
        kept.append(log)
    return kept
def _check_belongs(log: LogData, key: Key) -> None:
    path = log.path
    for k, r in enumerate(log.records):
        if r["stimulus_set"] != key.stimulus_set:
            raise StudyMismatchError(f"{path}:{k + 1}: recorded with stimulus set {str(r['stimulus_set'])[:12]}..., "
                                     f"not this key's {key.stimulus_set[:12]}... (a log from another build)")
        clip = r.get("clip")
        if clip is not None:
            entry = key.entries.get(clip) or key.videos.get(clip)  # a judged test's video
            if entry is None:
                raise StudyMismatchError(f"{path}:{k + 1}: clip {clip} is not in the key")
            if entry.sha256 and r.get("clip_sha256") and r["clip_sha256"] != entry.sha256:
                raise StudyMismatchError(f"{path}:{k + 1}: clip {clip} was played with SHA-256 "
                                         f"{r['clip_sha256'][:12]}..., the key's is {entry.sha256[:12]}...")


def _without_copies(logs: list[LogData], refuse: _Refusals) -> list[LogData]:
    """The logs less copies of an earlier one (in name order), which are excluded."""
    seen: dict[str, Path] = {}
    kept = []
    for log in logs:
        digests = [("=" if identity else "~") + _digest(log, identity=identity) for identity in (True, False)]
        original = next((seen[d] for d in digests if d in seen), None)
        if original is not None:
            what = "the same records" if digests[0] in seen else \
                "the same records under another participant code or session: a copied log"
            refuse.log(str(_sid(log)), [log.path], StudyMismatchError(f"{log.path} duplicates {original} ({what}); "
                                                                       "remove the copy"))
            continue
        for d in digests:
            seen[d] = log.path
        kept.append(log)
    return kept


def _sessions(logs: list[LogData]) -> dict[SessionId, list[LogData]]:
    by: dict[SessionId, list[LogData]] = {}
    for log in logs:
        by.setdefault(_sid(log), []).append(log)
    for group in by.values():
        group.sort(key=lambda lg: lg.path.name)  # the names carry the UTC start time
    return by


def _start(log: LogData) -> dict | None:
    return next((r for r in log.records if r["event"] == "session_start"), None)


def _check_resumes(sid: SessionId, log: LogData, kept: list[LogData], names: set, dropped: dict) -> None:
    start = _start(log)
    resumed = {Path(p).name for p in (start["data"].get("resumes", []) if start else [])}
    bad = sorted(resumed & set(dropped))
    if bad:
        raise StudyMismatchError(f"{log.path}: resumes {', '.join(bad)}, which is excluded (see its reason); a "
                                 "session is scored from a consistent chain of logs only")
    absent = sorted(resumed - names)
    if absent:
        raise StudyMismatchError(f"{log.path}: resumes {', '.join(absent)}, which is not among the logs given; "
                                 f"add it (every log of {sid} is needed to score it)")
    missing = [lg.path.name for lg in kept if lg.path.name not in resumed]
    if missing:
        raise StudyMismatchError(f"{log.path}: {sid} was started afresh although {', '.join(missing)} exists "
                                 "(a resumed session names the logs it resumes; two starts at once, e.g. two "
                                 "windows, or a session run twice); remove the session that should not count")


def _groups(key: Key) -> dict[int, list[str]]:
    return {int(g["group"]): list(g["stimuli"]) for g in key.raw.get("groups", [])}


def _check_order(log: LogData, key: Key) -> None:
    groups = _groups(key)
    start = _start(log)
    if start is None or not groups:
        return
    data, pid = start["data"], log.participant
    g = data.get("group")
    if g not in groups:
        raise StudyMismatchError(f"{log.path}:{start['seq'] + 1}: group {g!r} is not one of the key's groups")
    order, seed = clip_order(groups[g], key.stimulus_set, pid)
    if data.get("order") != order or data.get("order_seed") != seed:
        raise StudyMismatchError(f"{log.path}:{start['seq'] + 1}: the clip order does not follow from participant "
                                 f"{pid} and group {g} (the log was copied under another code, or edited)")


def _check_plan(log: LogData, earlier: list[LogData], key: Key) -> None:
    """Replay the log through the session plan (the app's and the server's rules); its order was
    checked against the key's groups, so the plan is the one the participant was shown. Keys
    without groups (built by hand) give no plan, and are not replayed."""
    if not _groups(key):
        return
    data = log.records[0]["data"] if log.records[0]["event"] == "session_start" else {}
    if "order" not in data or "phases" not in data:
        raise StudyMismatchError(f"{log.path}:1: the log does not begin with a session_start naming its clip order "
                                 "and phases")
    practice = next((e.id for e in key.entries.values() if e.practice), None)
    exact = "break_every" in data  # logs that do not say where breaks fell may hold them between any two steps
    tests = tuple(t.spec for t in key.tests) or None
    steps, plan = session_steps(data["order"], tuple(data["phases"]), data.get("break_every", 0), practice=practice,
                                earlier=earlier, tests=tests, participant=log.participant,
                                stimulus_set=key.stimulus_set)
    machine = SessionMachine(steps, frozenset(plan.not_yet_recorded_interrupted(earlier)), free_breaks=not exact,
                             tests=tests or ())
    try:
        replay(machine, log.records, str(log.path))
    except PlanError as exc:
        raise StudyMismatchError(f"{exc} (the log leaves the session plan)") from None


def _silent(group: list[LogData]) -> bool:
    """Whether a session was recorded without sound (``audio.required`` false in a session_start)."""
    return any(r["event"] == "session_start" and (r["data"].get("audio") or {}).get("required") is False
               for lg in group for r in lg.records)


def _shared_addresses(logs: list[LogData]) -> list[tuple[str, tuple[str, ...]]]:
    by: dict[str, set[str]] = {}
    for lg in logs:
        for r in lg.records:
            if r["event"] == "session_start" and isinstance(r["data"].get("address"), str):
                by.setdefault(r["data"]["address"], set()).add(lg.participant)
    return sorted((a, tuple(sorted(p))) for a, p in by.items() if len(p) > 1)


def _consent_problem(group: list[LogData]) -> str | None:
    """Why the session may not be used: a clip shown before an accepted consent; else None."""
    consented = False
    for log in group:
        for k, r in enumerate(log.records):
            if r["event"] == "consent" and r["data"].get("accepted") is True:
                consented = True
            elif r["event"] == "clip_start" and not consented:
                return f"a clip was shown before consent was accepted ({log.path}:{k + 1})"
    return None


def _has_clips(group: list[LogData]) -> bool:
    return any(r["event"] == "clip_start" for lg in group for r in lg.records)


def _validated(log: LogData, key: Key, out: Sessions) -> LogData:
    """The log with mark times clamped (module docstring); invalid marks recorded in ``out.invalid``."""
    records = []
    for k, r in enumerate(log.records):
        where = f"{log.path}:{k + 1}"
        entry = key.entries.get(r.get("clip")) if r.get("clip") else None
        if entry is not None and r["event"] in ("mark_press", "mark_release", "intervals_final"):
            r, why = _clamped(r, entry, where, out)
            if why:
                out.invalid.setdefault((log.participant, entry.id, r.get("phase")), why)
        records.append(r)
    _check_pairs(log, records, out)
    return LogData(log.path, tuple(records), log.truncated, log.chained)


def _clamped(r: dict, entry, where: str, out: Sessions) -> tuple[dict, str | None]:
    end_us = int(round(entry.duration_s * 1e6))
    tolerance_us = int(round(1e6 / entry.fps))

    def fix(t):
        if not isinstance(t, int) or isinstance(t, bool) or t < 0 or t > end_us + tolerance_us:
            return None
        if t > end_us:
            out.clamped += 1
            return end_us
        return t

    if r["event"] != "intervals_final":
        t = fix(r["media_time_us"])
        if t is None:
            return r, f"invalid mark at {where}: media time {r['media_time_us']!r} us is not within the clip"
        return ({**r, "media_time_us": t} if t != r["media_time_us"] else r), None
    ivs = r["data"].get("intervals_us")
    if not isinstance(ivs, list):
        return r, f"invalid intervals at {where}: intervals_us must be a list"
    fixed = []
    for iv in ivs:
        a, b = (fix(iv[0]), fix(iv[1])) if isinstance(iv, list) and len(iv) == 2 else (None, None)
        if a is None or b is None or not a < b:
            return r, f"invalid interval {iv!r} at {where}: must be [start, end] in microseconds within the clip"
        fixed.append([a, b])
    return ({**r, "data": {**r["data"], "intervals_us": fixed}} if fixed != ivs else r), None


def _check_pairs(log: LogData, records: list[dict], out: Sessions) -> None:
    """A first-viewing release earlier than its press makes that viewing invalid."""
    press = {}
    for k, r in enumerate(records):
        if r.get("phase") != "first" or not isinstance(r.get("media_time_us"), int):
            continue
        if r["event"] == "mark_press":
            press[r["clip"]] = r["media_time_us"]
        elif r["event"] == "mark_release" and r["clip"] in press and r["media_time_us"] < press.pop(r["clip"]):
            out.invalid.setdefault((log.participant, r["clip"], "first"),
                                   f"invalid mark at {log.path}:{k + 1}: released before it was pressed")
