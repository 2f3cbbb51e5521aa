"""Who may take part online, and in which group: participant links, external ids and the group
balance, behind one small interface (:class:`ParticipantStore`) so that several servers could
share them through a real database later (docs/guide-operator.md).

- **Links** (``python -m study_app links``): each link carries an unguessable token (128 bits
  from the operating system's random source, :func:`secrets.token_urlsafe`); the store keeps only
  its SHA-256, so the store file does not hand out working links. Each token is given a
  pseudonymous participant code ``W0001``, ``W0002``, ... (the code in the logs); the token
  itself never reaches a log.
- **External ids**: a crowd-sourcing platform's participant id (``?pid=...``; letters, digits,
  ``_`` and ``-``, 1-64 characters, never a name, and the platform's own form when the server is
  given one, e.g. Prolific's 24 hexadecimal digits) is mapped to the next code the first time it
  is seen, and keeps that code (and so its group) ever after; the id itself stays in the store
  as a hash, never in a log. Allowed only when the server is started with ``--external-ids``.
- **Groups**: a participant is given a group when their session first starts: the group with
  the fewest sessions that are completed or still under way (started within the last
  ``abandon_after_s``, 2 hours by default, and not completed), then the fewest started, then
  the lowest number. So the Latin square stays balanced over started and completed sessions,
  and a session abandoned long ago frees its place. The group is kept for every later start
  (one session per token).

The file ``LOGS/online/participants.json`` (format ``facestudy.participants``, version 1; written
atomically, owner-only) holds::

    tokens        {sha256(token): code}
    external      {sha256("ext:" + id): code}
    participants  {code: {group, started, completed, gaps, started_at (UNIX time, s), credited
                  (the completion code was given; false: withheld, null: not completed)}}
    next_code     the next code's number
"""

from __future__ import annotations

import contextlib
import hashlib
import re
import secrets
import threading
from dataclasses import dataclass
from pathlib import Path

from conventions.errors import InputError
from conventions.files import private_dir, write_json_atomic
from conventions.formats import check_header, header

FORMAT = "facestudy.participants"
VERSION = 1
EXTERNAL_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
TOKEN = re.compile(r"^[A-Za-z0-9_-]{16,64}$")
CODE_PREFIX = "W"  # W0001: a participant who took part on the web


class AccessError(InputError):
    """A token or external id that is not valid for this study."""


@dataclass
class Participant:
    code: str
    group: int | None = None  # None until the session first starts
    started: bool = False
    completed: bool = False
    gaps: int = 0  # event batches that arrived with a sequence gap (recorded; the client resends)
    started_at: float | None = None  # UNIX time (s) the session first started
    credited: bool | None = None  # completed and given the completion code (False: withheld; None: not completed)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


