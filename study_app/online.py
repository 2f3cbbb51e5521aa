"""Online sessions without HTTP: a browser's session follows the same plan as the desktop app's
(:mod:`study_app.session`) and its events become records of the same session log
(:class:`study_app.log.SessionLog`, fsync per record, the hash chain). :mod:`study_app.server`
puts this behind HTTP.

- **Start** (:meth:`OnlineStudy.start`): every page load (a first visit, a reload, a return
  after a lost connection or a restarted server) is a new start: a new log file that resumes the
  earlier ones of the participant's session 1, with the resume rule of the app (a first viewing
  cut short, e.g. by a closed tab, is recorded as ``clip_interrupted`` and never shown first
  again). The server writes ``session_start`` and ``clip_interrupted``; the page gets the steps
  left, the clips of its group (ids, durations, frame rates; never an item, version or
  condition) and the texts. A start replaces the participant's previous one: a page still open
  on it is told so.
- **Events** (:meth:`OnlineStudy.events`): the page numbers its events 0, 1, 2, ... within a
  start (``seq``) and posts them in batches, oldest first; the server writes each one with the
  log's own constructor and acknowledges the last it recorded. A duplicate (a number already
  recorded: a batch sent again after a lost reply) is skipped; a number past the next expected
  is a gap: nothing from it on is written, the gap is counted in the participant store, and the
  reply names the number expected, from which the page resends.
- **Validation**: only the page's events (consent, instructions, clip_start, mark_press,
  mark_release, clip_end, intervals_final, break_start, break_end, session_end) with the fields
  each has; clips of the participant's own plan only; media times whole microseconds within
  the clip; no clip event before an accepted consent (the ethics rule, checked here and not only
  in the page); data of a bounded size.
- **Completion**: the start whose ``session_end`` says ``completed`` after every clip of the
  plan is done marks the participant completed (the group balance counts it) and gets the
  completion code.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import secrets
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from conventions.errors import InputError

from .log import PHASES, SessionLog, read_log
from .participants import ParticipantStore
from .session import clip_order, consented, session_steps

log = logging.getLogger("study_app.online")

CLIENT_EVENTS = ("consent", "instructions", "clip_start", "mark_press", "mark_release", "clip_end",
                 "intervals_final", "break_start", "break_end", "session_end")
CLIP_EVENTS = ("clip_start", "mark_press", "mark_release", "clip_end", "intervals_final")
MAX_BATCH = 200  # events per request
MAX_INTERVALS = 500  # intervals in one intervals_final
DATA_KEYS = {  # the data fields a page may send with each event (values: bool, number, short text)
    "consent": {"accepted"}, "instructions": set(), "clip_start": set(), "clip_end": set(),
    "mark_press": {"before_first_frame", "input", "timing"}, "mark_release": {"input", "timing", "closed_at_clip_end"},
    "intervals_final": {"intervals_us", "edges_live"}, "break_start": set(), "break_end": set(),
    "session_end": {"reason"}}
SESSION = 1  # an online participant has one session
END_SLACK_US = 100_000  # a media time may lie this far past a clip's end (the last frame's duration, rounding)


class SessionError(InputError):
    """An event or a request the session cannot take (the reply says why)."""

    def __init__(self, message: str, status: int = 400, **extra):
        super().__init__(message)
        self.status, self.extra = status, extra


@dataclass
class Start:
    """One page load of a participant: its log file and the events recorded so far."""

    id: str
    code: str
    log: SessionLog
    steps: list
    allowed: dict  # clip id -> Stimulus of this participant's plan (practice included)
    consented: bool
    next_seq: int = 0
    done: set = field(default_factory=set)  # (clip, phase) viewings recorded in this start
    completed: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)


class OnlineStudy:
    """A bundle served online: starts, events and completion (module docstring)."""

    def __init__(self, manifest, logs: Path, *, store: ParticipantStore | None = None,
                 completion_code: str | None = None, secret: bytes | None = None):
        self.manifest, self.logs = manifest, Path(logs)
        self.store = store or ParticipantStore.in_logs(self.logs)
        self.completion_code = completion_code
        self._secret = secret or secrets.token_bytes(32)  # per server process: start ids are not guessable
        self.starts: dict[str, Start] = {}  # start id -> Start
        self.current: dict[str, str] = {}  # participant code -> its current start id
        self._lock = threading.Lock()

    # --- starts ---

    def start(self, code: str, environment: dict | None = None) -> dict:
        """A new start for participant ``code`` (module docstring); what the page needs."""
        m = self.manifest
        folder = self.logs / code
        earlier_paths = sorted(folder.glob(f"{code}-s{SESSION:02d}-*.jsonl")) if folder.exists() else []
        earlier = [read_log(p) for p in earlier_paths]
        ended = [r for lg in earlier for r in lg.records if r["event"] == "session_end"]
        if any(r["data"].get("reason") == "completed" for r in ended):
            return {"done": True, "completion": self.completion(code)}
        starts = [lg.records[0] for lg in earlier if lg.records and lg.records[0]["event"] == "session_start"]
        known = starts[0]["data"].get("group") if starts else None  # a resumed session keeps its group
        group = self.store.assign_group(code, len(m.groups), known=known if known in m.groups else None)
        order, seed = clip_order(list(m.groups[group]), m.stimulus_set, code)
        phases = tuple(m.session.phases)
        steps, plan = session_steps(order, phases, m.session.break_every,
                                    practice=m.practice.id if m.practice else None, earlier=earlier)
        with self._lock:
            old = self.current.get(code)
            if old in self.starts:
                self.starts.pop(old).log.close()
            sid = secrets.token_urlsafe(16)
            slog = SessionLog.create(self.logs, code, SESSION, m.stimulus_set)
            allowed = {s: m.stimulus(s) for s in order} | ({m.practice.id: m.practice} if m.practice else {})
            st = Start(sid, code, slog, steps, allowed, consented(earlier))
            self.starts[sid], self.current[code] = st, sid
        env = _environment(environment)
        resumes = [Path(p).relative_to(self.logs).as_posix() for p in plan.resumes]
        slog.write("session_start", group=group, order=order, order_seed=seed, phases=list(phases), resumes=resumes,
                   completed=list(plan.completed), audio={"required": True, "device": "browser"}, **env)
        for clip in plan.interrupted:
            if not any(r["event"] == "clip_interrupted" and r["clip"] == clip for lg in earlier for r in lg.records):
                slog.write("clip_interrupted", clip=clip, clip_sha256=allowed[clip].sha256, phase="first",
                           rule="first viewing cut short: excluded from first-viewing scores; never shown again as a "
                                "first viewing; its repeated viewing follows")
        log.info("participant %s: start %d (%d steps left, %d resumed logs)", code, len(earlier) + 1, len(steps),
                 len(earlier))
        return {"done": False, "start": sid, "next_seq": 0,
                "steps": [{"kind": s.kind, "clip": s.clip, "practice": s.practice, "position": s.position}
                          for s in steps],
                "clips": {c: {"duration_s": s.duration_s, "fps": s.fps, "frames": s.frames}
                          for c, s in allowed.items()},
                "n_clips": len(order), "settings": {"mark_key": m.session.mark_key, "phases": list(phases)},
                "texts": {"consent": m.consent, "instructions": m.instructions}}

    def get_start(self, code: str, start_id) -> Start:
        st = self.starts.get(start_id) if isinstance(start_id, str) else None
        if st is None or st.code != code:
            raise SessionError("this page's session start is not open (the server restarted, or the session was "
                               "opened in another tab): start again", status=409, restart=True)
        if self.current.get(code) != start_id:
            raise SessionError("the session was opened again elsewhere; this page is closed", status=409,
                               restart=False)
        return st

    def may_fetch(self, code: str, clip: str) -> bool:
        """Whether the participant's current start may load ``clip``."""
        st = self.starts.get(self.current.get(code, ""))
        return st is not None and clip in st.allowed

    def completion(self, code: str) -> str:
        """The completion code shown at the end: the study's (``--completion-code``), or one
        derived from the participant's code under the server's secret (checkable by the
        experimenter with :meth:`completion` and the same secret)."""
        if self.completion_code:
            return self.completion_code
        return hmac.new(self._secret, code.encode(), hashlib.sha256).hexdigest()[:10].upper()

    # --- events ---

    def events(self, code: str, start_id, batch) -> dict:
        """Record a batch of the page's events (module docstring); ``{"ack": last seq recorded}``."""
        st = self.get_start(code, start_id)
        if not isinstance(batch, list) or not 1 <= len(batch) <= MAX_BATCH:
            raise SessionError(f"events: a list of 1-{MAX_BATCH} events")
        with st.lock:
            duplicates = 0
            for ev in batch:
                seq = ev.get("seq") if isinstance(ev, dict) else None
                if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
                    raise SessionError("events: every event needs its seq (0, 1, 2, ...)", ack=st.next_seq - 1)
                if seq < st.next_seq:
                    duplicates += 1
                    continue
                if seq > st.next_seq:
                    self.store.add_gap(code)
                    log.warning("participant %s: events %d-%d missing (gap); asked to resend", code, st.next_seq,
                                seq - 1)
                    return {"ack": st.next_seq - 1, "expected": st.next_seq, "gap": True, "duplicates": duplicates}
                self._record(st, ev)
                st.next_seq += 1
            reply = {"ack": st.next_seq - 1, "duplicates": duplicates}
            if st.completed:
                reply["completion"] = self.completion(code)
            return reply

    def _record(self, st: Start, ev: dict) -> None:
        event = ev.get("event")
        if event not in CLIENT_EVENTS:
            raise SessionError(f"event {ev.get('seq')}: {str(event)[:40]!r} is not an event a page sends")
        data = ev.get("data") or {}
        if not isinstance(data, dict) or set(data) - DATA_KEYS[event]:
            raise SessionError(f"event {ev['seq']} ({event}): unexpected data "
                               f"{sorted(set(data) - DATA_KEYS[event]) if isinstance(data, dict) else data!r}")
        clip, phase, media = ev.get("clip"), ev.get("phase"), ev.get("media_time_us")
        stim = None
        if event in CLIP_EVENTS:
            if not st.consented:
                raise SessionError(f"event {ev['seq']} ({event}): no clip before an accepted consent", status=403)
            stim = st.allowed.get(clip) if isinstance(clip, str) else None
            if stim is None:
                raise SessionError(f"event {ev['seq']} ({event}): clip {str(clip)[:40]!r} is not in this session")
            if phase not in PHASES:
                raise SessionError(f"event {ev['seq']} ({event}): phase must be one of {', '.join(PHASES)}")
            limit = _end_us(stim)
            if media is not None and (isinstance(media, bool) or not isinstance(media, int) or not 0 <= media <= limit):
                raise SessionError(f"event {ev['seq']} ({event}): media_time_us must be whole microseconds within "
                                   "the clip")
        elif clip is not None or phase is not None or media is not None:
            raise SessionError(f"event {ev['seq']} ({event}): no clip, phase or media time with this event")
        _check_data(event, data, stim, ev["seq"])
        if event == "session_end" and data.get("reason") == "completed":
            left = [s for s in st.steps if s.phase and not s.practice and (s.clip, s.phase) not in st.done]
            if left:
                raise SessionError(f"event {ev['seq']} (session_end): {len(left)} viewing(s) of the plan are not done",
                                   status=409)
        client_ms = ev.get("client_ms")
        extra = {"client_ms": round(float(client_ms), 3)} if isinstance(client_ms, int | float) and not isinstance(
            client_ms, bool) else {}
        st.log.write(event, clip=clip, clip_sha256=stim.sha256 if stim else None, phase=phase, media_time_us=media,
                     monotonic_ns=time.monotonic_ns(), **data, **extra)
        if event == "consent" and data.get("accepted") is True:
            st.consented = True
        if event in ("clip_end", "intervals_final"):
            st.done.add((clip, phase))
        if event == "session_end" and data.get("reason") == "completed":
            st.completed = True
            self.store.mark_completed(st.code)

    def close(self) -> None:
        for st in self.starts.values():
            st.log.close()
        self.starts.clear()


