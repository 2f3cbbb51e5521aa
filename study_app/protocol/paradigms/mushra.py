"""MUSHRA in the app and on the page (:mod:`conventions.paradigms.mushra`): one screen per item
with the reference (R) and every system's sample (1, 2, ...), each rated on its slider; items and
samples in the participant's shuffled order."""

from __future__ import annotations

import random

from conventions.paradigms import mushra as _spec

NAME = _spec.NAME
UNIT = "screens"
ANSWER, CONFIDENCE_FIELD = "scores", False  # the record field the screen's answers set
PLAYS = 100  # plays of a screen's clips, all together


def answer_keys(params) -> list[tuple[str, str, object]]:
    return []


def intro(params) -> str:
    """The opening screen's text (a MUSHRA screen is not one clip answered by keys)."""
    return ("Each screen shows one speech: a reference (R) and several samples of it (1, 2, ...). Play each "
            f"sample to its end, then rate it on its slider:\n\n{params.question}\n\nR plays the reference, "
            "a number plays that sample, Up/Down move its slider (PageUp/PageDown by 10), S submits the screen.")


def anchors(params) -> list[str]:
    from conventions.paradigms import rating
    from study_app.protocol.screens import slider_anchors

    return slider_anchors(rating.Params())  # the ACR labels along 0-100


def trials(test, k: int, participant: str, stimulus_set: str) -> list[tuple[str, tuple[str, ...], int]]:
    from study_app.protocol.session import order_seed

    items = sorted({c.item for c in test.clips})
    random.Random(order_seed(stimulus_set, f"{participant}:test{k}")).shuffle(items)
    out = []
    for item in items:
        samples = [c.clip for c in test.clips if c.item == item]
        random.Random(order_seed(stimulus_set, f"{participant}:test{k}:{item}")).shuffle(samples)
        out.append((test.reference[item], tuple(samples), PLAYS))
    return out


def slider(params) -> bool:
    return True


def asks_confidence(params) -> bool:
    return False
