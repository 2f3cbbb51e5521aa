"""Ratings in the app and on the page (:mod:`conventions.paradigms.rating`): 1-5 for ACR
(lowest first), or the slider (Left/Right or the pointer, then S or its button); every clip once,
in the participant's shuffled order."""

from __future__ import annotations

from conventions.paradigms import rating as _spec
from study_app.protocol.paradigms._shared import clip_intro, shuffled_clips

NAME = _spec.NAME
UNIT = "clips"
ANSWER, CONFIDENCE_FIELD = "score", False  # the record field the answer sets; no confidence field
DEFAULT_BUTTON = 3  # the answer a test driver gives when told none: its button's place


def answer_keys(params) -> list[tuple[str, str, object]]:
    if params.scale == "slider":
        return []
    return [(f"{k}: {label}", str(k), k) for k, label in enumerate(params.labels, 1)]


def how(params) -> str:
    return "Each clip shows one face speaking."


def anchors(params) -> list[str]:
    from study_app.protocol.screens import slider_anchors

    return slider_anchors(params) if params.scale == "slider" else []


trials = shuffled_clips


def intro(params) -> str:
    return clip_intro(how(params), answer_keys(params), params)


def slider(params) -> bool:
    return params.scale == "slider"


def asks_confidence(params) -> bool:
    return False


def random_answer(rng, params):
    """A simulated participant's answer when its plan gives none (``rng``: random.Random)."""
    return rng.randint(1, 5) if params.scale == "acr5" else rng.randint(0, 100)


def keys_for(answer, slider: bool) -> list[str]:
    """The keys (Qt's names without ``Key_``) a participant presses to give ``answer``: on the
    slider (``slider``), step by step from its middle (moved away and back for 50, so that it
    counts as touched), then S."""
    if not slider:
        return [str(int(answer))]
    steps = ["Right" if answer > 50 else "Left"] * abs(int(answer) - 50) or ["Right", "Left"]
    return [*steps, "S"]