def _end_us(stim) -> int:
    """The latest media time (us) an event of ``stim`` may carry."""
    return int(round(stim.duration_s * 1e6)) + END_SLACK_US


def _environment(env) -> dict:
    """What session_start records about the browser (bounded, no free text beyond the user agent)."""
    env = env if isinstance(env, dict) else {}
    screen = env.get("screen") if isinstance(env.get("screen"), dict) else {}

    def num(x):
        return round(float(x), 3) if isinstance(x, int | float) and not isinstance(x, bool) else None
    out = {"screen": {"width": num(screen.get("width")), "height": num(screen.get("height")),
                      "refresh_hz": num(screen.get("refresh_hz"))},
           "versions": {"browser": str(env.get("user_agent", ""))[:300],
                        "frame_callback": bool(env.get("frame_callback"))}}
    if env.get("webdriver") is True:  # navigator.webdriver: a simulated participant (study_app.browser)
        out["simulated_input"] = {"source": "automated browser (navigator.webdriver)"}
    return out


def _check_data(event: str, data: dict, stim, seq: int) -> None:
    where = f"event {seq} ({event})"
    for k, v in data.items():
        if k in ("intervals_us", "edges_live"):
            continue
        if not (isinstance(v, bool | int | float) or (isinstance(v, str) and len(v) <= 40)):
            raise SessionError(f"{where}: data.{k} must be a flag, a number or a short word")
    if event == "consent" and not isinstance(data.get("accepted"), bool):
        raise SessionError(f"{where}: data.accepted must be true or false")
    if event == "intervals_final":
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
