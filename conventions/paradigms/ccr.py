"""Comparison category rating (CCR, ITU-T P.800 Annex E): two renderings of the same speech by
different conditions (captured motion may be one), one after the other in one video; the
participant rates the second compared to the first on seven categories, from -3 "much worse"
through 0 "about the same" to +3 "much better".

Plan (:func:`trials`): every pair of the test's conditions on every item, each condition shown
equally often first and second over participants (as A/B plans its pairs,
:mod:`conventions.paradigms._pairs`), so that a preference for the second presentation cancels
out of each pair's score and can be estimated on its own.

Record ``ccr_rating``: ``{test, trial, stimulus_a, stimulus_b, score: -3 ... 3 (whole), rt_ms,
plays}``: ``stimulus_a`` is the first rendering, ``stimulus_b`` the second, and ``score`` rates
the second compared to the first.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..settings import setting
from . import _pairs, _records

NAME = "ccr"
RECORD = "ccr_rating"
STEP = "trial"  # its trials' step in a session (study_app.protocol.session): one video of the pair, then the answer
#: ITU-T P.800 Annex E's categories, scores -3 .. 3
LABELS = ("Much worse", "Worse", "Slightly worse", "About the same", "Slightly better", "Better", "Much better")
SCORES = tuple(range(-3, 4))
SHOWN = ("question", "labels", "max_plays")  # the parameters a bundle carries (no condition)
STIMULI = ("stimulus_a", "stimulus_b")  # the first and the second rendering (filled by the app / server)
RESPONSE = ("score", "rt_ms")  # what the participant's answer sets


@dataclass(frozen=True)
class Params:
    question: str = setting("Compared to the first face, how natural is the movement of the second?", max_len=300)
    labels: tuple[str, ...] = setting(LABELS, min_len=7, max_len=7)  # scores -3 .. 3, lowest first
    max_plays: int = setting(2, ge=1, le=10, unit="plays of the pair, the first included")
    conditions: tuple[str, ...] = setting((), unique=True)  # empty: every condition and captured motion
    include_captured: bool = setting(True)  # captured motion is one of the conditions compared


def params_problems(p: Params) -> list[str]:
    out = [f"labels: label {i} is empty" for i, x in enumerate(p.labels, 1) if not x.strip()]
    if p.conditions and len(p.conditions) + p.include_captured < 2:
        out.append("a comparison category rating needs at least two conditions (with captured motion)")
    return out


def trials(conditions: list[str], items: list[str], participant: int, seed: int) -> list[_pairs.Trial]:
    """The trials of participant number ``participant`` (0, 1, ...): every pair of ``conditions``
    on every item, both orders over participants (module docstring); ``a`` is shown first."""
    return _pairs.balanced(conditions, items, participant, seed, NAME)


def record_problems(data, params: Params | None = None) -> list[str]:
    out: list[str] = []
    _records.unknown(data, {"test", "trial", "stimulus_a", "stimulus_b", "score", "rt_ms", "plays"}, out)
    _records.test(data, out)
    _records.trial(data, out)
    _records.pair(data, out)
    _records.number(data, "score", SCORES[0], SCORES[-1], out, whole=True)
    if params is not None:
        _records.max_plays(data, params.max_plays, out)
    _records.rt_ms(data, out)
    _records.plays(data, out)
    return out
