"""What a judged test's screens say and which keys answer them (every judged type of
:data:`conventions.paradigms.JUDGED`): one definition for the desktop app (:mod:`study_app.desktop.steps`) and the page
(the server sends it with the plan, :mod:`study_app.online.sessions`). No Qt.

Keys: each type's plugin gives its answers (:mod:`study_app.protocol.paradigms`: A / B and N for A/B, 1-5
for ACR ratings, 1-7 for CCR, C / G for real-or-generated); the slider moves with Left/Right or
the pointer and is submitted with S or its button, once moved; a confidence 1-5 follows where
the test asks. R plays the clip again while the test's ``max_plays`` allow. Enter and Space
answer nothing.
"""

from __future__ import annotations

from conventions.paradigms import RECORDS
from study_app.protocol.paradigms import PLUGINS


def answer_keys(test_type: str, params) -> list[tuple[str, str, object]]:
    """(button label, key name, value) of a judged test's answers (module docstring)."""
    return PLUGINS[test_type].answer_keys(params)


CONFIDENCE = [(f"{k}: {label}", str(k), k) for k, label in enumerate(
    ("guessing", "unsure", "fairly sure", "sure", "certain"), 1)]


def intro_text(test_type: str, params) -> str:
    """A judged test's opening screen: its question and how to answer (the screen adds the number
    of clips and how to begin), as the type's plugin words it."""
    return PLUGINS[test_type].intro(params)


def slider_anchors(params) -> list[str]:
    """The slider's labels, spread evenly from 0 (the first) to 100 (the last): the test's labels
    with their scores ("0 Bad", "25 Poor", ..., "100 Excellent")."""
    n = len(params.labels)
    return [f"{round(100 * k / (n - 1))} {label}" for k, label in enumerate(params.labels)]


def page_record(spec) -> dict:
    """What the page gets of a test (``stimuli.bundle.manifest.TestSpec``): its type, its trial record's
    event, shown parameters, opening text and answers (label, key name, value)."""
    if spec.type not in PLUGINS:  # the detection test: the page knows it
        return {"type": spec.type}
    rec = spec.as_record()
    return {"type": spec.type, "record": RECORDS[spec.type], "params": rec["params"],
            "answers": [list(a) for a in answer_keys(spec.type, spec.params)],
            "confidence": [list(a) for a in CONFIDENCE], "intro": intro_text(spec.type, spec.params),
            "anchors": PLUGINS[spec.type].anchors(spec.params), "unit": PLUGINS[spec.type].UNIT,
            "slider": PLUGINS[spec.type].slider(spec.params),
            "asks_confidence": PLUGINS[spec.type].asks_confidence(spec.params),
            "answer_field": PLUGINS[spec.type].ANSWER, "confidence_field": PLUGINS[spec.type].CONFIDENCE_FIELD}
