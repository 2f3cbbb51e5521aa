"""A/B in the app and on the page (:mod:`conventions.paradigms.ab`): A / B, and N for no
preference where the test offers it; every pair of slots on every item, in the orientation and
order of :func:`conventions.paradigms.ab.trials` for the participant's number."""

from __future__ import annotations

from conventions.paradigms import ab as _spec
from study_app.protocol.paradigms._shared import clip_intro, paired_clips

NAME = _spec.NAME
UNIT = "clips"
ANSWER, CONFIDENCE_FIELD = "choice", False  # the record field the answer sets; no confidence field
DEFAULT_BUTTON = 0  # the answer a test driver gives when told none: its button's place


def answer_keys(params) -> list[tuple[str, str, object]]:
    a, b = ("left", "right") if params.layout == "side_by_side" else ("first", "second")
    keys = [(f"A: the {a} one", "A", "a"), (f"B: the {b} one", "B", "b")]
    return keys + ([("N: no preference", "N", "none")] if params.no_preference else [])


def how(params) -> str:
    return "Each clip shows two faces speaking the same words" + (
        " side by side." if getattr(params, "layout", "") == "side_by_side" else ", one after the other.")


def anchors(params) -> list[str]:
    return []


trials = paired_clips(_spec.trials)


def intro(params) -> str:
    return clip_intro(how(params), answer_keys(params), params)


def slider(params) -> bool:
    return False


def asks_confidence(params) -> bool:
    return False


def random_answer(rng, params):
    """A simulated participant's answer when its plan gives none (``rng``: random.Random)."""
    return rng.choice("ab")


def keys_for(answer, slider: bool) -> list[str]:
    """The keys (Qt's names without ``Key_``) a participant presses to give ``answer``."""
    return ["N" if answer == "none" else answer.upper()]
