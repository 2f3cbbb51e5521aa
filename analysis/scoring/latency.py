"""The reaction lag and the latencies that justify it.

Marks come after what prompted them, so the first viewing's marks are moved earlier by a reaction
lag before they are scored (:func:`analysis.scoring.viewings.lagged`). The lag is either fixed in the plan
(``lag_rule = "fixed"``: ``lag_s``) or set by a rule applied before any scored clip is scored
(``"practice-median"``: the median first-viewing hit latency on the practice clips, which are
never scored, so the rule cannot be tuned to the results). Either way the report sets the lag
used beside the latencies measured in the same data: the practice clips' and the scored clips'
median hit latency (a hit's latency: from the predicted interval's start to the first mark onset
within it or the tolerance after it, :class:`analysis.scoring.viewings.EventWindows`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LagChoice:
    """The first viewing's lag used, by which rule, and the latencies measured (seconds)."""

    rule: str  # "fixed" or "practice-median"
    lag_s: float  # the lag used
    planned_s: float  # the settings' lag_s (the fixed lag, or the rule's fallback)
    practice_median_s: float  # median hit latency on the practice clips (NaN: none)
    practice_hits: int
    scored_median_s: float  # median hit latency on the scored clips, first viewing, before any lag (NaN: none)
    scored_hits: int
    note: str = ""

    def as_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


def practice_latencies(sessions, tolerance_s: float) -> list[float]:
    """First-viewing hit latencies (s) on the practice clips, over every participant's logs."""
    from analysis.scoring.viewings import EventWindows, first_viewing_marks

    out = []
    for log in sessions.logs:
        by_clip: dict[str, list[dict]] = {}
        for rec in log.records:
            by_clip.setdefault(rec.get("clip"), []).append(rec)
        for sid, e in sessions.key.entries.items():
            recs = by_clip.get(sid)
            if not e.practice or not recs or not any(r["event"] == "clip_end" and r.get("phase") == "first"
                                                      for r in recs):
                continue
            windows = EventWindows.of([(i.start_s, i.end_s) for i in e.predicted], e.duration_s,
                                      tolerance=tolerance_s, catch=[(i.start_s, i.end_s) for i in e.catch],
                                      exclude=[(i.start_s, i.end_s) for i in e.transitions])
            out += list(windows.events(first_viewing_marks(recs, sid)).latencies)
    return out


def _median(x) -> float:
    import numpy as np

    return float(np.median(x)) if len(x) else math.nan


def choose_lag(sessions, settings) -> LagChoice:
    """The lag of ``settings.lag_rule`` (module docstring), with the practice clips' latencies;
    the scored clips' are filled in by :func:`with_scored`. Without a practice hit the rule falls
    back to ``lag_s``, and says so."""
    lats = practice_latencies(sessions, settings.tolerance_s)
    med = _median(lats)
    lag, note = settings.lag_s, ""
    if settings.lag_rule == "practice-median":
        if math.isfinite(med):
            lag = round(med, 3)
        else:
            note = (f"no hit on a practice clip: the rule's lag cannot be measured; the planned {settings.lag_s:g} s "
                    "is used")
    return LagChoice(settings.lag_rule, float(lag), settings.lag_s, med, len(lats), math.nan, 0, note)


def with_scored(choice: LagChoice, scores) -> LagChoice:
    """``choice`` with the scored clips' first-viewing median hit latency (``scores``:
    :func:`analysis.scoring.table.score_table`; latencies are measured on the marks as recorded)."""
    from dataclasses import replace

    t = scores[(scores["excluded"] == "") & (scores["phase"] == "first")]
    lats = [x for v in t["latencies_s"] for x in (v if isinstance(v, list) else [])]
    return replace(choice, scored_median_s=_median(lats), scored_hits=len(lats))
