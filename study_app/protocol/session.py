"""Session planning without Qt: participant groups, the clip order, where to resume, and the
sequence of screens (steps) a session shows. The desktop app (:mod:`study_app.desktop.app`), the
simulated observers (``analysis.simulation.observers``) and any other front end follow this one plan.

- Group: the manifest's participant groups are numbered 1..G; by default participant ``P017`` is
  in group ``(17 - 1) mod G + 1`` (the experimenter may choose another on the first screen).
- Order: the group's stimuli shuffled with ``random.Random(seed)``, the seed being the first
  8 bytes of SHA-256 of ``"<stimulus set>:<participant>"`` as an integer; it is logged in
  ``session_start`` so the order can be recomputed and audited.
- Resume (after a crash or kill): the plan continues at the first clip not completed. A clip is
  completed when every configured phase is done (``clip_end`` of the first viewing, and
  ``intervals_final`` of the repeated viewing). **Rule for an interrupted first viewing**: a
  participant who has seen part of a clip can no longer give a first impression of it, so it is
  never shown again as a first viewing; the new log records ``clip_interrupted`` for it (with the
  log and the marks that were made), analysis excludes it from first-viewing scores, and the
  session continues with that clip's repeated viewing (if configured), then the remaining clips.
- **Consent** (an ethics rule): no clip is shown before an accepted consent is recorded for this
  participant and session. A start whose earlier logs hold no ``consent`` record with
  ``accepted: true`` (a first start, a restart after a kill at the consent screen, or after a
  decline) shows consent again, then the instructions and the practice; a decline ends the session
  with a ``session_end`` (reason ``consent declined``), and a later start asks again.
- **Practice**: a practice clip not completed in every configured phase (e.g. the app was killed
  during it) is shown again from its start, after the instructions, when the session resumes.
- Steps (:func:`session_steps`): a new (or not yet consented) session shows consent, instructions,
  the practice clip (every configured phase), then each clip of the order in every configured
  phase, then the end; a resumed one shows a "continues" screen, the instructions and practice
  again if the practice was not completed, then what is left, then the end. **Breaks**: before the
  (n+1)-th clip shown in this start of the app, when n > 0 and n is a multiple of ``break_every``
  (the practice clip does not count; 0: no breaks).
- **Tests** (the manifest's ``tests``, in their order; :func:`test_steps`): the detection test's
  steps are the practice and clip viewings above; each judged test
  (:data:`conventions.paradigms.JUDGED`) shows its question on one screen (``test_intro``), then
  one ``trial`` step per video: the clip plays, may be played again up to the test's ``max_plays``, and is
  answered once it has played to its end. Trials: ``ab``: every pair of slots on every item in
  the orientation and order of ``conventions.paradigms.ab.trials`` for the participant's number
  (the code's digits minus one: P001 is 0) and the seed :func:`order_seed` of ``"test<k>"``;
  ``rating`` and ``real_or_generated``: every video of the test, shuffled with the seed of
  ``"<participant>:test<k>"``; ``mushra``: one screen (``Step("screen")``) per item, the items
  shuffled with that seed, the samples with the seed of ``"<participant>:test<k>:<item>"``. A
  resumed session leaves out the trials answered in earlier logs; a trial cut short is shown
  again from its start.
"""

from __future__ import annotations

import hashlib
import random
import re
from dataclasses import dataclass

from conventions.paradigms import RECORDS, STEPS


def default_group(participant: str, n_groups: int) -> int:
    """Group 1..n_groups from the participant code's number."""
    digits = re.sub(r"\D", "", participant)
    return (int(digits) - 1) % n_groups + 1 if digits else 1


def order_seed(stimulus_set: str, participant: str) -> int:
    return int.from_bytes(hashlib.sha256(f"{stimulus_set}:{participant}".encode()).digest()[:8], "big")


def clip_order(stimuli: list[str], stimulus_set: str, participant: str) -> tuple[list[str], int]:
    """The participant's presentation order of ``stimuli`` and the seed that produced it."""
    seed = order_seed(stimulus_set, participant)
    order = list(stimuli)
    random.Random(seed).shuffle(order)
    return order, seed


STEP_KINDS = ("consent", "continue", "instructions", "first", "repeated", "break", "test_intro", "trial", "screen",
              "end")
