"""CCR in the app and on the page (:mod:`conventions.paradigms.ccr`): after the pair has played,
keys 1-7 (or the buttons) give the second rendering's category against the first, -3 "much
worse" to +3 "much better"; every pair of slots on every item, in the orientation and order of
:func:`conventions.paradigms.ccr.trials` for the participant's number."""

from __future__ import annotations

from conventions.paradigms import ccr as _spec
from study_app.protocol.paradigms._shared import clip_intro, paired_clips

NAME = _spec.NAME
UNIT = "clips"
ANSWER, CONFIDENCE_FIELD = "score", False  # the record field the answer sets; no confidence field
DEFAULT_BUTTON = 3  # the answer a test driver gives when told none: its button's place ("about the same")


def answer_keys(params) -> list[tuple[str, str, object]]:
    return [(f"{k}: {label} ({score:+d})" if score else f"{k}: {label} (0)", str(k), score)
            for k, (score, label) in enumerate(zip(_spec.SCORES, params.labels, strict=True), 1)]


def how(params) -> str:
    return "Each clip shows two faces speaking the same words, one after the other."


def intro(params) -> str:
    return clip_intro(how(params), answer_keys(params), params)


def anchors(params) -> list[str]:
    return []


trials = paired_clips(_spec.trials)


def slider(params) -> bool:
    return False


def asks_confidence(params) -> bool:
    return False


def random_answer(rng, params):
    """A simulated participant's answer when its plan gives none (``rng``: random.Random)."""
    return rng.randint(-3, 3)


def keys_for(answer, slider: bool) -> list[str]:
    """The keys (Qt's names without ``Key_``) a participant presses to give ``answer`` (-3 .. 3)."""
    return [str(int(answer) + 4)]
