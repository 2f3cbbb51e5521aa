"""Online sessions without HTTP: a browser's session follows the same plan as the desktop app's
(:mod:`study_app.protocol.session`), under the same rules (:mod:`study_app.protocol.machine`), and its events become
records of the same session log (:class:`study_app.protocol.log.SessionLog`, fsync per record, the hash
chain). :mod:`study_app.online.server` puts this behind HTTP. The server trusts nothing a page sends:
every rule below is enforced here, whatever the page does.

- **Start** (:meth:`OnlineStudy.start`): a page load (a first visit, a reload, a return after a
  lost connection or a restarted server) asks for a start. Starts of one participant are
  serialized by a lock of their own. A start that has recorded nothing from its page yet is
  handed out again as it is (two tabs opened at once, a double reload, 200 parallel requests:
  one start, one log); otherwise a new start is a new log file that resumes the earlier ones of
  the participant's session 1 (naming them), with the resume rule of the app (a first viewing
  cut short, e.g. by a closed tab, is recorded as ``clip_interrupted`` and never shown first
  again), and the previous start is closed (a page still open on it is told so). The server
  writes ``session_start`` (with a salted hash of the participant's network address) and
  ``clip_interrupted``; the page gets the steps left, the clips of its group (ids, durations,
  frame rates; never an item, version or condition) and the texts.
- **Events** (:meth:`OnlineStudy.events`): the page numbers its events 0, 1, 2, ... within a
  start (``seq``) and posts them in batches, oldest first. A number already recorded is a
  duplicate (a batch sent again after a lost reply) and skipped, if it is the same event; a
  different event under a recorded number comes from another window and closes that page. A
  number past the next expected is a gap: nothing from it on is written, the gap is counted in
  the participant store, and the reply names the number expected, from which the page resends.
- **Rules**: a batch is checked whole before anything of it is written; a refused batch writes
  nothing. Only the page's events (consent, instructions, clip_start, mark_press, mark_release,
  clip_end, intervals_final, break_start, break_end, session_end) with the fields each has; each
  only when the session plan allows it now (:class:`~study_app.protocol.machine.SessionMachine`: the plan's
  clip and phase, consent first, nothing after the end); media times whole microseconds within
  the clip; data of a bounded size.
- **Judged tests** (:data:`conventions.paradigms.JUDGED`): the page sends only the answer
  (and its response time); the server fills in the test, the trial, the stimuli shown and the
  plays it counted, and the plan checks the record (an answer before the clip has played to its
  end, a replay beyond ``max_plays``, a value outside the test's scale: refused, naming the rule).
  A trial's play is checked by the server's clock like a first viewing.
- **Evidence of watching**: the server records when it served each clip and when each first
  viewing's ``clip_start`` arrived. A first-viewing event whose media time is further into the
  clip than the server's clock has moved since (more than :class:`OnlineSettings`'s tolerance),
  or a first viewing whose clip this start never fetched, is refused (409) and closes the start:
  the page starts again and, by the resume rule, the clip's first viewing is recorded as
  interrupted, with the reason. Every accepted ``clip_end`` of a first viewing records the
  evidence (``watch``: the server time it took and that the clip was fetched). A clip may be
  fetched only when the plan is at its viewing (or at the steps just before it), never before
  consent.
- **Completion**: the start whose plan reaches its end (``session_end`` ``completed``) marks the
  participant completed (the group balance counts it); the completion code is given when at most
  ``max_interrupted`` of the session's first viewings were cut short, else it is withheld and the
  page says to contact the experimenter.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import json
import logging
import secrets
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from conventions.errors import InputError
from conventions.paradigms import RESPONSE_FIELDS
from conventions.settings import setting
from study_app.online.participants import ParticipantStore
from study_app.protocol.log import RECORD_PHASES, RESPONSES, SessionLog, read_log
from study_app.protocol.machine import PlanError, SessionMachine
from study_app.protocol.screens import page_record
from study_app.protocol.session import INTERRUPTED_RULE, JUDGED_KINDS, clip_order, session_steps

log = logging.getLogger("study_app.online.sessions")

CLIENT_EVENTS = ("consent", "instructions", "clip_start", "mark_press", "mark_release", "clip_end",
                 "intervals_final", "break_start", "break_end", "test_start", *RESPONSES, "session_end")
CLIP_EVENTS = ("clip_start", "mark_press", "mark_release", "clip_end", "intervals_final", *RESPONSES)
WATCHED = ("first", "trial")  # the phases whose clip events the server's clock checks
TIMED_EVENTS = ("clip_start", "mark_press", "mark_release", "clip_end")  # these carry the frame's media time
EVENT_KEYS = {"seq", "event", "clip", "phase", "media_time_us", "data", "client_ms"}
MAX_BATCH = 200  # events per request
MAX_INTERVALS = 500  # intervals in one intervals_final
_FLAG = (bool,)
DATA_FIELDS = {  # the data fields a page may send with each event, and their allowed values
    "consent": {"accepted": _FLAG}, "instructions": {}, "clip_start": {}, "clip_end": {},
    "mark_press": {"before_first_frame": _FLAG, "input": ("pointer",), "timing": ("frame", "currentTime")},
    "mark_release": {"input": ("pointer",), "timing": ("frame", "currentTime"), "closed_at_clip_end": _FLAG},
    "intervals_final": {"intervals_us": None, "edges_live": None}, "break_start": {}, "break_end": {},
    "session_end": {"reason": ("completed", "consent declined", "window closed")},
    # a judged test: the page sends the answer only; the test, trial, stimuli and plays are the plan's
    "test_start": {}, **{event: dict.fromkeys(fields) for event, fields in RESPONSE_FIELDS.items()}}
SESSION = 1  # an online participant has one session
END_SLACK_US = 100_000  # a media time may lie this far past a clip's end (the last frame's duration, rounding)


@dataclass(frozen=True)
class OnlineSettings:
    """The rules of an online study that are the operator's to set (``python -m study_app serve``
    takes its defaults from here)."""

    watch_tolerance_s: float = setting(0.25, ge=0, le=10, unit="s")  # a first viewing may run this much ahead
    watch_tolerance_fraction: float = setting(0.02, ge=0, le=0.5)  # ... plus this fraction of its media time
    max_interrupted: int = setting(2, ge=0, le=10_000, unit="first viewings")  # cut short, still credited
    new_ids_per_hour: float = setting(6.0, gt=0, le=100_000, unit="per address")  # new external ids
    new_ids_burst: int = setting(3, ge=1, le=100_000, unit="per address")


class SessionError(InputError):
    """An event or a request the session cannot take (the reply says why, and which ``rule``)."""

    def __init__(self, message: str, status: int = 400, rule: str = "fields", **extra):
        super().__init__(message)
        self.status, self.rule, self.extra = status, rule, extra


@dataclass
class Start:
    """One start of a participant's session (one log file) and what the server knows of it."""

    id: str
    code: str
    log: SessionLog
    machine: SessionMachine
    allowed: dict  # clip id -> Stimulus of this participant's plan (practice included)
    reply: dict  # what /api/start answered (handed out again while nothing is recorded)
    interrupted: int  # first viewings of the session cut short so far (practice not counted)
    next_seq: int = 0
    digests: list = field(default_factory=list)  # digest of each recorded page event, by seq
    fetched: dict = field(default_factory=dict)  # clip -> monotonic time (s) it was first served in this start
    viewing_started: dict = field(default_factory=dict)  # clip -> monotonic time (s) its first viewing began
    closed: str | None = None  # why the start takes no more events (the page must start again)
    owner: str | None = None  # the id of the page that posted its first event
    completion: str | None = None  # the code, once the plan is complete (None: not yet, or withheld)


