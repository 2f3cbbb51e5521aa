"""The session state machine (study_app/protocol/machine.py), tested as its table: in every state, every
event the page or the app could send is either the one transition the specification below
allows, or refused naming the rule, with the machine left where it was. The specification is
written here by hand from the plan (docs/app.md), not taken from the module."""

from __future__ import annotations

import pytest

from study_app.protocol.machine import PlanError, SessionMachine, replay
from study_app.protocol.session import Step

C, D, P = "clipC", "clipD", "practice"

# (step kind, state) -> {event label: next (kind, state)}; "next step" moves to the following step
SPEC = {
    ("open", "ready"): {"session_start": ("open", "opened")},
    ("open", "opened"): {"clip_interrupted": ("open", "opened")},
    ("consent", "ready"): {"consent accepted": "next step", "consent declined": ("consent", "declined")},
    ("consent", "declined"): {"session_end consent declined": "ended"},
    ("instructions", "ready"): {"instructions": "next step"},
    ("break", "ready"): {"break_start": ("break", "open")},
    ("break", "open"): {"break_end": "next step"},
    ("first", "ready"): {"clip_start": ("first", "playing")},
    ("first", "playing"): {"mark_press": ("first", "held"), "clip_end": "next step"},
    ("first", "held"): {"mark_release": ("first", "playing")},
    ("repeated", "ready"): {"clip_start": ("repeated", "open")},
    ("repeated", "open"): {"intervals_final": "next step"},
    ("end", "ready"): {"session_end completed": "ended"},
}

LABELS = ["session_start", "clip_interrupted", "consent accepted", "consent declined", "instructions",
          "break_start", "break_end", "clip_start", "mark_press", "mark_release", "clip_end", "intervals_final",
          "session_end completed", "session_end consent declined", "session_end window closed"]


def event_of(label: str, step: Step | None):
    """(event, clip, phase, data) for a label, about the step's clip where it has one."""
    if label.startswith("consent"):
        return "consent", None, None, {"accepted": label == "consent accepted"}
    if label.startswith("session_end"):
        return "session_end", None, None, {"reason": label.removeprefix("session_end ")}
    if label in ("clip_start", "mark_press", "mark_release", "clip_end", "intervals_final"):
        return label, step.clip if step and step.clip else C, step.kind if step and step.phase else "first", {}
    if label == "clip_interrupted":
        return label, D, "first", {}
    return label, None, None, {}


# a plan with every kind of step; the machine is driven to each (kind, state) by a known prefix
PLAN = [Step("consent"), Step("instructions"), Step("first", P, practice=True), Step("repeated", P, practice=True),
        Step("first", C, position=1), Step("repeated", C, position=1), Step("break"), Step("first", D, position=2),
        Step("end")]
def fresh(**kw) -> SessionMachine:
    return SessionMachine(PLAN, frozenset({D}), **kw)


STEP_EVENTS = {  # the events that make up each step of PLAN, in order, and the state after each
    "consent": [("consent accepted", None)], "instructions": [("instructions", None)],
    "first": [("clip_start", "playing"), ("mark_press", "held"), ("mark_release", "playing"), ("clip_end", None)],
    "repeated": [("clip_start", "open"), ("intervals_final", None)],
    "break": [("break_start", "open"), ("break_end", None)],
}


def at(target):
    """A machine standing at ``target`` (the first step of PLAN of that kind), and that step's
    index in PLAN (-1 for the opening)."""
    m = fresh()
    if target == ("open", "ready"):
        return m, -1
    if target == ("consent", "ready"):  # the opening (with nothing to record) stands until the consent's event
        m = SessionMachine(PLAN, frozenset())
        m.accept("session_start")
        return m, 0
    m.accept("session_start")
    if target == ("open", "opened"):
        return m, -1
    if target == ("consent", "declined"):
        m.accept("consent", data={"accepted": False})
        return m, 0
    for k, step in enumerate(PLAN):
        if step.kind == target[0] and target[1] == "ready":
            return m, k
        for label, state in STEP_EVENTS[step.kind]:
            event, clip, phase, data = event_of(label, step)
            m.accept(event, clip, phase, {"intervals_us": []} if event == "intervals_final" else data)
            if step.kind == target[0] and state == target[1]:
                return m, k
    raise AssertionError(f"PLAN never stands at {target}")


@pytest.mark.parametrize("target", list(SPEC))
@pytest.mark.parametrize("label", LABELS)
def test_every_event_in_every_state_follows_the_table(target, label):
    m, k = at(target)
    step_before, index_before, state_before = m.step, m.index, m.state
    allowed = SPEC[target]
    step = PLAN[k] if k >= 0 else None
    event, clip, phase, data = event_of(label, step)
    if event == "intervals_final":
        data = {"intervals_us": []}
    early_end = label == "session_end window closed" and target != ("open", "ready")
    passes = target == ("open", "opened")  # passed by the next step's events (the consent here)
    if label in allowed:
        m.accept(event, clip, phase, data)
        nxt = allowed[label]
        if nxt == "ended":
            assert m.ended and m.completed == (label == "session_end completed")
        elif nxt == "next step":
            assert m.step == PLAN[k + 1] and m.state == "ready"
        else:
            assert (m.step.kind, m.state) == nxt
    elif early_end:
        m.accept(event, clip, phase, data)
        assert m.ended and not m.completed
    elif passes and label in SPEC[("consent", "ready")]:
        m.accept(event, clip, phase, data)  # the opening is over: the consent step takes it
        assert m.step == (PLAN[1] if label == "consent accepted" else PLAN[0])
    else:
        with pytest.raises(PlanError) as err:
            m.accept(event, clip, phase, data)
        assert err.value.rule in ("plan", "consent", "fields")
        assert (m.step, m.index, m.state) == (step_before, index_before, state_before)  # refused: nothing moved


