"""Ratings of one clip at a time: absolute category rating on ITU-T P.910's five labelled
categories (default: 5 Excellent, 4 Good, 3 Fair, 2 Poor, 1 Bad), or a continuous slider 0-100.

Record ``rating``: ``{test, trial, stimulus, score, rt_ms, plays}``: ``score`` a whole number 1-5 (ACR)
or a number 0-100 (slider).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..settings import setting
from . import _records

NAME = "rating"
RECORD = "rating"
STEP = "trial"  # its trials' step in a session (study_app.protocol.session): one clip, then the answer
ACR_LABELS = ("Bad", "Poor", "Fair", "Good", "Excellent")  # ITU-T P.910, scores 1-5
SHOWN = ("question", "scale", "labels", "max_plays")
STIMULI = ("stimulus",)
RESPONSE = ("score", "rt_ms")


@dataclass(frozen=True)
class Params:
    question: str = setting("How natural is the face's movement?", max_len=300)
    scale: str = setting("acr5", choices=("acr5", "slider"))
    labels: tuple[str, ...] = setting(ACR_LABELS, min_len=5, max_len=5)  # acr5: scores 1..5, lowest first
    max_plays: int = setting(2, ge=1, le=10, unit="plays, the first included")
    include_captured: bool = setting(True)


def params_problems(p: Params) -> list[str]:
    return [f"labels: label {i} is empty" for i, x in enumerate(p.labels, 1) if not x.strip()]


def record_problems(data, params: Params | None = None) -> list[str]:
    """``params``: the test's (its ``scale``: 1-5 whole or 0-100); None accepts either range."""
    scale = params.scale if params is not None else None
    out: list[str] = []
    _records.unknown(data, {"test", "trial", "stimulus", "score", "rt_ms", "plays"}, out)
    _records.test(data, out)
    _records.trial(data, out)
    _records.stimulus(data, "stimulus", out)
    if scale == "acr5":
        _records.number(data, "score", 1, 5, out, whole=True)
    else:
        _records.number(data, "score", 0, 100, out)
    _records.rt_ms(data, out)
    _records.plays(data, out)
    if params is not None:
        _records.max_plays(data, params.max_plays, out)
    return out
