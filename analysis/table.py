"""The tidy score table: one row per participant x clip x phase (scored with :mod:`analysis.scoring`)."""

from __future__ import annotations

from .intervals import intersect
from .load import Sessions
from .scoring import events, first_viewing_marks, rates, repeated_viewing_marks
from .sdt import dprime, segment_counts

#: Default reaction lag (s) by which marks are moved earlier. Simple visual reaction times are
#: about 0.2-0.3 s; judging "unnatural" takes longer, so 0.5 s; the report sweeps it.
DEFAULT_LAG_S = 0.5


def _marks_by_participant(sessions: Sessions) -> dict[str, list[dict]]:
    by_participant: dict[str, list[dict]] = {}
    for log in sessions.logs:  # a participant's resumed logs are scored together
        by_participant.setdefault(log.participant, []).extend(log.records)
    return dict(sorted(by_participant.items()))


def score_table(sessions: Sessions, *, lag: float = DEFAULT_LAG_S, exclude_transitions: bool = True,
                exclude_catch: bool = True, segment_s: float = 1.0, tolerance_s: float = 1.5):
    """A pandas DataFrame: participant, stimulus, item, clip, version, phase, detection, ambiguity,
    predicted_s, captured_s, marked_s, segment counts (hits, signals, false_alarms, noises), dprime,
    criterion, the event view (event_hits, event_predicted, event_false_alarms,
    false_alarms_per_min; marks within ``tolerance_s`` after an interval count), excluded (the
    reason a row is not scored, or "")."""
    import pandas as pd

    rows = []
    for participant, recs in _marks_by_participant(sessions).items():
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
                k = segment_counts(marks, predicted, e.duration_s, lag=lag, exclude=exclude, segment_s=segment_s)
                sdt = dprime(k.hits, k.signals, k.false_alarms, k.noises)
                ev = events(marks, predicted, e.duration_s, tolerance=tolerance_s,
                            catch=[(i.start_s, i.end_s) for i in e.catch],
                            exclude=[(i.start_s, i.end_s) for i in e.transitions])
                rows.append({**base, "phase": phase, "detection": r.detection, "ambiguity": r.ambiguity,
                             "predicted_s": r.predicted_s, "captured_s": r.captured_s, "marked_s": r.marked_s,
                             "hits": k.hits, "signals": k.signals, "false_alarms": k.false_alarms,
                             "noises": k.noises, "dprime": sdt.d, "criterion": sdt.c, "event_hits": ev.hits,
                             "event_predicted": ev.predicted, "event_false_alarms": ev.false_alarms,
                             "false_alarms_per_min": ev.false_alarms_per_min, "excluded": ""})
    return pd.DataFrame(rows)


def _started_not_ended(recs) -> set[str]:
    started = {r["clip"] for r in recs if r["event"] == "clip_start" and r["phase"] == "first"}
    ended = {r["clip"] for r in recs if r["event"] == "clip_end" and r["phase"] == "first"}
    return started - ended


def lag_sweep(sessions: Sessions, lags=(0.0, 0.25, 0.5, 0.75, 1.0, 1.5), **kw):
    """Mean detection rate and ambiguity over scored rows, per phase, for each reaction lag (s)."""
    import pandas as pd

    parts = []
    for lag in lags:
        t = score_table(sessions, lag=lag, **kw)
        t = t[t["excluded"] == ""]
        g = t.groupby("phase")[["detection", "ambiguity"]].mean().reset_index()
        g.insert(0, "lag_s", lag)
        parts.append(g)
    return pd.concat(parts, ignore_index=True)


def catch_table(sessions: Sessions, *, tolerance_s: float = 1.5):
    """Attention checks per participant and phase: a catch interval is hit when the participant's
    marks overlap [start, end + tolerance_s) (no lag shift: the tolerance covers the reaction)."""
    import pandas as pd

    rows = []
    for participant, recs in _marks_by_participant(sessions).items():
        for sid, e in sessions.key.entries.items():
            if e.practice or not e.catch:
                continue
            for phase, marks in (("first", first_viewing_marks(recs, sid)),
                                 ("repeated", repeated_viewing_marks(recs, sid))):
                if marks is None or (phase == "first" and not any(
                        r["event"] == "clip_end" and r.get("clip") == sid for r in recs)):
                    continue
                for c in e.catch:
                    hit = bool(intersect(marks, [(c.start_s, min(e.duration_s, c.end_s + tolerance_s))]))
                    rows.append({"participant": participant, "stimulus": sid, "phase": phase, "kind": c.kind,
                                 "start_s": c.start_s, "hit": hit})
    t = pd.DataFrame(rows, columns=["participant", "stimulus", "phase", "kind", "start_s", "hit"])
    return t


def attentive(catches, min_hit_rate: float) -> set[str]:
    """Participants whose catch hit rate (both phases) is at least ``min_hit_rate`` (the analyst's rule)."""
    if catches.empty:
        return set()
    rate = catches.groupby("participant")["hit"].mean()
    return set(rate[rate >= min_hit_rate].index)