VIEWINGS = "viewings"  # test_steps: where the detection test's clip viewings go (its practice and clips)
TRIAL_PHASE = "trial"  # the phase a judged test's clip records carry
JUDGED_KINDS = tuple(dict.fromkeys(STEPS.values()))  # a judged test's trial: one video, or MUSHRA's screen


@dataclass(frozen=True)
class Step:
    """One screen of a session: a viewing (``kind`` = its phase, ``clip`` = the stimulus id), a
    judged test's trial (``kind`` = ``trial``: ``clip`` the video, ``test`` the test's place in the
    manifest's tests, ``trial`` its 0-based number, ``shown`` the stimulus ids its record names,
    ``type`` the test type), a test's opening screen (``test_intro``) or a text screen
    (consent, continue, instructions, break, end)."""

    kind: str
    clip: str | None = None
    practice: bool = False
    position: int = 0  # the clip's (trial's) 1-based place in the order (0: practice or no clip)
    test: int = 0
    trial: int = -1
    shown: tuple[str, ...] = ()
    type: str | None = None  # a judged test's type (conventions.paradigms)
    max_plays: int = 1
    total: int = 0  # trials of the test

    @property
    def phase(self) -> str | None:
        return self.kind if self.kind in ("first", "repeated") else TRIAL_PHASE if self.kind in JUDGED_KINDS else None

    def as_record(self) -> dict:
        """What a page gets of the step (``study_app.online.sessions``)."""
        d = {"kind": self.kind, "clip": self.clip, "practice": self.practice, "position": self.position}
        if self.kind in (*JUDGED_KINDS, "test_intro"):
            d |= {"test": self.test, "trial": self.trial, "type": self.type, "max_plays": self.max_plays,
                  "total": self.total}
        if self.kind == "screen":
            d["samples"] = list(self.shown)
        return d


#: What a ``clip_interrupted`` record says of the rule it follows.
INTERRUPTED_RULE = ("first viewing cut short: excluded from first-viewing scores; never shown again as a first "
                    "viewing; its repeated viewing follows")


@dataclass(frozen=True)
class ResumePlan:
    steps: tuple[Step, ...]  # what is still to do, in order
    completed: tuple[str, ...]  # clips with nothing left to do
    interrupted: tuple[str, ...]  # clips whose first viewing was cut short (never shown first again)
    resumes: tuple[str, ...]  # the earlier log files this plan continues

    def not_yet_recorded_interrupted(self, earlier: list) -> tuple[str, ...]:
        """The interrupted clips that no earlier log records as ``clip_interrupted`` yet: the new
        start writes a record for each."""
        recorded = {r["clip"] for log in earlier for r in log.records if r["event"] == "clip_interrupted"}
        return tuple(c for c in self.interrupted if c not in recorded)


def plan_session(order: list[str], phases: tuple[str, ...], earlier: list = ()) -> ResumePlan:
    """The steps left for ``order`` given earlier logs (``study_app.protocol.log.LogData``) of the same
    participant and session, oldest first (see the module docstring for the rule)."""
    done: dict[str, set[str]] = {c: set() for c in order}
    started_first: set[str] = set()
    interrupted: set[str] = set()
    for log in earlier:
        for r in log.records:
            clip = r.get("clip")
            if clip not in done:
                continue
            if r["event"] == "clip_start" and r["phase"] == "first":
                started_first.add(clip)
            elif r["event"] == "clip_end" and r["phase"] == "first":
                done[clip].add("first")
            elif r["event"] == "intervals_final" and r["phase"] == "repeated":
                done[clip].add("repeated")
            elif r["event"] == "clip_interrupted":
                interrupted.add(clip)
    interrupted |= {c for c in started_first if "first" not in done[c]}
    steps, completed = [], []
    for clip in order:
        todo = [p for p in phases if p not in done[clip] and not (p == "first" and clip in interrupted)]
        if todo:
            steps.extend(Step(p, clip) for p in todo)
        else:
            completed.append(clip)
    return ResumePlan(tuple(steps), tuple(completed), tuple(c for c in order if c in interrupted),
                      tuple(str(log.path) for log in earlier))