class OnlineStudy:
    """A bundle served online: starts, events and completion (module docstring)."""

    def __init__(self, manifest, logs: Path, *, store: ParticipantStore | None = None,
                 completion_code: str | None = None, secret: bytes | None = None,
                 settings: OnlineSettings = OnlineSettings(), address_secret: bytes | None = None):
        self.manifest, self.logs = manifest, Path(logs)
        self.store = store or ParticipantStore.in_logs(self.logs)
        self.completion_code = completion_code
        self.settings = settings
        self._secret = secret or secrets.token_bytes(32)  # per server process: start ids are not guessable
        self._address_secret = address_secret or secrets.token_bytes(32)
        self.starts: dict[str, Start] = {}  # start id -> Start
        self.current: dict[str, str] = {}  # participant code -> its current start id
        self.refused: dict[str, dict[str, str]] = {}  # code -> {clip: why its first viewing was refused}
        self._lock = threading.Lock()
        self._locks: dict[str, threading.Lock] = {}

    def _participant_lock(self, code: str) -> threading.Lock:
        with self._lock:
            return self._locks.setdefault(code, threading.Lock())

    # --- starts ---

    def start(self, code: str, environment: dict | None = None, address: str | None = None) -> dict:
        """A start for participant ``code`` (module docstring); what the page needs."""
        with self._participant_lock(code):
            cur = self.starts.get(self.current.get(code, ""))
            if cur is not None and cur.next_seq == 0 and cur.closed is None:
                log.info("participant %s: the open start is handed out again (nothing recorded on it yet)", code)
                return cur.reply
            return self._new_start(code, environment, address)

    def _new_start(self, code: str, environment, address) -> dict:
        m = self.manifest
        folder = self.logs / code
        earlier_paths = sorted(folder.glob(f"{code}-s{SESSION:02d}-*.jsonl")) if folder.exists() else []
        try:
            earlier = [read_log(p) for p in earlier_paths]
        except InputError as exc:
            log.error("participant %s: an earlier log cannot be read: %s", code, exc)
            raise SessionError("this session's records cannot be read; please contact the experimenter", status=409,
                               rule="log") from None
        ended = [r for lg in earlier for r in lg.records if r["event"] == "session_end"]
        if any(r["data"].get("reason") == "completed" for r in ended):
            return {"done": True, **self._completion(code, self._interrupted(earlier, code))}
        starts = [lg.records[0] for lg in earlier if lg.records and lg.records[0]["event"] == "session_start"]
        known = starts[0]["data"].get("group") if starts else None  # a resumed session keeps its group
        group = self.store.assign_group(code, len(m.groups), known=known if known in m.groups else None)
        order, seed = clip_order(list(m.groups[group]), m.stimulus_set, code)
        phases = tuple(m.session.phases)
        practice = m.practice.id if m.practice else None
        steps, plan = session_steps(order, phases, m.session.break_every, practice=practice, earlier=earlier,
                                    tests=m.tests, participant=code, stimulus_set=m.stimulus_set)
        new_interrupted = plan.not_yet_recorded_interrupted(earlier)
        allowed = {s: m.stimulus(s) for s in order} | ({m.practice.id: m.practice} if m.practice else {})
        files = {x.id for x in m.stimuli}
        allowed |= {c: m.stimulus(c) for s in steps if s.kind in JUDGED_KINDS for c in (s.clip, *s.shown)
                    if c in files}
        old = self.starts.pop(self.current.get(code, ""), None)
        if old is not None:
            old.closed = old.closed or "the session was opened again elsewhere"
            old.log.close()
        sid = secrets.token_urlsafe(16)
        slog = SessionLog.create(self.logs, code, SESSION, m.stimulus_set)
        machine = SessionMachine(steps, frozenset(new_interrupted), tests=m.tests)
        reply = {"done": False, "start": sid, "next_seq": 0,
                 "steps": [s.as_record() for s in steps],
                 "tests": [page_record(t) for t in m.tests],
                 "clips": {c: {"duration_s": s.duration_s, "fps": s.fps, "frames": s.frames}
                           for c, s in allowed.items()},
                 "n_clips": len(order), "settings": {"mark_key": m.session.mark_key, "phases": list(phases)},
                 "texts": {"consent": m.consent, "instructions": m.instructions}}
        st = Start(sid, code, slog, machine, allowed, reply, self._interrupted(earlier, code, plan.interrupted))
        env = _environment(environment)
        if address:
            env["address"] = self.address_hash(address)
        resumes = [Path(p).relative_to(self.logs).as_posix() for p in plan.resumes]
        self._write(st, "session_start", group=group, order=order, order_seed=seed, phases=list(phases),
                    resumes=resumes, completed=list(plan.completed), break_every=m.session.break_every,
                    practice=practice, audio={"required": True, "device": "browser"}, **env)
        refused = self.refused.pop(code, {})
        for clip in new_interrupted:
            why = {"why": refused[clip]} if clip in refused else {}
            self._write(st, "clip_interrupted", clip=clip, clip_sha256=allowed[clip].sha256, phase="first",
                        rule=INTERRUPTED_RULE, **why)
        with self._lock:
            self.starts[sid], self.current[code] = st, sid
        log.info("participant %s: start %d (%d steps left, %d resumed logs)", code, len(earlier) + 1, len(steps),
                 len(earlier))
        return reply

    def _interrupted(self, earlier, code: str, also=()) -> int:
        """First viewings of the session cut short (practice not counted)."""
        practice = self.manifest.practice.id if self.manifest.practice else None
        clips = {r["clip"] for lg in earlier for r in lg.records if r["event"] == "clip_interrupted"} | set(also)
        return len(clips - {practice})

    def address_hash(self, address: str) -> str:
        """A salted hash of a network address (an IPv6 address by its /64, which one home keeps):
        equal for equal addresses, and not the address."""
        try:
            ip = ipaddress.ip_address(address)
            text = str(ipaddress.ip_network(f"{ip}/64", strict=False)) if ip.version == 6 else str(ip)
        except ValueError:
            text = str(address)[:100]
        return hmac.new(self._address_secret, b"address:" + text.encode(), hashlib.sha256).hexdigest()[:16]

    def get_start(self, code: str, start_id) -> Start:
        st = self.starts.get(start_id) if isinstance(start_id, str) else None
        if st is None or st.code != code:
            raise SessionError("this page's session start is not open (the server restarted, or the session was "
                               "opened in another tab): start again", status=409, rule="start", restart=True)
        if self.current.get(code) != start_id:
            raise SessionError("this session is open in another window; this page is closed", status=409,
                               rule="another-window", restart=False)
        if st.closed is not None:
            raise SessionError(f"this start is closed ({st.closed}): start again", status=409, rule="start",
                               restart=True)
        return st

    def serve_clip(self, code: str, clip: str) -> bool:
        """Whether the participant's current start may load ``clip`` now (the viewing the plan is
        at or comes to next, never before consent); a clip served is recorded as fetched."""
        with self._lock:
            st = self.starts.get(self.current.get(code, ""))
        if st is None or st.closed is not None or clip not in st.allowed:
            return False
        step = st.machine.next_viewing()
        if step is None or (clip != step.clip and not (step.kind == "screen" and clip in step.shown)):
            return False
        st.fetched.setdefault(clip, time.monotonic())
        return True

    def completion_for(self, code: str) -> str:
        """The completion code of a participant: the study's (``--completion-code``), or one
        derived from the participant's code under the server's secret (checkable by the
        experimenter with this method and the same secret)."""
        if self.completion_code:
            return self.completion_code
        return hmac.new(self._secret, code.encode(), hashlib.sha256).hexdigest()[:10].upper()

    def _completion(self, code: str, interrupted: int) -> dict:
        """What the end screen gets: the code, or why it is withheld."""
        limit = self.settings.max_interrupted
        if interrupted > limit:
            return {"completion": None, "withheld": f"{interrupted} first viewings were cut short (at most {limit} "
                    "may be); please contact the experimenter"}
        return {"completion": self.completion_for(code)}

    # --- events ---

    def events(self, code: str, start_id, batch, page=None) -> dict:
        """Record a batch of the page's events (module docstring); ``{"ack": last seq recorded}``.
        ``page``: the page's own id (one per page load): the first page to post on a start owns
        it, and another page posting there is told that the session is open elsewhere."""
        with self._participant_lock(code):
            st = self.get_start(code, start_id)
            page = page if isinstance(page, str) and 0 < len(page) <= 64 else None
            if st.next_seq and st.owner != page:
                raise SessionError("this session is open in another window; this page is closed", status=409,
                                   rule="another-window", restart=False)
            if not isinstance(batch, list) or not 1 <= len(batch) <= MAX_BATCH:
                raise SessionError(f"events: a list of 1-{MAX_BATCH} events")
            trial = st.machine.copy()
            pending, duplicates, gap = [], 0, None
            now = time.monotonic()
            started = dict(st.viewing_started)
            for ev in batch:
                seq = ev.get("seq") if isinstance(ev, dict) else None
                if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
                    raise SessionError("events: every event needs its seq (0, 1, 2, ...)", rule="seq",
                                       ack=st.next_seq - 1)
                expected = st.next_seq + len(pending)
                if seq < st.next_seq:
                    if st.digests[seq] != _digest(ev):
                        raise SessionError(f"event {seq}: another event was recorded under this number", rule="seq",
                                           ack=st.next_seq - 1)
                    duplicates += 1
                    continue
                if seq != expected:
                    gap = expected
                    break
                fields = _filled(trial, self._validated(st, ev))
                self._accept(trial, ev, fields)
                if fields["event"] == "clip_start" and fields["phase"] in WATCHED:
                    started[fields["clip"]] = now
                self._check_watch(st, fields, started, now)
                pending.append((ev, fields))
            if pending:
                st.owner = st.owner if st.next_seq else page
            for ev, fields in pending:  # every event checked: now they are written
                self._record(st, ev, fields)
            st.machine = trial
            if gap is not None:
                self.store.add_gap(code)
                log.warning("participant %s: events %d-%d missing (gap); asked to resend", code, gap, seq - 1)
                return {"ack": st.next_seq - 1, "expected": st.next_seq, "gap": True, "duplicates": duplicates}
            reply = {"ack": st.next_seq - 1, "duplicates": duplicates}
            if trial.completed:
                reply.update(st.completion)
            return reply

    def _validated(self, st: Start, ev: dict) -> dict:
        """The event's fields, checked one by one (before any plan or timing rule)."""
        where = f"event {ev['seq']}"
        event = ev.get("event")
        if event not in CLIENT_EVENTS:
            raise SessionError(f"{where}: {str(event)[:40]!r} is not an event a page sends")
        where = f"event {ev['seq']} ({event})"
        unknown = set(ev) - EVENT_KEYS
        if unknown:
            raise SessionError(f"{where}: unknown field(s) {', '.join(sorted(map(str, unknown))[:5])}")
        data = ev.get("data")
        data = {} if data is None else data
        if not isinstance(data, dict) or set(data) - set(DATA_FIELDS[event]):
            raise SessionError(f"{where}: unexpected data "
                               f"{sorted(set(data) - set(DATA_FIELDS[event]))[:5] if isinstance(data, dict) else ''}")
        for k, allowed in DATA_FIELDS[event].items():
            if k in data and allowed is not None and not (
                    isinstance(data[k], bool) if allowed is _FLAG else data[k] in allowed):
                what = "true or false" if allowed is _FLAG else "one of " + ", ".join(allowed)
                raise SessionError(f"{where}: data.{k} must be {what}")
        if event == "consent" and "accepted" not in data:
            raise SessionError(f"{where}: data.accepted must be true or false")
        if event == "session_end" and "reason" not in data:
            raise SessionError(f"{where}: data.reason is missing")
        clip, phase, media = ev.get("clip"), ev.get("phase"), ev.get("media_time_us")
        stim = None
        if event in CLIP_EVENTS:
            stim = st.allowed.get(clip) if isinstance(clip, str) else None
            if stim is None:
                raise SessionError(f"{where}: clip {str(clip)[:40]!r} is not in this session", rule="plan")
            if phase not in RECORD_PHASES:
                raise SessionError(f"{where}: phase must be one of {', '.join(RECORD_PHASES)}")
            limit = _end_us(stim)
            if event in TIMED_EVENTS:
                if isinstance(media, bool) or not isinstance(media, int) or not 0 <= media <= limit:
                    raise SessionError(f"{where}: media_time_us must be whole microseconds within the clip")
            elif media is not None:
                raise SessionError(f"{where}: no media time with this event")
        elif clip is not None or phase is not None or media is not None:
            raise SessionError(f"{where}: no clip, phase or media time with this event")
        if event == "intervals_final":
            _check_intervals(data, stim, where)
        client_ms = ev.get("client_ms")
        extra = {}
        if client_ms is not None and event not in RESPONSES:  # a response's data is its record's, exactly
            if isinstance(client_ms, bool) or not isinstance(client_ms, int | float) or not 0 <= client_ms < 1e12:
                raise SessionError(f"{where}: client_ms must be a number of milliseconds")
            extra = {"client_ms": round(float(client_ms), 3)}
        return {"event": event, "clip": clip, "phase": phase, "media": media, "stim": stim, "data": data | extra}

    def _accept(self, trial: SessionMachine, ev: dict, f: dict) -> None:
        try:
            trial.accept(f["event"], f["clip"], f["phase"], f["data"])
        except PlanError as exc:
            status = 403 if exc.rule == "consent" else 409
            raise SessionError(f"event {ev['seq']}: {exc}", status=status, rule=exc.rule) from None

    def _check_watch(self, st: Start, f: dict, started: dict, now: float) -> None:
        """Refuse a first-viewing event further into its clip than the server's clock has moved
        since the viewing's clip_start (module docstring), or the end of a clip never fetched."""
        if f["phase"] not in WATCHED or f["event"] not in ("mark_press", "mark_release", "clip_end"):
            return
        s, clip = self.settings, f["clip"]
        media_s = f["media"] / 1e6
        elapsed = now - started.get(clip, now)
        why = None
        if media_s > elapsed + s.watch_tolerance_s + s.watch_tolerance_fraction * media_s:
            why = (f"{f['event']} at {media_s:.2f} s into the clip arrived {elapsed:.2f} s after its "
                   f"{'first viewing' if f['phase'] == 'first' else 'play'} began (server time): the clip cannot "
                   "have played that far")
        elif f["event"] == "clip_end" and clip not in st.fetched:
            why = f"the {'first viewing' if f['phase'] == 'first' else 'trial'} ended, but its clip was never " \
                  "downloaded in this start"
        if why is not None:
            st.closed = why
            self.refused.setdefault(st.code, {})[clip] = why
            log.warning("participant %s: first viewing of %s refused: %s", st.code, clip, why)
            raise SessionError(f"{why}; the viewing is not recorded, start again", status=409, rule="watch",
                               restart=True)

    def _record(self, st: Start, ev: dict, f: dict) -> None:
        event, clip, phase, stim = f["event"], f["clip"], f["phase"], f["stim"]
        data = dict(f["data"])
        now = time.monotonic()
        if event == "clip_start" and phase in WATCHED:
            st.viewing_started[clip] = now
        if event == "clip_end" and phase in WATCHED:
            data["watch"] = {"elapsed_s": round(now - st.viewing_started[clip], 3), "fetched": clip in st.fetched}
        if event == "session_end" and data.get("reason") == "completed":
            st.completion = self._completion(st.code, st.interrupted)
        st.log.write(event, clip=clip, clip_sha256=stim.sha256 if stim else None, phase=phase,  # the plan's rules
                     media_time_us=f["media"], monotonic_ns=time.monotonic_ns(), **data)  # were checked on the batch
        st.digests.append(_digest(ev))
        st.next_seq += 1
        if event == "session_end" and data.get("reason") == "completed":
            self.store.mark_completed(st.code, credited=st.completion.get("completion") is not None)

    def _write(self, st: Start, event: str, **kw) -> None:
        """A record the server writes itself (session_start, clip_interrupted), under the plan's rules."""
        st.machine.write(st.log, event, **kw)

    def close(self) -> None:
        for st in self.starts.values():
            st.log.close()
        self.starts.clear()


