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
                  break_end | test_start | a judged type's record (conventions.paradigms
                  RECORDS: ab_choice, rating, real_or_generated, mushra_ratings, ccr_rating) |
                  session_end
    app_version   the facestudy version that wrote it
    participant   pseudonymous id (a code of 1-4 letters and 1-6 digits, checked by the app and the
                  reader; never a name)
    session       session number (1, 2, ...)
    stimulus_set  the bundle's stimulus set id (manifest.json)
    clip          stimulus id, or null outside a clip
    clip_sha256   the clip file's SHA-256, or null
    phase         "first" | "repeated" (the detection test's viewings) | "trial" (a judged
                  test's clip and response records) | null
    media_time_us presentation time in microseconds of the frame on screen when the event arrived
                  (QVideoFrame.startTime of the last frame delivered), or null
    monotonic_ns  time.monotonic_ns() when the event arrived
    wall_time     UTC, ISO 8601 with milliseconds
    data          event-specific fields, e.g. session_start: {group, order, order_seed, resumes
                  (earlier logs of this session, relative to the log folder), completed, phases,
                  break_every and practice (the plan's breaks and practice clip; absent in logs
                  written before they were recorded), audio {required, device}, screen {width,
                  height, refresh_hz}, versions {...}, address (online sessions: a salted hash of
                  the participant's network address, never the address)};
                  consent: {accepted}; mark_press: {before_first_frame} when the key went down
                  before the clip's first frame was shown (then logged with that frame's time);
                  clip_end of an online first viewing: {watch: {elapsed_s (server time from its
                  clip_start), fetched (the clip was downloaded)}}; clip_interrupted: {rule, why
                  (online: why the first viewing was refused, when the server knows)};
                  intervals_final: {intervals_us: [[start, end], ...], edges_live: [[start_live,
                  end_live], ...] (per interval, whether each edge was set while the clip played;
                  absent in logs written before it was recorded)}; session_end: {reason:
                  completed | consent declined | window closed};
                  test_start: {test (its place in the manifest's tests), type};
                  a judged type's record: the trial's (conventions.paradigms.<type>.RECORD:
                  {test, trial, the stimuli shown, the answer, rt_ms, plays})

**Every record is checked on its own** by :func:`record_problem`, when it is made (every writer
goes through :func:`make_record`) and when it is read, whatever the hash chain says: the types
of the fields above, a clip and phase on each clip event, the data fields of
:data:`DATA_RULES`. Which record may follow which is the session plan's
(:mod:`study_app.protocol.machine`). The reader takes files of at most :data:`MAX_LOG_BYTES`, UTF-8
lines of strict JSON (no NaN or infinities; NaN is never written either), nested at most 32
levels. A reader accepts a file whose last line is cut short (the app was killed while writing
it): that line is dropped and reported as ``truncated``; a malformed line anywhere else is an
error naming it.
"""

from __future__ import annotations

import datetime
import hashlib
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from conventions import strictjson
from conventions.errors import InputError
from conventions.files import fsync_dir, private_dir
from conventions.formats import check_header, header
from conventions.paradigms import TYPE_OF_RECORD
from conventions.settings import show
from conventions.strictjson import StrictJSONError

FORMAT = "facestudy.session-log"
SCHEMA_VERSION = 2
EVENTS = ("session_start", "consent", "instructions", "clip_start", "mark_press", "mark_release", "clip_end",
          "clip_interrupted", "intervals_final", "break_start", "break_end", "test_start", *TYPE_OF_RECORD,
          "session_end")
PHASES = ("first", "repeated")  # the detection test's viewing phases
RECORD_PHASES = (*PHASES, "trial")  # a record's phase: a viewing's, or a judged test's trial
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
    """One session-log record (module docstring), checked as the reader checks it
    (:func:`record_problem`): a known event and phase, a pseudonymous participant code, the data
    fields of the event with their types. ``prev_sha256``: the chain (:func:`line_sha256` of the
    previous line, or of the file's name for the first record); None for records that are never
    written to a file."""
    if event not in EVENTS:
        raise LogError(f"unknown event {event!r}")
    if phase is not None and phase not in RECORD_PHASES:
        raise LogError(f"unknown phase {phase!r}")
    rec = {**header(FORMAT, SCHEMA_VERSION), "seq": int(seq), "prev_sha256": prev_sha256, "event": event,
           "app_version": app_version,
           "participant": check_participant(participant), "session": int(session), "stimulus_set": stimulus_set,
           "clip": clip, "clip_sha256": clip_sha256, "phase": phase,
           "media_time_us": None if media_time_us is None else int(media_time_us), "monotonic_ns": int(monotonic_ns),
           "wall_time": wall_time, "data": dict(data)}
    why = record_problem(rec)
    if why is not None:
        raise LogError(f"{event} record: {why}")
    return rec


# --- what every record must be (the writers' and the reader's one check) ---

MAX_LOG_BYTES = 32 << 20  # a session log is at most this large (a 40-clip session writes about 0.5 MB)
MAX_LINE_BYTES = 1 << 20  # one record (an intervals_final of 500 intervals is about 20 kB)
MAX_ITEMS = 10_000  # clips in an order, intervals in an intervals_final, logs a start resumes
RESPONSES = TYPE_OF_RECORD  # a judged trial's record (event) -> its test type
CLIP_RECORDS = ("clip_start", "mark_press", "mark_release", "clip_end", "intervals_final", "clip_interrupted",
                *RESPONSES)
END_REASONS = ("completed", "consent declined", "window closed")


def _whole(v, lo: int | None = None) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and (lo is None or v >= lo)


def _texts(v) -> bool:
    return isinstance(v, list) and len(v) <= MAX_ITEMS and all(isinstance(x, str) and len(x) <= 300 for x in v)


def _optional(data: dict, name: str, ok) -> bool:
    return name not in data or ok(data[name])


#: Per event, the data fields that readers use, with their rules (others are kept and never read).
DATA_RULES: dict[str, tuple[tuple[str, bool, object, str], ...]] = {
    # (field, required, check, what it must be)
    "session_start": (
        ("group", False, lambda v: _whole(v, 1), "a group number (1, 2, ...)"),
        ("order", False, _texts, "a list of stimulus ids"),
        ("order_seed", False, _whole, "a whole number"),
        ("phases", False, lambda v: isinstance(v, list) and 1 <= len(v) <= len(PHASES)
         and all(p in PHASES for p in v) and len(set(v)) == len(v), "a list of distinct phases (first, repeated)"),
        ("resumes", False, _texts, "a list of log names"),
        ("completed", False, _texts, "a list of stimulus ids"),
        ("break_every", False, lambda v: _whole(v, 0), "a whole number >= 0"),
        ("practice", False, lambda v: v is None or isinstance(v, str), "a stimulus id or null"),
        ("audio", False, lambda v: isinstance(v, dict) and _optional(v, "required", lambda x: isinstance(x, bool))
         and _optional(v, "device", lambda x: x is None or isinstance(x, str)), "{required: true/false, device}"),
        ("simulated_input", False,
         lambda v: isinstance(v, dict) and _optional(v, "plan", lambda x: isinstance(x, dict)), "an object"),
        ("simulated_observer", False, lambda v: isinstance(v, dict), "an object"),
        ("address", False, lambda v: isinstance(v, str) and len(v) <= 64, "a short text (a salted hash)")),
    "consent": (("accepted", True, lambda v: isinstance(v, bool), "true or false"),),
    "mark_press": (("before_first_frame", False, lambda v: isinstance(v, bool), "true or false"),),
    "mark_release": (("closed_at_clip_end", False, lambda v: isinstance(v, bool), "true or false"),),
    "clip_end": (("watch", False, lambda v: isinstance(v, dict), "an object"),),
    "clip_interrupted": (("why", False, lambda v: isinstance(v, str), "text"),),
    "intervals_final": (
        ("intervals_us", True, lambda v: isinstance(v, list) and len(v) <= MAX_ITEMS and all(
            isinstance(p, list) and len(p) == 2 and _whole(p[0]) and _whole(p[1]) for p in v),
         "a list of [start, end] pairs of whole microseconds"),
        ("edges_live", False, lambda v: isinstance(v, list) and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, bool) for x in p) for p in v),
         "a list of [true/false, true/false] pairs")),
    "session_end": (("reason", True, lambda v: v in END_REASONS, f"one of {', '.join(END_REASONS)}"),),
}


def record_problem(rec: dict) -> str | None:
    """What is wrong with a record's fields (None: nothing): the types of the common fields
    (module docstring), a clip and phase on every clip event, and the data fields of
    :data:`DATA_RULES`. What a record may follow is the session plan's business
    (:mod:`study_app.protocol.machine`); whether its times lie within its clip, the analysis's."""
    participant = rec["participant"]
    if not isinstance(participant, str) or not PARTICIPANT_PATTERN.match(participant):
        return (f"participant {show(participant)} is not a pseudonymous code (letters then digits, e.g. P017); a log "
                "must never hold a name")
    if not _whole(rec["seq"], 0):
        return f"seq {show(rec['seq'])} is not a record number (0, 1, 2, ...)"
    if not _whole(rec["session"], 1):
        return f"session {show(rec['session'])} is not a session number (1, 2, ...)"
    if rec["event"] not in EVENTS:
        return f"unknown event {show(rec['event'])}"
    for name in ("stimulus_set", "app_version"):
        if not isinstance(rec[name], str):
            return f"{name} {show(rec[name])} is not text"
    for name in ("clip", "clip_sha256", "wall_time"):
        if rec[name] is not None and not (isinstance(rec[name], str) and len(rec[name]) <= 300):
            return f"{name} {show(rec[name])} is not text or null"
    if rec["phase"] is not None and rec["phase"] not in RECORD_PHASES:
        return f"unknown phase {show(rec['phase'])}"
    m = rec["media_time_us"]
    if m is not None and not _whole(m):
        return f"media_time_us {show(m)} is not whole microseconds"
    if not _whole(rec["monotonic_ns"]):
        return f"monotonic_ns {show(rec['monotonic_ns'])} is not a whole number"
    if rec["event"] in CLIP_RECORDS and (rec["clip"] is None or rec["phase"] is None):
        return f"{rec['event']} names no clip or phase"
    data = rec["data"]
    if not isinstance(data, dict):
        return "data must be an object"
    for name, required, ok, what in DATA_RULES.get(rec["event"], ()):
        if name not in data:
            if required:
                return f"data.{name} is missing (it must be {what})"
        elif not ok(data[name]):
            return f"data.{name} = {show(data[name])}: must be {what}"
    if rec["event"] == "intervals_final" and "edges_live" in data and len(data["edges_live"]) != len(
            data["intervals_us"]):
        return "data.edges_live must have one pair per interval"
    if rec["event"] in RESPONSES:  # a judged trial's record: its type's own check (conventions.paradigms)
        from conventions.paradigms import record_problems as trial_problems

        found = trial_problems(RESPONSES[rec["event"]], data)
        if found:
            return "data: " + "; ".join(found)
        if rec["phase"] != "trial":
            return f"{rec['event']} must carry the phase 'trial'"
    if rec["event"] == "test_start" and not (_whole(data.get("test"), 0) and isinstance(data.get("type"), str)):
        return "data must be {test: its place in the session's tests, type}"
    return None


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
        line = strictjson.dumps(rec, separators=(",", ":"))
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
    """Parse and check one session log (see the module docstring): at most :data:`MAX_LOG_BYTES`,
    UTF-8 lines of strict JSON (no NaN or infinities, bounded nesting), every record checked on
    its own (:func:`record_problem`) and in the chain. Raises :class:`LogError` naming the file
    and line."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_LOG_BYTES:
        raise LogError(f"{path}: {size:,} bytes; a session log is at most {MAX_LOG_BYTES:,} (not a log this platform "
                       "wrote)")
    with open(path, "rb") as f:
        raw = f.read(MAX_LOG_BYTES + 1)
    if len(raw) > MAX_LOG_BYTES:
        raise LogError(f"{path}: more than {MAX_LOG_BYTES:,} bytes; a session log is at most that")
    chunks = raw.split(b"\n")
    ends_clean = chunks[-1] == b""
    if ends_clean:
        chunks = chunks[:-1]
    records, truncated, versions = [], False, set()
    prev = line_sha256(path.name)
    for k, chunk in enumerate(chunks):
        where = f"{path}:{k + 1}"
        last = k == len(chunks) - 1
        try:
            if len(chunk) > MAX_LINE_BYTES:
                raise LogError(f"{where}: {len(chunk):,} bytes on one line; a record is at most {MAX_LINE_BYTES:,}")
            line = chunk.decode("utf-8")
            rec = strictjson.loads(line)
        except (UnicodeDecodeError, StrictJSONError) as exc:
            if last and not ends_clean:
                truncated = True
                break
            what = f"not UTF-8 text (byte {exc.start + 1} of the line)" if isinstance(exc, UnicodeDecodeError) else \
                f"not a JSON record ({exc})"
            raise LogError(f"{where}: {what}") from None
        if not isinstance(rec, dict):
            raise LogError(f"{where}: not a JSON object")
        missing = [f for f in REQUIRED if f not in rec]
        if missing:
            raise LogError(f"{where}: missing field(s) {', '.join(missing)}")
        version = check_header(rec, FORMAT, SCHEMA_VERSION, where, "session-log record", LogError)
        versions.add(version)
        if len(versions) > 1:
            raise LogError(f"{where}: schema version {version} after records of another version")
        if version >= 2 and rec.get("prev_sha256") != prev:
            what = "the file was renamed or its first record replaced" if k == 0 else \
                f"line {k} was edited, removed or reordered"
            raise LogError(f"{where}: the hash chain breaks here ({what})")
        prev = line_sha256(line)
        why = record_problem(rec)
        if why is not None:
            raise LogError(f"{where}: {why}")
        if rec["seq"] != len(records):
            raise LogError(f"{where}: record number {rec['seq']} where {len(records)} was expected "
                           "(lines missing or reordered)")
        if records and (rec["participant"], rec["session"]) != (records[0]["participant"], records[0]["session"]):
            raise LogError(f"{where}: participant/session changes within the file")
        records.append(rec)
    return LogData(path, tuple(records), truncated, chained=versions != {1})
