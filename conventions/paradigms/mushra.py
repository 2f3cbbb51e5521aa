"""Multi-stimulus ratings in the manner of MUSHRA (ITU-R BS.1534-3): the clips of one speech by
every condition on one screen, each rated 0-100 (Excellent 80-100 ... Bad 0-20), among them a
hidden reference (captured motion) and an anchor (by default the mismatched-speech control).

Post-screening (BS.1534-3, section 4.1.2): a participant who rates the hidden reference below
``reference_min`` for more than ``max_failed_share`` of the items is flagged and, with
``exclude_flagged``, left out of the analysis; the rule is stated in the report.

Screen: the item's reference (captured motion, labelled) and its samples (every system, the
hidden reference and the anchor among them, in an order shuffled per participant), each with a
slider 0-100; every sample must be played to its end at least once before the ratings are
submitted.

Record ``mushra_ratings``: ``{test, trial, stimuli: [ids, in the order shown], scores: [0-100 each],
rt_ms}``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..settings import setting
from . import _records

NAME = "mushra"
RECORD = "mushra_ratings"
STEP = "screen"  # its trials' step in a session (study_app.protocol.session): one screen of several clips
MAX_STIMULI = 12
SHOWN = ("question",)
STIMULI = ("stimuli",)
RESPONSE = ("scores", "rt_ms")


@dataclass(frozen=True)
class Params:
    question: str = setting("Rate how natural each face moves, against the reference.", max_len=300)
    anchor: str = setting("control", max_len=64)  # the condition shown as the anchor ("" for none)
    reference_min: float = setting(90.0, ge=0, le=100, unit="score")
    max_failed_share: float = setting(0.15, ge=0, le=1)
    exclude_flagged: bool = setting(True)


def params_problems(p: Params) -> list[str]:
    return []


def record_problems(data, params: Params | None = None) -> list[str]:
    out: list[str] = []
    _records.unknown(data, {"test", "trial", "stimuli", "scores", "rt_ms"}, out)
    _records.test(data, out)
    _records.trial(data, out)
    stimuli, scores = data.get("stimuli"), data.get("scores")
    if not isinstance(stimuli, list) or not 2 <= len(stimuli) <= MAX_STIMULI:
        out.append(f"stimuli: must be a list of 2 to {MAX_STIMULI} stimulus ids")
    else:
        for k, s in enumerate(stimuli):
            _records.stimulus({"s": s}, "s", sub := [])
            out += [f"stimuli[{k}]: {p.split(': ', 1)[1]}" for p in sub]
        if len(set(map(str, stimuli))) != len(stimuli):
            out.append("stimuli: a clip is listed twice")
    if not isinstance(scores, list) or not isinstance(stimuli, list) or len(scores) != len(stimuli):
        out.append("scores: must be a list of one score per stimulus")
    else:
        for k, v in enumerate(scores):
            _records.number({"score": v}, "score", 0, 100, sub := [])
            out += [f"scores[{k}]: {p.split(': ', 1)[1]}" for p in sub]
    _records.rt_ms(data, out)
    return out
