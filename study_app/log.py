"""Session logs: one append-only JSON Lines file per session start (format owned here).

Every event is one line, written, flushed and ``fsync``-ed before :meth:`SessionLog.write` returns,
so a crash or a forced quit loses at most the event being written. A file is never reopened or
overwritten: each start of the app creates a new file (``O_CREAT | O_EXCL``, readable by its owner
only, in a participant folder likewise 0700); a resumed session is a new file that names the ones
it resumes, relative to the log folder. :func:`read_log` is the reader ``analysis`` uses.

**Hash chain** (``schema_version = 2``): every record carries ``prev_sha256``, the SHA-256 of the
previous line's bytes (UTF-8, without its newline); the first record's is the SHA-256 of the
file's name, which binds it to the participant, session and start time the name says. The reader
checks the chain and names the line where it breaks. It detects an edited, deleted, inserted or
reordered record and a renamed file; it cannot detect a cut after any record (a session that
simply ends early: the analysis lists it as incomplete), an edit of the last record, or a forger
who rewrites the whole file and recomputes the chain (that needs a key held elsewhere, which a lab
machine does not have). Logs of ``schema_version = 1`` have no chain and are read with
``chained = False``.

Every record is made by :func:`make_record` (the app's :class:`SessionLog`, the browser
server and the simulated observers of ``analysis`` all use it). Record fields
(``format = "facestudy.session-log"``, ``schema_version = 2``; logs of version 1 written before
the format marker was unified say ``schema = "facestudy.session-log"``, and are read alike)::

    seq           0, 1, 2, ... within the file
    prev_sha256   the hash chain (above); absent in version 1
    event         session_start | consent | instructions | clip_start | mark_press |
                  mark_release | clip_end | clip_interrupted | intervals_final | break_start |
                  break_end | session_end
    app_version   the facestudy version that wrote it
    participant   pseudonymous id (a code of 1-4 letters and 1-6 digits, checked by the app and the
                  reader; never a name)
    session       session number (1, 2, ...)
    stimulus_set  the bundle's stimulus set id (manifest.json)
    clip          stimulus id, or null outside a clip
    clip_sha256   the clip file's SHA-256, or null
    phase         "first" | "repeated" | null
    media_time_us presentation time in microseconds of the frame on screen when the event arrived
                  (QVideoFrame.startTime of the last frame delivered), or null
    monotonic_ns  time.monotonic_ns() when the event arrived
    wall_time     UTC, ISO 8601 with milliseconds
    data          event-specific fields, e.g. session_start: {group, order, order_seed, resumes
                  (earlier logs of this session, relative to the log folder), completed, phases,
                  audio {required, device}, screen {width, height, refresh_hz}, versions {...}};
                  consent: {accepted}; mark_press: {before_first_frame} when the key went down
                  before the clip's first frame was shown (then logged with that frame's time);
                  intervals_final: {intervals_us: [[start, end], ...], edges_live: [[start_live,
                  end_live], ...] (per interval, whether each edge was set while the clip played;
                  absent in logs written before it was recorded)}

A reader accepts a file whose last line is cut short (the app was killed while writing it): that
line is dropped and reported as ``truncated``; a malformed line anywhere else is an error naming it.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from conventions.errors import InputError
from conventions.files import fsync_dir, private_dir
from conventions.formats import check_header, header
from conventions.settings import show

FORMAT = "facestudy.session-log"
SCHEMA_VERSION = 2
EVENTS = ("session_start", "consent", "instructions", "clip_start", "mark_press", "mark_release", "clip_end",
          "clip_interrupted", "intervals_final", "break_start", "break_end", "session_end")
PHASES = ("first", "repeated")
REQUIRED = ("seq", "event", "app_version", "participant", "session", "stimulus_set", "clip", "clip_sha256", "phase",
            "media_time_us", "monotonic_ns", "wall_time", "data")
PARTICIPANT_PATTERN = re.compile(r"^[A-Za-z]{1,4}[0-9]{1,6}$")  # e.g. P017: a code, not a name


class LogError(InputError):
    """A session log that is malformed, from another schema version, or inconsistent."""


def check_participant(pid: str) -> str:
    """Return ``pid`` if it is a pseudonymous code (letters then digits, e.g. ``P017``)."""
    if not isinstance(pid, str) or not PARTICIPANT_PATTERN.match(pid):
        raise InputError(f"participant id {pid!r}: use a code of 1-4 letters and 1-6 digits (e.g. P017), not a name")
    return pid


def make_record(seq: int, event: str, *, participant: str, session: int, stimulus_set: str,
                app_version: str, clip: str | None = None, clip_sha256: str | None = None, phase: str | None = None,
                media_time_us: int | None = None, monotonic_ns: int, wall_time: str | None, data: dict,
                prev_sha256: str | None = None) -> dict:
    """One session-log record (module docstring), checked: a known event and phase, a pseudonymous
    participant code. ``prev_sha256``: the chain (:func:`line_sha256` of the previous line, or of
    the file's name for the first record); None for records that are never written to a file."""
    if event not in EVENTS:
        raise LogError(f"unknown event {event!r}")
    if phase is not None and phase not in PHASES:
        raise LogError(f"unknown phase {phase!r}")
    return {**header(FORMAT, SCHEMA_VERSION), "seq": int(seq), "prev_sha256": prev_sha256, "event": event,
            "app_version": app_version,
            "participant": check_participant(participant), "session": int(session), "stimulus_set": stimulus_set,
            "clip": clip, "clip_sha256": clip_sha256, "phase": phase,
            "media_time_us": None if media_time_us is None else int(media_time_us), "monotonic_ns": int(monotonic_ns),
            "wall_time": wall_time, "data": dict(data)}


def line_sha256(text: str) -> str:
    """SHA-256 (hex) of a line's (or a file name's) UTF-8 bytes: the hash chain's link."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def app_version() -> str:
    try:
        from importlib.metadata import version

        return version("facestudy")
    except Exception:  # noqa: BLE001 - running from a checkout without metadata
        return "unknown"


class SessionLog:
    """Appends events to a new log file; every record reaches the disk before ``write`` returns."""

    def __init__(self, path: Path, participant: str, session: int, stimulus_set: str, *, durable: bool = True):
        self.path = Path(path)
        self.durable = durable  # fsync every record (False only for generated logs, e.g. simulations)
        self.participant, self.session, self.stimulus_set = check_participant(participant), int(session), stimulus_set
        self.app_version = app_version()
        self._seq = 0
        self._prev = line_sha256(self.path.name)
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)  # never overwrite; owner only
        self._file = os.fdopen(fd, "w", encoding="utf-8")
        fsync_dir(self.path.parent)

    @classmethod
    def create(cls, folder, participant: str, session: int, stimulus_set: str, *, durable: bool = True) -> SessionLog:
        """A new file ``FOLDER/<participant>/<participant>-s<session>-<UTC time>.jsonl``."""
        check_participant(participant)
        if not Path(folder).exists():
            private_dir(folder)
        folder = private_dir(Path(folder) / participant)
        stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S%fZ")
        return cls(folder / f"{participant}-s{int(session):02d}-{stamp}.jsonl", participant, session, stimulus_set,
                   durable=durable)

    def write(self, event: str, *, clip: str | None = None, clip_sha256: str | None = None, phase: str | None = None,
              media_time_us: int | None = None, monotonic_ns: int | None = None, **data) -> dict:
        now = datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")
        rec = make_record(self._seq, event, participant=self.participant, session=self.session,
                          stimulus_set=self.stimulus_set, app_version=self.app_version, clip=clip,
                          clip_sha256=clip_sha256, phase=phase, media_time_us=media_time_us,
                          monotonic_ns=time.monotonic_ns() if monotonic_ns is None else monotonic_ns, wall_time=now,
                          data=data, prev_sha256=self._prev)
        line = json.dumps(rec, separators=(",", ":"))
        self._file.write(line + "\n")
        self._file.flush()
        if self.durable:
            os.fsync(self._file.fileno())
        self._seq += 1
        self._prev = line_sha256(line)
        return rec

    def close(self) -> None:
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass(frozen=True)
class LogData:
    path: Path
    records: tuple[dict, ...]  # record k is line k + 1 of the file
    truncated: bool  # the last line was cut short and dropped
    chained: bool = True  # the records carry a verified hash chain (schema_version 2)

    @property
    def participant(self) -> str | None:
        return self.records[0]["participant"] if self.records else None


def read_log(path) -> LogData:
    """Parse and check one session log (see the module docstring)."""
    path = Path(path)
    lines = path.read_text(encoding="utf-8").split("\n")
    ends_clean = lines[-1] == ""
    if ends_clean:
        lines = lines[:-1]
    records, truncated, versions = [], False, set()
    prev = line_sha256(path.name)
    for k, line in enumerate(lines):
        last = k == len(lines) - 1
        try:
            rec = json.loads(line)
        except ValueError:
            if last and not ends_clean:
                truncated = True
                break
            raise LogError(f"{path}:{k + 1}: not a JSON record") from None
        if not isinstance(rec, dict):
            raise LogError(f"{path}:{k + 1}: not a JSON object")
        missing = [f for f in REQUIRED if f not in rec]
        if missing:
            raise LogError(f"{path}:{k + 1}: missing field(s) {', '.join(missing)}")
        version = check_header(rec, FORMAT, SCHEMA_VERSION, f"{path}:{k + 1}", "session-log record", LogError)
        versions.add(version)
        if len(versions) > 1:
            raise LogError(f"{path}:{k + 1}: schema version {version} after records of another version")
        if version >= 2 and rec.get("prev_sha256") != prev:
            what = "the file was renamed or its first record replaced" if k == 0 else \
                f"line {k} was edited, removed or reordered"
            raise LogError(f"{path}:{k + 1}: the hash chain breaks here ({what})")
        prev = line_sha256(line)
        if rec["seq"] != len(records):
            raise LogError(f"{path}:{k + 1}: record number {rec['seq']} where {len(records)} was expected "
                           "(lines missing or reordered)")
        if rec["event"] not in EVENTS:
            raise LogError(f"{path}:{k + 1}: unknown event {rec['event']!r}")
        if records and (rec["participant"], rec["session"]) != (records[0]["participant"], records[0]["session"]):
            raise LogError(f"{path}:{k + 1}: participant/session changes within the file")
        _check_fields(rec, f"{path}:{k + 1}")
        records.append(rec)
    return LogData(path, tuple(records), truncated, chained=versions != {1})


def _check_fields(rec: dict, where: str) -> None:
    """The fields the analysis relies on have their types: a pseudonymous code, a session number,
    media times as whole microseconds or null."""
    if not isinstance(rec["participant"], str) or not PARTICIPANT_PATTERN.match(rec["participant"]):
        raise LogError(f"{where}: participant {show(rec['participant'])} is not a pseudonymous code (letters "
                       "then digits, e.g. P017); a log must never hold a name")
    if isinstance(rec["session"], bool) or not isinstance(rec["session"], int) or rec["session"] < 1:
        raise LogError(f"{where}: session {show(rec['session'])} is not a session number (1, 2, ...)")
    m = rec["media_time_us"]
    if m is not None and (isinstance(m, bool) or not isinstance(m, int)):
        raise LogError(f"{where}: media_time_us {show(m)} is not whole microseconds")
    if not isinstance(rec["data"], dict):
        raise LogError(f"{where}: data must be an object")
