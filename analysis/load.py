"""Loading a study's key and session logs, with the checks an analyst needs before scoring.

Rules (documented here, applied by :func:`load_sessions`):

- a log whose ``stimulus_set`` differs from the key's, or that names a clip the key lacks or with
  another SHA-256, is refused (:class:`StudyMismatchError`, naming the file);
- two logs with the same records (a copied file) are duplicates and refused, naming both; so are
  two logs of one participant and session where the later does not resume the earlier (its
  ``session_start`` lists the logs it resumes): the session was run twice;
- a session without ``session_end`` (reason ``completed``) is *incomplete*: its completed clips
  are scored, and it is listed in :attr:`Sessions.incomplete`;
- a clip recorded as ``clip_interrupted`` (its first viewing was cut short) is excluded from the
  first-viewing scores; its repeated viewing is scored as usual; practice clips are never scored.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from conventions.errors import InputError
from stimuli.bundle import Key, read_key
from study_app.log import LogData, read_log


class StudyMismatchError(InputError):
    """A log that does not belong to the key's stimulus set, or a duplicate log."""


@dataclass
class Sessions:
    key: Key
    logs: list[LogData] = field(default_factory=list)
    incomplete: list[Path] = field(default_factory=list)
    truncated: list[Path] = field(default_factory=list)


def _digest(log: LogData) -> str:
    return hashlib.sha256(json.dumps(log.records, sort_keys=True).encode()).hexdigest()


def load_sessions(key_path, logs_dirs) -> Sessions:
    """The key and every ``*.jsonl`` log under ``logs_dirs`` (one folder or several), checked (see
    the module docstring)."""
    key = read_key(key_path)
    out = Sessions(key)
    seen: dict[str, Path] = {}
    dirs = [logs_dirs] if isinstance(logs_dirs, (str, Path)) else list(logs_dirs)
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such folder of session logs")
    paths = sorted({p for d in dirs for p in Path(d).rglob("*.jsonl")})
    if not paths:
        raise FileNotFoundError(f"no session logs (*.jsonl) under {', '.join(map(str, dirs))}")
    for path in paths:
        log = read_log(path)
        if not log.records:
            continue
        for r in log.records:
            if r["stimulus_set"] != key.stimulus_set:
                raise StudyMismatchError(f"{path}: recorded with stimulus set {str(r['stimulus_set'])[:12]}..., "
                                         f"not this key's {key.stimulus_set[:12]}... (a log from another build)")
            clip = r.get("clip")
            if clip is not None:
                entry = key.entries.get(clip)
                if entry is None:
                    raise StudyMismatchError(f"{path}: clip {clip} is not in the key")
                if entry.sha256 and r.get("clip_sha256") and r["clip_sha256"] != entry.sha256:
                    raise StudyMismatchError(f"{path}: clip {clip} was played with SHA-256 {r['clip_sha256'][:12]}..., "
                                             f"the key's is {entry.sha256[:12]}...")
        d = _digest(log)
        if d in seen:
            raise StudyMismatchError(f"{path} duplicates {seen[d]} (the same records); remove one")
        seen[d] = path
        if not any(r["event"] == "session_end" and r["data"].get("reason") == "completed" for r in log.records):
            out.incomplete.append(path)
        if log.truncated:
            out.truncated.append(path)
        out.logs.append(log)
    _check_resumes(out.logs)
    return out


def _check_resumes(logs: list[LogData]) -> None:
    by_session: dict[tuple, list[LogData]] = {}
    for log in logs:
        by_session.setdefault((log.participant, log.records[0]["session"]), []).append(log)
    for (pid, session), group in by_session.items():
        group.sort(key=lambda lg: lg.path.name)  # the names carry the UTC start time
        for k, log in enumerate(group[1:], 1):
            start = next((r for r in log.records if r["event"] == "session_start"), None)
            resumed = {Path(p).name for p in (start["data"].get("resumes", []) if start else [])}
            missing = [lg.path.name for lg in group[:k] if lg.path.name not in resumed]
            if missing:
                raise StudyMismatchError(f"{log.path}: participant {pid} session {session} was started afresh "
                                         f"although {', '.join(missing)} exists (a resumed session names the logs "
                                         "it resumes); remove the session that should not count")
