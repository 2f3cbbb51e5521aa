"""The tidy score table: one row per participant x clip x phase (scored with :mod:`analysis.scoring`)."""

from __future__ import annotations

from .load import Sessions
from .scoring import first_viewing_marks, rates, repeated_viewing_marks

#: Default reaction lag (s) by which marks are moved earlier. Simple visual reaction times are
#: about 0.2-0.3 s; judging "unnatural" takes longer, so 0.5 s; the report sweeps it.
DEFAULT_LAG_S = 0.5


def score_table(sessions: Sessions, *, lag: float = DEFAULT_LAG_S, exclude_transitions: bool = True,
                exclude_catch: bool = True):
    """A pandas DataFrame: participant, stimulus, item, clip, version, phase, detection, ambiguity,
    predicted_s, captured_s, marked_s, excluded (the reason a row is not scored, or "")."""
    import pandas as pd

    rows = []
    by_participant: dict[str, list[dict]] = {}
    for log in sessions.logs:  # a participant's resumed logs are scored together
        by_participant.setdefault(log.participant, []).extend(log.records)
    for participant, recs in sorted(by_participant.items()):
        interrupted = {r["clip"] for r in recs if r["event"] == "clip_interrupted"} | _started_not_ended(recs)
        for sid, e in sessions.key.entries.items():
            if e.practice or not any(r.get("clip") == sid for r in recs):
                continue
            exclude = [(i.start_s, i.end_s) for i in (e.transitions if exclude_transitions else ())]
            exclude += [(i.start_s, i.end_s) for i in (e.catch if exclude_catch else ())]
            predicted = [(i.start_s, i.end_s) for i in e.predicted]
            base = {"participant": participant, "stimulus": sid, "item": e.item, "clip": e.clip, "version": e.version}
            for phase in ("first", "repeated"):
                if phase == "first":
                    ended = any(r["event"] == "clip_end" and r.get("clip") == sid for r in recs)
                    marks = first_viewing_marks(recs, sid) if ended and sid not in interrupted else None
                    reason = "interrupted" if sid in interrupted else "not completed"
                else:
                    marks, reason = repeated_viewing_marks(recs, sid), "not completed"
                if marks is None:
                    rows.append({**base, "phase": phase, "excluded": reason})
                    continue
                r = rates(marks, predicted, e.duration_s, lag=lag, exclude=exclude)
                rows.append({**base, "phase": phase, "detection": r.detection, "ambiguity": r.ambiguity,
                             "predicted_s": r.predicted_s, "captured_s": r.captured_s, "marked_s": r.marked_s,
                             "excluded": ""})
    return pd.DataFrame(rows)


def _started_not_ended(recs) -> set[str]:
    started = {r["clip"] for r in recs if r["event"] == "clip_start" and r["phase"] == "first"}
    ended = {r["clip"] for r in recs if r["event"] == "clip_end" and r["phase"] == "first"}
    return started - ended
