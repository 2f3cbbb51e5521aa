"""Session logs: one append-only JSON Lines file per session start (format owned here).

Every event is one line, written, flushed and ``fsync``-ed before :meth:`SessionLog.write` returns,
so a crash or a forced quit loses at most the event being written. A file is never reopened or
overwritten: each start of the app creates a new file (``open(..., "x")``); a resumed session is a
new file that names the one it resumes. :func:`read_log` is the reader ``analysis`` uses.

Every record is made by :func:`make_record` (the app's :class:`SessionLog`, the browser
server and the simulated observers of ``analysis`` all use it). Record fields
(``format = "facestudy.session-log"``, ``schema_version = 1``; logs written before the format
marker was unified say ``schema = "facestudy.session-log"``, and are read alike)::

    seq           0, 1, 2, ... within the file
    event         session_start | consent | instructions | clip_start | mark_press |
                  mark_release | clip_end | clip_interrupted | intervals_final | break_start |
                  break_end | session_end
    app_version   the facestudy version that wrote it
    participant   pseudonymous id (validated by the app; never a name)
    session       session number (1, 2, ...)
    stimulus_set  the bundle's stimulus set id (manifest.json)
    clip          stimulus id, or null outside a clip
    clip_sha256   the clip file's SHA-256, or null
    phase         "first" | "repeated" | null
    media_time_us presentation time in microseconds of the frame on screen when the event arrived
                  (QVideoFrame.startTime of the last frame delivered), or null
    monotonic_ns  time.monotonic_ns() when the event arrived
    wall_time     UTC, ISO 8601 with milliseconds
    data          event-specific fields, e.g. session_start: {group, order, order_seed, resumes};
                  consent: {accepted}; intervals_final: {intervals_us: [[start, end], ...]}

A reader accepts a file whose last line is cut short (the app was killed while writing it): that
line is dropped and reported as ``truncated``; a malformed line anywhere else is an error naming it.
"""

from __future__ import annotations

import datetime
import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from conventions.errors import InputError
from conventions.files import fsync_dir
from conventions.formats import check_header, header

FORMAT = "facestudy.session-log"
SCHEMA_VERSION = 1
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
                media_time_us: int | None = None, monotonic_ns: int, wall_time: str | None, data: dict) -> dict:
    """One session-log record (module docstring), checked: a known event and phase, a pseudonymous
    participant code."""
    if event not in EVENTS:
        raise LogError(f"unknown event {event!r}")
    if phase is not None and phase not in PHASES:
        raise LogError(f"unknown phase {phase!r}")
    return {**header(FORMAT, SCHEMA_VERSION), "seq": int(seq), "event": event, "app_version": app_version,
            "participant": check_participant(participant), "session": int(session), "stimulus_set": stimulus_set,
            "clip": clip, "clip_sha256": clip_sha256, "phase": phase,
            "media_time_us": None if media_time_us is None else int(media_time_us), "monotonic_ns": int(monotonic_ns),
            "wall_time": wall_time, "data": dict(data)}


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
        self._file = open(self.path, "x", encoding="utf-8")  # never overwrite
        fsync_dir(self.path.parent)

    @classmethod
    def create(cls, folder, participant: str, session: int, stimulus_set: str, *, durable: bool = True) -> SessionLog:
        """A new file ``FOLDER/<participant>/<participant>-s<session>-<UTC time>.jsonl``."""
        check_participant(participant)
        folder = Path(folder) / participant
        folder.mkdir(parents=True, exist_ok=True)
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
                          data=data)
        self._file.write(json.dumps(rec, separators=(",", ":")) + "\n")
        self._file.flush()
        if self.durable:
            os.fsync(self._file.fileno())
        self._seq += 1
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
    records: tuple[dict, ...]
    truncated: bool  # the last line was cut short and dropped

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
    records, truncated = [], False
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
        check_header(rec, FORMAT, SCHEMA_VERSION, f"{path}:{k + 1}", "session-log record", LogError)
        if rec["seq"] != len(records):
            raise LogError(f"{path}:{k + 1}: record number {rec['seq']} where {len(records)} was expected "
                           "(lines missing or reordered)")
        if rec["event"] not in EVENTS:
            raise LogError(f"{path}:{k + 1}: unknown event {rec['event']!r}")
        if records and (rec["participant"], rec["session"]) != (records[0]["participant"], records[0]["session"]):
            raise LogError(f"{path}:{k + 1}: participant/session changes within the file")
        records.append(rec)
    return LogData(path, tuple(records), truncated)