def _filled(machine: SessionMachine, f: dict) -> dict:
    """A judged test's record as the plan says it: the page sends the answer only; the test, the
    trial, the stimuli shown and the plays counted are filled in from the session plan."""
    from conventions.paradigms import TYPES

    s = machine.upcoming()
    if f["event"] == "test_start" and s is not None and s.kind == "test_intro":
        f = {**f, "data": {**f["data"], "test": s.test, "type": s.type}}
    elif f["event"] in RESPONSES and s is not None and s.kind == "screen":
        f = {**f, "data": {**f["data"], "test": s.test, "trial": s.trial, TYPES[s.type].STIMULI[0]: list(s.shown)}}
    elif f["event"] in RESPONSES and s is not None and s.kind == "trial":
        f = {**f, "data": {**f["data"], "test": s.test, "trial": s.trial, "plays": machine.plays,
                           **dict(zip(TYPES[s.type].STIMULI, s.shown, strict=True))}}
    return f


def _digest(ev) -> str:
    return hashlib.sha256(json.dumps(ev, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _end_us(stim) -> int:
    """The latest media time (us) an event of ``stim`` may carry."""
    return int(round(stim.duration_s * 1e6)) + END_SLACK_US


def _check_intervals(data: dict, stim, where: str) -> None:
    ivs, live = data.get("intervals_us"), data.get("edges_live")
    limit = _end_us(stim)
    ok = isinstance(ivs, list) and len(ivs) <= MAX_INTERVALS and all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in p)
        and 0 <= p[0] < p[1] <= limit for p in ivs)
    if not ok:
        raise SessionError(f"{where}: data.intervals_us must be up to {MAX_INTERVALS} [start, end] pairs of whole "
                           "microseconds within the clip")
    if live is not None and not (isinstance(live, list) and len(live) == len(ivs) and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, bool) for x in p) for p in live)):
        raise SessionError(f"{where}: data.edges_live must be one [bool, bool] per interval")


def _environment(env) -> dict:
    """What session_start records about the browser (bounded, no free text beyond the user agent)."""
    env = env if isinstance(env, dict) else {}
    screen = env.get("screen") if isinstance(env.get("screen"), dict) else {}

    def num(x):
        return round(float(x), 3) if isinstance(x, int | float) and not isinstance(x, bool) and abs(x) < 1e9 else None
    out = {"screen": {"width": num(screen.get("width")), "height": num(screen.get("height")),
                      "refresh_hz": num(screen.get("refresh_hz"))},
           "versions": {"browser": str(env.get("user_agent", ""))[:300],
                        "frame_callback": env.get("frame_callback") is True}}
    if env.get("webdriver") is True:  # navigator.webdriver: a simulated participant (study_app.online.browser)
        out["simulated_input"] = {"source": "automated browser (navigator.webdriver)"}
    return out