class ParticipantStore:
    """Tokens, external ids and group balance (module docstring). A JSON file; every change is
    read, made and written under an exclusive file lock (``participants.json.lock``), so that
    ``links`` may add links while a server runs on the same machine. Several servers would share
    a database table with the same methods instead (docs/guide-operator.md)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._lock = threading.RLock()
        self._mtime: int | None = None
        self.tokens: dict[str, str] = {}
        self.external: dict[str, str] = {}
        self.participants: dict[str, Participant] = {}
        self.next_code = 1
        self._refresh()

    def _refresh(self) -> None:
        """Read the file again if another process changed it."""
        try:
            mtime = self.path.stat().st_mtime_ns
        except FileNotFoundError:
            return
        if mtime != self._mtime:
            self._read()
            self._mtime = mtime

    @contextlib.contextmanager
    def _change(self, durable: bool = False):
        """Lock (thread and file), refresh, let the caller change, write (``durable``: fsync-ed
        before returning; new links are, the rest is also in the session logs)."""
        import fcntl

        with self._lock:
            private_dir(self.path.parent)
            with open(self.path.with_name(self.path.name + ".lock"), "a") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)
                try:
                    self._refresh()
                    yield
                    self._save(durable)
                    self._mtime = self.path.stat().st_mtime_ns
                finally:
                    fcntl.flock(lock, fcntl.LOCK_UN)

    @classmethod
    def in_logs(cls, logs: Path) -> ParticipantStore:
        return cls(Path(logs) / "online" / "participants.json")

    def _read(self) -> None:
        import json

        doc = json.loads(self.path.read_text(encoding="utf-8"))
        check_header(doc, FORMAT, VERSION, str(self.path), "participant store", AccessError)
        self.tokens, self.external = dict(doc["tokens"]), dict(doc["external"])
        self.participants = {c: Participant(c, **v) for c, v in doc["participants"].items()}
        self.next_code = int(doc["next_code"])

    def _save(self, durable: bool = False) -> None:
        doc = header(FORMAT, VERSION) | {
            "tokens": self.tokens, "external": self.external, "next_code": self.next_code,
            "participants": {c: {"group": p.group, "started": p.started, "completed": p.completed, "gaps": p.gaps,
                                 "started_at": p.started_at, "credited": p.credited}
                             for c, p in self.participants.items()}}
        write_json_atomic(self.path, doc, indent=None, durable=durable, mode=0o600)  # the C encoder: fast

    def _new_code(self) -> str:
        code = f"{CODE_PREFIX}{self.next_code:04d}"
        self.next_code += 1
        self.participants[code] = Participant(code)
        return code

    def new_tokens(self, n: int) -> list[tuple[str, str]]:
        """``n`` new (token, participant code) pairs, recorded before they are returned."""
        if not 1 <= n <= 100_000:
            raise AccessError(f"links: --n {n} must be between 1 and 100000")
        with self._change(durable=True):
            out = []
            for _ in range(n):
                token = secrets.token_urlsafe(16)
                code = self._new_code()
                self.tokens[token_hash(token)] = code
                out.append((token, code))
        return out

    def register_token(self, token: str, code: str) -> None:
        """Accept ``token`` for ``code`` (an external id's link, derived by the server)."""
        if self.tokens.get(token_hash(token)) != code:
            with self._change(durable=True):
                self.tokens[token_hash(token)] = code

    def code_for_token(self, token) -> str:
        if not isinstance(token, str) or not TOKEN.match(token):
            raise AccessError("unknown or malformed participant token")
        if token_hash(token) not in self.tokens:
            with self._lock:
                self._refresh()  # links written since the server started
        if token_hash(token) not in self.tokens:
            raise AccessError("unknown or malformed participant token")
        return self.tokens[token_hash(token)]

    def knows_external(self, external_id) -> bool:
        """Whether a platform's participant id has a code already."""
        if isinstance(external_id, str) and token_hash("ext:" + external_id) not in self.external:
            with self._lock:
                self._refresh()
        return isinstance(external_id, str) and token_hash("ext:" + external_id) in self.external

    def code_for_external(self, external_id, pattern: str | None = None) -> str:
        """The code of a platform's participant id (a new code the first time); ``pattern``: a
        regular expression the id must match in full as well (e.g. Prolific's ``[0-9a-f]{24}``)."""
        if not isinstance(external_id, str) or not EXTERNAL_ID.match(external_id):
            raise AccessError("the participant id must be 1-64 letters, digits, _ or - (the platform's id, never a "
                              "name)")
        if pattern is not None and not re.fullmatch(pattern, external_id):
            raise AccessError(f"the participant id is not of this study's platform's form ({pattern})")
        key = token_hash("ext:" + external_id)
        if key not in self.external:
            with self._change(durable=True):
                if key not in self.external:
                    self.external[key] = self._new_code()
        return self.external[key]

    def participant(self, code: str) -> Participant:
        return self.participants[code]

    def assign_group(self, code: str, n_groups: int, *, abandon_after_s: float = 7200.0,
                     now: float | None = None, known: int | None = None) -> int:
        """The participant's group: kept once given, else the least used (module docstring);
        ``known``: the group the participant's logs already name (it wins)."""
        import time

        now = time.time() if now is None else now
        with self._change():
            p = self.participants[code]
            if known is not None and p.group != known:
                p.group, p.started, p.started_at = int(known), True, p.started_at or now
            if p.group is None:
                counts = {g: [0, 0] for g in range(1, n_groups + 1)}
                for q in self.participants.values():
                    if q.group in counts:
                        active = q.started and not q.completed and now - (q.started_at or 0) < abandon_after_s
                        counts[q.group][0] += q.completed or active
                        counts[q.group][1] += q.started
                p.group = min(counts, key=lambda g: (counts[g][0], counts[g][1], g))
                p.started, p.started_at = True, now
        return p.group

    def mark_completed(self, code: str, credited: bool = True) -> None:
        """The participant's session is complete; ``credited``: the completion code was given."""
        with self._change():
            self.participants[code].completed = True
            self.participants[code].credited = bool(credited)

    def add_gap(self, code: str) -> None:
        with self._change():
            self.participants[code].gaps += 1

    def group_counts(self) -> dict[int, tuple[int, int]]:
        """group -> (started, completed)."""
        out: dict[int, list[int]] = {}
        for p in self.participants.values():
            if p.group is not None:
                c = out.setdefault(p.group, [0, 0])
                c[0] += p.started
                c[1] += p.completed
        return {g: (a, b) for g, (a, b) in sorted(out.items())}
