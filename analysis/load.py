"""Loading a study's key and session logs, with the checks an analyst needs before scoring.

A *session* is one participant's session number: all the logs of one start of the app and of its
resumptions. Rules, applied by :func:`load_sessions` (``docs/guide-analyst.md`` explains them):

**Refused** (:class:`StudyMismatchError` or :class:`~study_app.log.LogError`, naming the file, and
the line where it applies; nothing is reported until the input is put right):

- a log recorded with another stimulus set, or naming a clip the key lacks or with another SHA-256
  (a log of another build);
- a log whose hash chain breaks, whose participant field is not a pseudonymous code (a name), or
  with malformed records (:func:`study_app.log.read_log`);
- a copy: two logs with the same records, or the same records apart from the participant and
  session fields (a log copied under another participant code);
- a ``session_start`` whose clip order does not follow from its participant code and group (the
  seeded order of :mod:`study_app.session`): the log was copied under another code, or edited;
- a session run twice: a later log of a session that does not name the earlier ones it resumes;
- a log that resumes a log which is not among the inputs (supply every log of the session).

**Excluded**, with the reason, in :attr:`Sessions.excluded` (the report lists them):

- a session in which a clip was shown before an accepted consent was recorded (ethics: its data
  may not be used); the file and line of the first such clip are named;
- a later session of a participant: a participant's first session (the lowest session number
  with clip viewings) is scored; the first viewing of a clip already seen cannot be a first
  impression, so later sessions are left out whole.

**Not scored** (one clip viewing; the ``excluded`` column of the score table says why):

- a first viewing cut short (``clip_interrupted``, or started and never ended); practice clips;
- a viewing with an invalid mark: a press or release without a media time, with a media time
  before the clip's start or more than one frame past its end, a release earlier than its press, or
  a confirmed interval that is empty or outside the clip; the reason names the file and line.

**Clamped**: a mark time up to one frame period past the clip's end (the last frame is on screen
until the end) is set to the clip's duration; :attr:`Sessions.clamped` counts them.

**Incomplete**: a session without ``session_end`` (reason ``completed``): its completed clips are
scored, and it is listed in :attr:`Sessions.incomplete`. Logs written before the hash chain
existed (schema version 1) are read, and listed in :attr:`Sessions.unchained`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from conventions.errors import InputError
from stimuli.bundle import Key, read_key
from study_app.log import LogData, read_log
from study_app.session import clip_order

IDENTITY = ("participant", "session", "wall_time", "prev_sha256", "seq", "app_version")


class StudyMismatchError(InputError):
    """A log that does not belong to the key's stimulus set, a copied or edited log, or an
    incomplete set of logs."""


@dataclass(frozen=True)
class SessionId:
    participant: str
    session: int

    def __str__(self) -> str:
        return f"{self.participant} session {self.session}"


@dataclass
class Sessions:
    key: Key
    logs: list[LogData] = field(default_factory=list)  # the logs to score
    incomplete: list[SessionId] = field(default_factory=list)
    truncated: list[Path] = field(default_factory=list)
    excluded: list[tuple[SessionId, tuple[Path, ...], str]] = field(default_factory=list)
    invalid: dict[tuple[str, str, str], str] = field(default_factory=dict)  # (participant, clip, phase) -> why
    clamped: int = 0
    unchained: list[Path] = field(default_factory=list)
    files: int = 0

    @property
    def sessions(self) -> list[SessionId]:
        """The sessions scored (one per participant)."""
        return sorted({_sid(lg) for lg in self.logs}, key=lambda s: (s.participant, s.session))


def _sid(log: LogData) -> SessionId:
    return SessionId(log.participant, int(log.records[0]["session"]))


def _digest(log: LogData, *, identity: bool) -> str:
    recs = log.records if identity else [{k: v for k, v in r.items() if k not in IDENTITY} for r in log.records]
    return hashlib.sha256(json.dumps(recs, sort_keys=True).encode()).hexdigest()


def load_sessions(key_path, logs_dirs) -> Sessions:
    """The key and every ``*.jsonl`` log under ``logs_dirs`` (one folder or several), checked (see
    the module docstring)."""
    key = read_key(key_path)
    out = Sessions(key)
    dirs = [logs_dirs] if isinstance(logs_dirs, (str, Path)) else list(logs_dirs)
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such folder of session logs")
    paths = sorted({p for d in dirs for p in Path(d).rglob("*.jsonl")})
    if not paths:
        raise FileNotFoundError(f"no session logs (*.jsonl) under {', '.join(map(str, dirs))}")
    logs = []
    for path in paths:
        log = read_log(path)
        if log.records:
            _check_belongs(log, key)
            logs.append(log)
            out.truncated += [path] if log.truncated else []
            out.unchained += [] if log.chained else [path]
    out.files = len(logs)
    _check_copies(logs)
    by_session = _sessions(logs)
    first = {}
    for sid in sorted(by_session, key=lambda s: (s.participant, s.session)):
        group = by_session[sid]
        _check_resumes(sid, group)
        _check_order(group, key)
        why = _consent_problem(group)
        if why is None and sid.participant in first and _has_clips(group):
            why = f"a later session of {sid.participant}, whose session {first[sid.participant]} is scored"
        if why is not None:
            out.excluded.append((sid, tuple(lg.path for lg in group), why))
            continue
        if _has_clips(group):
            first.setdefault(sid.participant, sid.session)
        if not any(r["event"] == "session_end" and r["data"].get("reason") == "completed"
                   for lg in group for r in lg.records):
            out.incomplete.append(sid)
        for lg in group:
            out.logs.append(_validated(lg, key, out))
    return out


def _check_belongs(log: LogData, key: Key) -> None:
    path = log.path
    for k, r in enumerate(log.records):
        if r["stimulus_set"] != key.stimulus_set:
            raise StudyMismatchError(f"{path}:{k + 1}: recorded with stimulus set {str(r['stimulus_set'])[:12]}..., "
                                     f"not this key's {key.stimulus_set[:12]}... (a log from another build)")
        clip = r.get("clip")
        if clip is not None:
            entry = key.entries.get(clip)
            if entry is None:
                raise StudyMismatchError(f"{path}:{k + 1}: clip {clip} is not in the key")
            if entry.sha256 and r.get("clip_sha256") and r["clip_sha256"] != entry.sha256:
                raise StudyMismatchError(f"{path}:{k + 1}: clip {clip} was played with SHA-256 "
                                         f"{r['clip_sha256'][:12]}..., the key's is {entry.sha256[:12]}...")


def _check_copies(logs: list[LogData]) -> None:
    seen: dict[str, Path] = {}
    for log in logs:
        for identity in (True, False):
            d = ("=" if identity else "~") + _digest(log, identity=identity)
            if d in seen:
                what = "the same records" if identity else \
                    "the same records under another participant code or session: a copied log"
                raise StudyMismatchError(f"{log.path} duplicates {seen[d]} ({what}); remove the copy")
            seen[d] = log.path


def _sessions(logs: list[LogData]) -> dict[SessionId, list[LogData]]:
    by: dict[SessionId, list[LogData]] = {}
    for log in logs:
        by.setdefault(_sid(log), []).append(log)
    for group in by.values():
        group.sort(key=lambda lg: lg.path.name)  # the names carry the UTC start time
    return by


def _start(log: LogData) -> dict | None:
    return next((r for r in log.records if r["event"] == "session_start"), None)


def _check_resumes(sid: SessionId, group: list[LogData]) -> None:
    names = {lg.path.name for lg in group}
    for k, log in enumerate(group):
        start = _start(log)
        resumed = {Path(p).name for p in (start["data"].get("resumes", []) if start else [])}
        absent = sorted(resumed - names)
        if absent:
            raise StudyMismatchError(f"{log.path}: resumes {', '.join(absent)}, which is not among the logs given; "
                                     f"add it (every log of {sid} is needed to score it)")
        missing = [lg.path.name for lg in group[:k] if lg.path.name not in resumed]
        if missing:
            raise StudyMismatchError(f"{log.path}: {sid} was started afresh although {', '.join(missing)} exists "
                                     "(a resumed session names the logs it resumes); remove the session that should "
                                     "not count")


def _check_order(group: list[LogData], key: Key) -> None:
    groups = {int(g["group"]): list(g["stimuli"]) for g in key.raw.get("groups", [])}
    for log in group:
        start = _start(log)
        if start is None or not groups:
            continue
        data, pid = start["data"], log.participant
        g = data.get("group")
        if g not in groups:
            raise StudyMismatchError(f"{log.path}:{start['seq'] + 1}: group {g!r} is not one of the key's groups")
        order, seed = clip_order(groups[g], key.stimulus_set, pid)
        if data.get("order") != order or data.get("order_seed") != seed:
            raise StudyMismatchError(f"{log.path}:{start['seq'] + 1}: the clip order does not follow from participant "
                                     f"{pid} and group {g} (the log was copied under another code, or edited)")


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
