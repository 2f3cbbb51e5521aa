"""What may happen next in a session: the session plan (:func:`study_app.protocol.session.session_steps`)
as a state machine over the session log's events. Written once and used by every party that
writes or reads a session: the desktop app (:class:`study_app.desktop.steps.SessionRunner` checks each
record before writing it), the online server (:class:`study_app.online.sessions.OnlineStudy` refuses an
event a page sends out of turn, naming the rule) and the analysis (``analysis.scoring.load`` replays each
log and excludes one that leaves the plan).

A start of a session is one log file. It opens with ``session_start`` and, for each clip of the
plan's ``interrupted`` list, one ``clip_interrupted``; then come the steps, each in its order.
:data:`TABLE` gives, for each step kind and the state within it, the events that may come next
and the state each leads to (``NEXT``: the step is done, the next one begins; ``END``: the
session has ended and nothing more may be written)::

    step kind     state      event                          next
    open          ready      session_start                  opened
    open          opened     clip_interrupted (its clips)   opened      (passed by any other event)
    consent       ready      consent (accepted)             NEXT
    consent       ready      consent (declined)             declined
    consent       declined   session_end (consent declined) END
    continue      ready      (nothing: passed by the next step's event)
    instructions  ready      instructions                   NEXT
    break         ready      break_start                    open
    break         open       break_end                      NEXT
    first         ready      clip_start                     playing
    first         playing    mark_press                     held
    first         playing    clip_end                       NEXT
    first         held       mark_release                   playing
    repeated      ready      clip_start                     open
    repeated      open       intervals_final                NEXT
    test_intro    ready      test_start                     NEXT
    trial         ready      clip_start                     playing
    trial         playing    clip_end                       answer
    trial         answer     clip_start (plays < max_plays) playing
    trial         answer     the test's response record     NEXT
    screen        ready      clip_start (a sample or the reference)   playing
    screen        playing    clip_start (another)           playing     (the one playing is stopped)
    screen        playing    clip_end (of the one playing)  open
    screen        open       clip_start                     playing
    screen        open       the test's response record (every sample played to its end)   NEXT
    end           ready      session_end (completed)        END
    (any but open/ready and END)  session_end (window closed)  END   an early end; a later start resumes

Clip events must name the step's clip and phase. A trial's response (``ab_choice``, ``rating``,
``real_or_generated``: ``conventions.paradigms``) must be its test's record, name the step's test,
trial and stimuli and the plays counted here, and pass its type's check with the test's
parameters; ``test_start`` names its test and type. ``free_breaks`` (the analysis of logs that do
not record ``break_every``): the plan has no break steps, and a break (``break_start`` then
``break_end``) may come wherever a step is about to begin.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from conventions.errors import InputError
from study_app.protocol.session import JUDGED_KINDS, RESPONSE_EVENTS, Step

NEXT, END = "NEXT", "END"
READY = "ready"

TABLE: dict[tuple[str, str], dict[str, str]] = {
    ("open", READY): {"session_start": "opened"},
    ("open", "opened"): {"clip_interrupted": "opened"},
    ("consent", READY): {"consent accepted": NEXT, "consent declined": "declined"},
    ("consent", "declined"): {"session_end consent declined": END},
    ("continue", READY): {},
    ("instructions", READY): {"instructions": NEXT},
    ("break", READY): {"break_start": "open"},
    ("break", "open"): {"break_end": NEXT},
    ("first", READY): {"clip_start": "playing"},
    ("first", "playing"): {"mark_press": "held", "clip_end": NEXT},
    ("first", "held"): {"mark_release": "playing"},
    ("repeated", READY): {"clip_start": "open"},
    ("repeated", "open"): {"intervals_final": NEXT},
    ("test_intro", READY): {"test_start": NEXT},
    ("trial", READY): {"clip_start": "playing"},
    ("trial", "playing"): {"clip_end": "answer"},
    ("trial", "answer"): {"clip_start": "playing", **{e: NEXT for e in RESPONSE_EVENTS}},
    ("screen", READY): {"clip_start": "playing"},
    ("screen", "playing"): {"clip_start": "playing", "clip_end": "open"},
    ("screen", "open"): {"clip_start": "playing", **{e: NEXT for e in RESPONSE_EVENTS}},
    ("end", READY): {"session_end completed": END},
}
#: States left for the next step's event when the event is not theirs (they record nothing more).
PASSABLE = {("open", "opened"), ("continue", READY)}
#: An early end (a closed window): allowed once the log is open, until the session has ended.
EARLY_END = "session_end window closed"
#: The reasons a ``session_end`` may give.
END_REASONS = ("completed", "consent declined", "window closed")
CLIP_EVENTS = ("clip_start", "mark_press", "mark_release", "clip_end", "intervals_final", "clip_interrupted",
               *RESPONSE_EVENTS)
RECORD_FIELDS = ("clip", "clip_sha256", "phase", "media_time_us", "monotonic_ns")  # the rest of ``write``'s are data


class PlanError(InputError):
    """An event that the session plan does not allow now; ``rule`` names the rule broken."""

    def __init__(self, message: str, rule: str = "plan"):
        super().__init__(message)
        self.rule = rule


def label(event: str, data: dict | None = None) -> str:
    """The event as :data:`TABLE` names it: ``consent accepted`` / ``consent declined``,
    ``session_end <reason>``, else the event itself."""
    data = data or {}
    if event == "consent":
        return "consent accepted" if data.get("accepted") is True else "consent declined"
    if event == "session_end":
        return f"session_end {data.get('reason')}"
    return event


@dataclass
class SessionMachine:
    """One start of a session (one log file) following ``steps`` (module docstring)."""

    steps: Sequence[Step]
    interrupted: frozenset = frozenset()  # clips whose clip_interrupted this start writes
    free_breaks: bool = False
    index: int = 0  # the step at hand; 0 is the opening
    state: str = READY
    recorded_interrupted: set = field(default_factory=set)
    in_break: bool = False  # free_breaks: a break is open
    completed: bool = False  # ended with session_end (completed)
    tests: tuple = ()  # the manifest's tests (stimuli.bundle.manifest.TestSpec): the judged trials' parameters
    plays: int = 0  # plays of the trial at hand so far
    playing: str | None = None  # mushra: the clip playing
    played_out: set = field(default_factory=set)  # mushra: the clips played to their end on this screen

    def __post_init__(self):
        steps = [s for s in self.steps if not (self.free_breaks and s.kind == "break")]
        self.steps = [Step("open"), *steps]
        self.interrupted = frozenset(self.interrupted)

    @property
    def step(self) -> Step | None:
        return self.steps[self.index] if self.index < len(self.steps) else None

    @property
    def ended(self) -> bool:
        return self.state == END

    def upcoming(self) -> Step | None:
        """The step the next event belongs to (passing steps that record nothing more)."""
        index, state = self.index, self.state
        while index + 1 < len(self.steps) and (self.steps[index].kind, state) in PASSABLE:
            index, state = index + 1, READY
        return None if self.ended or index >= len(self.steps) else self.steps[index]

    def done_viewings(self) -> list[tuple[str, str]]:
        """(clip, phase) of the viewings completed so far in this start (practice included)."""
        return [(s.clip, s.kind) for s in self.steps[1:self.index] if s.phase]

    def next_viewing(self) -> Step | None:
        """The viewing the session is at, or comes to next (passing text screens and breaks);
        None before an accepted consent, after the end, or when no viewing is left."""
        if self.ended:
            return None
        for s in self.steps[self.index:]:
            if s.kind == "consent":
                return None
            if s.phase:
                return s
        return None

    def expected(self) -> str:
        """What may come next, in words (for messages)."""
        if self.ended:
            return "nothing: the session has ended"
        s = self.step
        options = sorted(TABLE[(s.kind, self.state)])
        if s.kind == "open" and not self.interrupted - self.recorded_interrupted:
            options = [o for o in options if o != "clip_interrupted"]
        where = f"{'the practice' if s.practice else 'clip ' + str(s.clip)}, {s.kind} viewing" if s.phase else \
            f"the {s.kind} step"
        if (s.kind, self.state) in PASSABLE and self.index + 1 < len(self.steps):
            nxt = self.copy()
            nxt._advance()
            return f"{' or '.join(options) + ' or ' if options else ''}{nxt.expected()}"
        return f"{' or '.join(options) or 'nothing'} ({where})"

    def copy(self) -> SessionMachine:
        """An independent copy (to try events on before they are recorded)."""
        out = copy.copy(self)
        out.recorded_interrupted = set(self.recorded_interrupted)
        out.played_out = set(self.played_out)
        return out

    def check(self, event: str, clip: str | None = None, phase: str | None = None, data: dict | None = None) -> None:
        """Raise :class:`PlanError` unless the event may come now; changes nothing."""
        self.copy().accept(event, clip, phase, data)

    def accept(self, event: str, clip: str | None = None, phase: str | None = None, data: dict | None = None) -> None:
        """Move on by one event, or raise :class:`PlanError` (and stay) if the plan does not allow it."""
        name = label(event, data)
        if self.ended:
            raise PlanError(f"{event}: the session has ended; nothing more may be recorded", rule="ended")
        if event == "session_end" and (data or {}).get("reason") not in END_REASONS:
            raise PlanError(f"session_end: reason must be one of {', '.join(END_REASONS)}", rule="fields")
        if name == EARLY_END and (self.index > 0 or self.state != READY):  # once session_start is written
            self.state, self.in_break = END, False
            return
        if self.free_breaks and self._free_break(name):
            return
        index, state = self.index, self.state
        while True:
            s = self.steps[index] if index < len(self.steps) else None
            if s is None:
                raise PlanError(f"{event}: the plan has no step left", rule="plan")
            nxt = TABLE[(s.kind, state)].get(name)
            if nxt is not None:
                self._check_clip(s, event, clip, phase, data)
                break
            if (s.kind, state) in PASSABLE:
                index, state = index + 1, READY
                continue
            raise self._refusal(event, clip, phase, s, state)
        self.index, self.state = index, state
        if event == "clip_interrupted":
            self.recorded_interrupted.add(clip)
        if s.kind in JUDGED_KINDS and event == "clip_start":
            self.plays += 1
            self.playing = clip
        elif s.kind == "screen" and event == "clip_end":
            self.played_out.add(clip)
            self.playing = None
        if nxt == NEXT:
            self._advance()
        elif nxt == END:
            self.state, self.completed = END, name == "session_end completed"
        else:
            self.state = nxt

    def write(self, log, event: str, **fields) -> dict:
        """Accept the event, then write it to ``log`` (a :class:`study_app.protocol.log.SessionLog`) with
        ``log.write(event, **fields)``: the record is written only if the plan allows it."""
        self.accept(event, fields.get("clip"), fields.get("phase"),
                    {k: v for k, v in fields.items() if k not in RECORD_FIELDS})
        return log.write(event, **fields)

    def _advance(self) -> None:
        self.index, self.state, self.plays = self.index + 1, READY, 0
        self.playing, self.played_out = None, set()

    def _free_break(self, name: str) -> bool:
        if self.in_break:
            if name != "break_end":
                raise PlanError(f"{name}: a break is open (break_end comes next)", rule="plan")
            self.in_break = False
            return True
        at_step_start = (self.index > 0 and self.state == READY) or (self.step.kind, self.state) in PASSABLE
        if name == "break_start" and at_step_start:
            self.in_break = True
            return True
        return False

    def _check_trial(self, s: Step, event: str, data: dict) -> None:
        """A judged test's events (module docstring)."""
        from conventions.paradigms import TYPES, record_problems

        if s.kind == "test_intro":
            if data.get("test") != s.test or data.get("type") != s.type:
                raise PlanError(f"test_start: the plan's test now is number {s.test} ({s.type})", rule="plan")
            return
        if event == "clip_start" and self.plays >= s.max_plays:
            raise PlanError(f"clip_start: trial {s.trial} was played {self.plays} times; the test allows "
                            f"{s.max_plays}", rule="plays")
        if event not in RESPONSE_EVENTS:
            return
        decl = TYPES[s.type]
        if event != decl.RECORD:
            raise PlanError(f"{event}: trial {s.trial} of test {s.test} is answered by {decl.RECORD}", rule="plan")
        params = self.tests[s.test].params if s.test < len(self.tests) else None
        problems = record_problems(s.type, data, params)
        expected = {"test": s.test, "trial": s.trial, "plays": self.plays,
                    **dict(zip(decl.STIMULI, s.shown, strict=True))}
        problems += [f"{k} = {data.get(k)!r}: the plan's is {v!r}" for k, v in expected.items() if data.get(k) != v]
        if problems:
            raise PlanError(f"{event}: " + "; ".join(problems), rule="fields")

    def _check_screen(self, s: Step, event: str, clip, phase, data: dict) -> None:
        """A screen of several clips (MUSHRA's): any of them may play, the record comes once each
        was played to its end."""
        from conventions.paradigms import TYPES, record_problems

        decl = TYPES[s.type]
        if event in CLIP_EVENTS and (phase != "trial" or (clip not in s.shown and clip != s.clip)):
            raise PlanError(f"{event}: clip {str(clip)[:40]!r} ({phase}) is not on this screen", rule="plan")
        if event == "clip_end" and clip != self.playing:
            raise PlanError(f"clip_end: clip {str(clip)[:40]!r} is not the one playing", rule="plan")
        if event == "clip_start" and self.plays >= s.max_plays:
            raise PlanError(f"clip_start: {self.plays} plays on this screen; at most {s.max_plays}", rule="plays")
        if event not in RESPONSE_EVENTS:
            return
        if event != decl.RECORD:
            raise PlanError(f"{event}: screen {s.trial} of test {s.test} is answered by {decl.RECORD}", rule="plan")
        params = self.tests[s.test].params if s.test < len(self.tests) else None
        problems = record_problems(s.type, data, params)
        expected = {"test": s.test, "trial": s.trial, decl.STIMULI[0]: list(s.shown)}
        problems += [f"{k} = {data.get(k)!r}: the plan's is {v!r}" for k, v in expected.items() if data.get(k) != v]
        unplayed = [c for c in s.shown if c not in self.played_out]
        if unplayed:
            problems.append(f"{len(unplayed)} sample(s) not played to their end: {', '.join(unplayed)}")
        if problems:
            raise PlanError(f"{event}: " + "; ".join(problems), rule="fields")

    def _check_clip(self, s: Step, event: str, clip, phase, data: dict | None = None) -> None:
        if s.kind == "screen":
            return self._check_screen(s, event, clip, phase, data or {})
        if s.kind in ("trial", "test_intro"):
            self._check_trial(s, event, data or {})
        if event == "clip_interrupted":
            if clip not in self.interrupted or clip in self.recorded_interrupted or phase != "first":
                raise PlanError(f"clip_interrupted: clip {str(clip)[:40]!r} is not a first viewing this start records "
                                "as interrupted", rule="plan")
            return
        if event in CLIP_EVENTS and (clip != s.clip or phase != s.kind):
            raise PlanError(f"{event}: the plan's viewing now is {self._where(s)}, not clip {str(clip)[:40]!r} "
                            f"({phase} viewing)", rule="plan")

    @staticmethod
    def _where(s: Step) -> str:
        return f"{'the practice clip ' + str(s.clip) if s.practice else 'clip ' + str(s.clip)} ({s.kind} viewing)"

    def _refusal(self, event: str, clip, phase, s: Step, state: str) -> PlanError:
        if s.kind == "consent" and state == READY and event in CLIP_EVENTS:
            return PlanError(f"{event}: no clip before an accepted consent (the ethics rule)", rule="consent")
        return PlanError(f"{event}{' (clip ' + str(clip)[:40] + ', ' + str(phase) + ' viewing)' if clip else ''} "
                         f"is not allowed now; expected: {self.expected()}", rule="plan")


def replay(machine: SessionMachine, records: Iterable[dict], where: str = "") -> SessionMachine:
    """Feed ``records`` (session-log records) to ``machine``; a :class:`PlanError` names the line."""
    for k, r in enumerate(records):
        try:
            machine.accept(r["event"], r.get("clip"), r.get("phase"), r.get("data"))
        except PlanError as exc:
            raise PlanError(f"{where}:{k + 1}: {exc}" if where else str(exc), rule=exc.rule) from None
    return machine