def break_before(clips_shown: int, break_every: int) -> bool:
    """Whether a break comes before the next clip, ``clips_shown`` clips into this start of the app."""
    return bool(break_every) and clips_shown > 0 and clips_shown % break_every == 0


def consented(earlier: list) -> bool:
    """Whether earlier logs of this participant and session record an accepted consent."""
    return any(r["event"] == "consent" and r["data"].get("accepted") is True for log in earlier for r in log.records)


def practice_done(practice: str | None, phases: tuple[str, ...], earlier: list) -> bool:
    """Whether the practice clip was completed in every phase in earlier logs (or there is none)."""
    if practice is None:
        return True
    done = set()
    for log in earlier:
        for r in log.records:
            if r.get("clip") == practice and (r["event"], r["phase"]) in (("clip_end", "first"),
                                                                         ("intervals_final", "repeated")):
                done.add(r["phase"])
    return set(phases) <= done


def participant_number(participant: str) -> int:
    """0, 1, 2, ... from the code's digits (P001 -> 0); 0 without digits."""
    digits = re.sub(r"\D", "", participant)
    return max(int(digits) - 1, 0) if digits else 0


#: the judged tests' records (conventions.paradigms.<type>.RECORD)
RESPONSE_EVENTS = tuple(RECORDS.values())


def test_steps(tests, participant: str, stimulus_set: str, earlier: list = ()) -> list[Step]:
    """The steps of the judged tests among ``tests`` (``stimuli.bundle.manifest.TestSpec``, in the session's
    order), each test's ``test_intro`` then its trials not yet answered in ``earlier`` logs
    (module docstring; each type's plugin plans its trials, :mod:`study_app.protocol.paradigms`); the
    detection test's place is marked by one ``Step(VIEWINGS)``."""
    from study_app.protocol.paradigms import PLUGINS

    answered = {(r["data"].get("test"), r["data"].get("trial")) for log in earlier for r in log.records
                if r["event"] in RESPONSE_EVENTS}
    out: list[Step] = []
    for k, t in enumerate(tests):
        if t.type not in PLUGINS:  # the detection test
            out.append(Step(VIEWINGS))
            continue
        planned = PLUGINS[t.type].trials(t, k, participant, stimulus_set)
        trials = [Step(STEPS[t.type], clip, position=i + 1, test=k, trial=i, type=t.type, shown=shown,
                       max_plays=plays, total=len(planned))
                  for i, (clip, shown, plays) in enumerate(planned) if (k, i) not in answered]
        if trials:
            out.append(Step("test_intro", test=k, type=t.type, total=len(planned)))
            out += trials
    return out


def session_steps(order: list[str], phases: tuple[str, ...], break_every: int, *, practice: str | None = None,
                  earlier: list = (), tests=None, participant: str = "", stimulus_set: str = ""
                  ) -> tuple[list[Step], ResumePlan]:
    """Every screen of a session, in order (module docstring), and the resume plan it follows.
    ``tests``: the manifest's (default: the detection test alone); ``participant`` and
    ``stimulus_set`` seed the judged tests' trials."""
    judged = test_steps(tests, participant, stimulus_set, earlier) if tests is not None else [Step(VIEWINGS)]
    detection = any(s.kind == VIEWINGS for s in judged)
    if not detection:
        order, practice = [], None
    resume = plan_session(order, phases, earlier)
    position = {clip: k + 1 for k, clip in enumerate(order)}
    steps: list[Step] = []
    practice_steps = [Step(p, practice, practice=True) for p in phases] if practice is not None else []
    if not consented(earlier):
        steps += [Step("consent"), Step("instructions"), *practice_steps]
    elif not practice_done(practice, phases, earlier):
        steps += [Step("continue"), Step("instructions"), *practice_steps]
    else:
        steps.append(Step("continue"))
    viewings = []
    shown, last = 0, None
    for s in resume.steps:
        if s.clip != last:
            if break_before(shown, break_every):
                viewings.append(Step("break"))
            shown, last = shown + 1, s.clip
        viewings.append(Step(s.kind, s.clip, position=position[s.clip]))
    for s in judged:
        steps += viewings if s.kind == VIEWINGS else [s]
    steps.append(Step("end"))
    return steps, resume