def test_nothing_after_the_end():
    m, _ = at(("end", "ready"))
    m.accept("session_end", data={"reason": "completed"})
    assert m.completed
    for label in LABELS:
        with pytest.raises(PlanError) as err:
            m.accept(*event_of(label, None))
        assert err.value.rule == "ended"


def test_clip_events_must_name_the_plan_s_clip_and_phase():
    m, _ = at(("first", "ready"))  # the practice's first viewing
    for clip, phase in ((C, "first"), (P, "repeated"), ("nope", "first")):
        with pytest.raises(PlanError, match="the plan's viewing now is the practice clip practice"):
            m.accept("clip_start", clip, phase)
    m.accept("clip_start", P, "first")
    with pytest.raises(PlanError, match="mark_release .*is not allowed now; expected: clip_end or mark_press"):
        m.accept("mark_release", P, "first")  # a release with no press


def test_the_cheats_of_a_hostile_page_are_refused():
    """The attacks tried against the server (issue 24), as events: each is refused by the plan."""
    whole = [("session_start", None, None, {}), ("consent", None, None, {"accepted": True}),
             ("instructions", None, None, {})]
    cases = {
        "clip_end for every clip without a start": [("clip_end", P, "first", {})],
        "the repeated viewing before the first": [("clip_start", P, "repeated", {})],
        "a later clip's first viewing first": [("clip_start", C, "first", {})],
        "a release with no press": [("clip_start", P, "first", {}), ("mark_release", P, "first", {})],
        "a second first viewing of a finished clip": [
            ("clip_start", P, "first", {}), ("clip_end", P, "first", {}), ("clip_start", P, "first", {})],
        "the end before the plan is done": [("session_end", None, None, {"reason": "completed"})],
        "a clip before consent": None,
    }
    for name, tail in cases.items():
        m = fresh()
        events = [whole[0], ("clip_start", P, "first", {})] if tail is None else whole + tail
        with pytest.raises(PlanError) as err:
            replay(m, [{"event": e, "clip": c, "phase": p, "data": d} for e, c, p, d in events], "log")
        assert f"log:{len(events)}:" in str(err.value), name
        assert err.value.rule == ("consent" if tail is None else "plan"), name


def test_clip_interrupted_only_for_the_plan_s_interrupted_clips_once_and_only_at_the_opening():
    m = fresh()
    m.accept("session_start")
    with pytest.raises(PlanError, match="not a first viewing this start records as interrupted"):
        m.accept("clip_interrupted", C, "first")
    m.accept("clip_interrupted", D, "first")
    with pytest.raises(PlanError):
        m.accept("clip_interrupted", D, "first")  # once
    m.accept("consent", data={"accepted": True})
    with pytest.raises(PlanError):
        m.accept("clip_interrupted", D, "first")  # only right after session_start


def test_a_whole_session_with_its_breaks_and_the_clips_it_may_fetch():
    m = fresh()
    assert m.next_viewing() is None
    m.accept("session_start")
    assert m.next_viewing() is None  # before consent: no clip at all
    m.accept("consent", data={"accepted": True})
    assert m.next_viewing().clip == P  # during the instructions: the practice comes next
    m.accept("instructions")
    for clip in (P, C):
        m.accept("clip_start", clip, "first")
        m.accept("mark_press", clip, "first")
        m.accept("mark_release", clip, "first")
        m.accept("clip_end", clip, "first")
        assert m.next_viewing().clip == clip  # its repeated viewing
        m.accept("clip_start", clip, "repeated")
        m.accept("intervals_final", clip, "repeated", {"intervals_us": []})
    assert m.step.kind == "break" and m.next_viewing().clip == D
    with pytest.raises(PlanError):
        m.accept("clip_start", D, "first")  # the break comes first
    m.accept("break_start")
    m.accept("break_end")
    m.accept("clip_start", D, "first")
    m.accept("clip_end", D, "first")
    assert m.next_viewing() is None and m.done_viewings()[-1] == (D, "first")
    m.accept("session_end", data={"reason": "completed"})
    assert m.completed


def test_free_breaks_for_logs_that_do_not_say_where_breaks_fell():
    m = fresh(free_breaks=True)
    for e, c, p, d in [("session_start", None, None, {}), ("break_start", None, None, {}),
                       ("break_end", None, None, {}), ("consent", None, None, {"accepted": True}),
                       ("instructions", None, None, {}), ("break_start", None, None, {}),
                       ("break_end", None, None, {}), ("clip_start", P, "first", {})]:
        m.accept(e, c, p, d)
    with pytest.raises(PlanError, match="not allowed now"):
        m.accept("break_start")  # not inside a viewing


def test_an_unknown_reason_to_end_is_refused():
    m, _ = at(("first", "playing"))
    with pytest.raises(PlanError, match="reason must be one of completed, consent declined, window closed"):
        m.accept("session_end", data={"reason": "bored"})
