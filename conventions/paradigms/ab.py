"""Paired comparison (A/B, two-alternative forced choice): two renderings of the same speech by
different conditions (captured motion may be one), side by side or one after the other; the
participant answers the study's question ("Which face moves more naturally?"), optionally with
"no preference".

Plan (:func:`trials`): every pair of the test's conditions on every item; each condition shown
equally often on the left (first) and on the right (second): a participant's orientation of each
(item, pair) alternates with the participant's index, so any two consecutive participants see
every trial both ways; the trial order is shuffled per participant from the study's seed.

Record ``ab_choice``: ``{test, trial, stimulus_a, stimulus_b, choice: "a" | "b" | "none", rt_ms,
plays}``: ``a`` is the left (side by side) or first (sequential) rendering.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..settings import setting
from . import _pairs, _records
from ._pairs import Trial

NAME = "ab"
RECORD = "ab_choice"
STEP = "trial"  # its trials' step in a session (study_app.protocol.session): one clip, then the answer
CHOICES = ("a", "b", "none")
SHOWN = ("question", "layout", "no_preference", "max_plays")  # the parameters a bundle carries (no condition)
STIMULI = ("stimulus_a", "stimulus_b")  # the record's fields naming what was shown (filled by the app / server)
RESPONSE = ("choice", "rt_ms")  # what the participant's answer sets


@dataclass(frozen=True)
class Params:
    question: str = setting("Which face moves more naturally?", max_len=300)
    layout: str = setting("side_by_side", choices=("side_by_side", "sequential"))
    no_preference: bool = setting(False)  # offer "no preference"
    max_plays: int = setting(2, ge=1, le=10, unit="plays of each rendering, the first included")
    conditions: tuple[str, ...] = setting((), unique=True)  # empty: every condition and captured motion
    include_captured: bool = setting(True)  # captured motion is one of the conditions compared


def params_problems(p: Params) -> list[str]:
    if p.conditions and len(p.conditions) + p.include_captured < 2:
        return ["a paired comparison needs at least two conditions (with captured motion)"]
    return []


def trials(conditions: list[str], items: list[str], participant: int, seed: int) -> list[Trial]:
    """The trials of participant number ``participant`` (0, 1, ...): every pair of ``conditions``
    on every item (module docstring), in an order drawn from ``seed`` and the participant number."""
    return _pairs.balanced(conditions, items, participant, seed, NAME)


def record_problems(data, params: Params | None = None) -> list[str]:
    """``params``: the test's (a "none" choice only where it offers no preference); None: any."""
    out: list[str] = []
    _records.unknown(data, {"test", "trial", "stimulus_a", "stimulus_b", "choice", "rt_ms", "plays"}, out)
    _records.test(data, out)
    _records.trial(data, out)
    _records.pair(data, out)
    if data.get("choice") not in CHOICES:
        out.append(f"choice = {data.get('choice')!r}: must be one of {', '.join(map(repr, CHOICES))}")
    elif data.get("choice") == "none" and params is not None and not params.no_preference:
        out.append("choice = 'none': the test does not offer no preference")
    if params is not None:
        _records.max_plays(data, params.max_plays, out)
    _records.rt_ms(data, out)
    _records.plays(data, out)
    return out
