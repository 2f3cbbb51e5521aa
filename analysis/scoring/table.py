"""Tidy tables: one row per participant x clip x phase (scored with :mod:`analysis.scoring.viewings`), the
participant-level aggregates the statistics use, the lag sweep and the attention checks.

Aggregation rule: a participant's detection rate in a phase is eq. 7 over all their scored clips
of that phase, ``sum |P ∩ U| / sum |P|`` (time-weighted, so a clip with more predicted time
counts more), and likewise ambiguity; d' is computed from the pooled segment counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analysis.scoring.intervals import intersect, intersect_normal
from analysis.scoring.load import Sessions
from analysis.scoring.sdt import Segments, dprimes
from analysis.scoring.viewings import (
    EventWindows,
    RateSets,
    RepeatedMarks,
    first_viewing_marks,
    lagged,
    marked_within,
    repeated_viewing_marks,
)

#: Default reaction lag (s) by which marks are moved earlier. Simple visual reaction times are
#: about 0.2-0.3 s; judging "unnatural" takes longer, so 0.5 s; the report sweeps it and shows the
#: measured onset latencies of hits, from which an analyst can set it (``--lag``).
DEFAULT_LAG_S = 0.5
PHASES = ("first", "repeated")


def _records_by_participant(sessions: Sessions) -> dict[str, dict[str | None, list[dict]]]:
    """participant -> clip -> records (a participant's resumed logs are scored together)."""
    out: dict[str, dict[str | None, list[dict]]] = {}
    for log in sessions.logs:
        by_clip = out.setdefault(log.participant, {})
        for r in log.records:
            by_clip.setdefault(r.get("clip"), []).append(r)
    return dict(sorted(out.items()))


def _phases(by_clip: dict) -> tuple[str, ...]:
    """The phases the participant's sessions had (``session_start``'s ``phases``; both if unstated)."""
    listed = {p for r in by_clip.get(None, []) if r["event"] == "session_start"
              for p in r["data"].get("phases", PHASES)}
    return tuple(p for p in PHASES if p in listed) or PHASES


def _first_viewing_state(recs: list[dict]) -> str:
    """"ended", "interrupted" (started, cut short, or recorded as interrupted) or "not started"."""
    seen = {(r["event"], r.get("phase")) for r in recs}
    if any(event == "clip_interrupted" for event, _ in seen):
        return "interrupted"
    if ("clip_end", "first") in seen:
        return "ended"
    return "interrupted" if ("clip_start", "first") in seen else "not started"


def _marks(recs: list[dict], sid: str, phase: str):
    """(marks, reason): the scored marks of one clip and phase, or None and why not."""
    if phase == "first":
        state = _first_viewing_state(recs)
        if state != "ended":
            return None, "interrupted" if state == "interrupted" else "not completed"
        return first_viewing_marks(recs, sid), ""
    marks = repeated_viewing_marks(recs, sid)
    return marks, "" if marks is not None else "not completed"


def _viewings(sessions: Sessions, skip=()):
    """(participant, stimulus id, key entry, phase, marks or None, why not) for every non-practice
    clip each participant saw, in the phases of their sessions."""
    for participant, by_clip in _records_by_participant(sessions).items():
        if participant in skip:
            continue
        phases = _phases(by_clip)
        for sid, e in sessions.key.entries.items():
            recs = by_clip.get(sid)
            if e.practice or not recs:
                continue
            for phase in phases:
                invalid = (participant, sid, phase) in sessions.invalid  # the reason, with file and line, is there
                marks, reason = (None, "invalid marks") if invalid else _marks(recs, sid, phase)
                yield participant, sid, e, phase, marks, reason


def _excluded_zones(e, exclude_transitions: bool, exclude_catch: bool, tolerance_s: float) -> list[tuple]:
    """The crossfades, and each catch interval with ``tolerance_s`` after it: responses to an
    attention check (held on past it) belong to neither the predicted nor the captured time."""
    zones = [(i.start_s, i.end_s) for i in e.transitions] if exclude_transitions else []
    if exclude_catch:
        zones += [(i.start_s, min(e.duration_s, i.end_s + tolerance_s)) for i in e.catch]
    return zones


#: The score table's columns and their dtypes, written out so that a table is the same under pandas
#: 2 and 3 (pandas 3 would make text columns its ``str`` dtype, pandas 2 ``object``; counts of an
#: unscored row are missing, so they are float64 here as in the data of a study with one).
TEXT, FLOAT, INT, LIST = "object", "float64", "int64", "object"
SCORE_DTYPES = {"participant": TEXT, "stimulus": TEXT, "item": TEXT, "clip": TEXT, "version": INT, "phase": TEXT,
                "detection": FLOAT, "ambiguity": FLOAT, "predicted_s": FLOAT, "captured_s": FLOAT,
                "marked_s": FLOAT, "predicted_marked_s": FLOAT, "captured_marked_s": FLOAT, "hits": FLOAT,
                "signals": FLOAT, "false_alarms": FLOAT, "noises": FLOAT, "dprime": FLOAT, "criterion": FLOAT,
                "event_hits": FLOAT, "event_predicted": FLOAT, "event_false_alarms": FLOAT, "exposure_min": FLOAT,
                "false_alarms_per_min": FLOAT, "latency_median_s": FLOAT, "latencies_s": LIST, "excluded": TEXT}
SCORE_COLUMNS = list(SCORE_DTYPES)
#: The per-condition scores (scored viewings only, so their counts are whole numbers).
CONDITION_DTYPES = {"participant": TEXT, "stimulus": TEXT, "item": TEXT, "clip": TEXT, "version": INT,
                    "phase": TEXT, "condition": TEXT, "detection": FLOAT, "predicted_s": FLOAT,
                    "predicted_marked_s": FLOAT, "hits": INT, "signals": INT, "event_hits": INT,
                    "event_predicted": INT}
CONDITION_COLUMNS = list(CONDITION_DTYPES)
#: Per participant x phase (:func:`participant_table`), and per condition too
#: (:func:`condition_participant_table`).
PARTICIPANT_DTYPES = {"participant": TEXT, "phase": TEXT, "n_clips": INT, "detection": FLOAT, "ambiguity": FLOAT,
                      "difference": FLOAT, "dprime": FLOAT, "criterion": FLOAT, "event_hit_rate": FLOAT,
                      "false_alarms_per_min": FLOAT, "latency_median_s": FLOAT}
CONDITION_PARTICIPANT_DTYPES = {"participant": TEXT, "phase": TEXT, "condition": TEXT, "n_clips": INT,
                                "detection": FLOAT, "event_hit_rate": FLOAT, "hits": INT, "signals": INT,
                                "ambiguity": FLOAT, "difference": FLOAT, "dprime": FLOAT, "criterion": FLOAT}


def typed(df, dtypes: dict):
    """``df`` with exactly the columns of ``dtypes``, in its order and of its dtypes."""
    return df[list(dtypes)].astype(dtypes)


@dataclass(frozen=True)
class _Prepared:
    """What scoring needs of one clip version (for one set of predicted intervals: all of them, or
    one condition's), prepared once and used for every participant's marks."""

    sets: RateSets
    segments: Segments
    windows: EventWindows

    @classmethod
    def of(cls, predicted, *, exclude, catch, transitions, duration, tolerance_s, segment_s) -> _Prepared:
        return cls(RateSets.of(predicted, duration, exclude), Segments.of(predicted, duration, exclude, segment_s),
                   EventWindows.of(predicted, duration, tolerance=tolerance_s, catch=catch, exclude=transitions))


def _prepare(e, conditions, *, exclude_transitions, exclude_catch, tolerance_s, segment_s) -> dict:
    """None (all predicted intervals) and each condition the version has -> :class:`_Prepared`.
    A condition's P is its own intervals; the other conditions' are left out of P and of C (and
    count as no false alarm in the event view)."""
    zones = _excluded_zones(e, exclude_transitions, exclude_catch, tolerance_s)
    catch = [(i.start_s, i.end_s) for i in e.catch]
    transitions = [(i.start_s, i.end_s) for i in e.transitions]
    kw = {"duration": e.duration_s, "tolerance_s": tolerance_s, "segment_s": segment_s, "transitions": transitions}
    out = {None: _Prepared.of([(i.start_s, i.end_s) for i in e.predicted], exclude=zones, catch=catch, **kw)}
    for cond in conditions:
        mine = [(i.start_s, i.end_s) for i in e.predicted if i.condition == cond]
        if mine:
            others = [(i.start_s, i.end_s) for i in e.predicted if i.condition != cond]
            out[cond] = _Prepared.of(mine, exclude=zones + others, catch=catch + others, **kw)
    return out


def score_tables(sessions: Sessions, *, lag: float = DEFAULT_LAG_S, exclude_transitions: bool = True,
                 exclude_catch: bool = True, segment_s: float = 1.0, tolerance_s: float = 1.5,
                 lag_repeated: float | None = None, by_condition: bool = True):
    """(:func:`score_table`, :func:`condition_scores`) in one pass over the viewings (the second
    None without ``by_condition``)."""
    import numpy as np
    import pandas as pd

    rows, cond_rows = [], []
    conditions = sessions.key.conditions if by_condition else ()
    prepared: dict[str, dict] = {}
    for participant, sid, e, phase, raw, reason in _viewings(sessions):
        row = (participant, sid, e.item, e.clip, e.version, phase)
        if raw is None:
            rows.append(row + (reason,) + _UNSCORED)
            continue
        if sid not in prepared:
            prepared[sid] = _prepare(e, conditions, exclude_transitions=exclude_transitions,
                                     exclude_catch=exclude_catch, tolerance_s=tolerance_s, segment_s=segment_s)
        marks, shift = lagged(raw, phase, lag, lag_repeated)
        u = marked_within(marks, e.duration_s, shift)
        for cond, g in prepared[sid].items():
            r, k, ev = g.sets.rates(u), g.segments.counts(u), g.windows.events(raw)
            if cond is None:
                rows.append(row + ("", r.detection, r.ambiguity, r.predicted_s, r.captured_s, r.marked_s,
                                   r.predicted_marked_s, r.captured_marked_s, k.hits, k.signals, k.false_alarms,
                                   k.noises, ev.hits, ev.predicted, ev.false_alarms, ev.exposure_min,
                                   ev.false_alarms_per_min, _median(ev.latencies), list(ev.latencies)))
            else:
                cond_rows.append(row + (cond, r.detection, r.predicted_s, r.predicted_marked_s, k.hits, k.signals,
                                        ev.hits, ev.predicted))
    scores = pd.DataFrame(rows, columns=_ROW_COLUMNS)
    scored = scores["excluded"] == ""
    d, c = dprimes(*(scores.loc[scored, k].to_numpy(float) for k in ("hits", "signals", "false_alarms", "noises")))
    scores["dprime"], scores["criterion"] = np.nan, np.nan
    scores.loc[scored, "dprime"], scores.loc[scored, "criterion"] = d, c
    cond = typed(pd.DataFrame(cond_rows, columns=CONDITION_COLUMNS), CONDITION_DTYPES) if by_condition else None
    return typed(scores, SCORE_DTYPES), cond


_ROW_COLUMNS = ["participant", "stimulus", "item", "clip", "version", "phase", "excluded", "detection", "ambiguity",
                "predicted_s", "captured_s", "marked_s", "predicted_marked_s", "captured_marked_s", "hits", "signals",
                "false_alarms", "noises", "event_hits", "event_predicted", "event_false_alarms", "exposure_min",
                "false_alarms_per_min", "latency_median_s", "latencies_s"]
_UNSCORED = (math.nan,) * (len(_ROW_COLUMNS) - 7)  # as pandas fills a missing value


def score_table(sessions: Sessions, *, lag: float = DEFAULT_LAG_S, exclude_transitions: bool = True,
                exclude_catch: bool = True, segment_s: float = 1.0, tolerance_s: float = 1.5,
                lag_repeated: float | None = None):
    """A pandas DataFrame, one row per participant x clip x phase: participant, stimulus, item, clip,
    version, phase, detection, ambiguity (eqs. 7-8), predicted_s, captured_s, marked_s,
    predicted_marked_s (|P ∩ U|), captured_marked_s (|C ∩ U|), the segment counts (hits, signals,
    false_alarms, noises), dprime, criterion, the event view (event_hits, event_predicted,
    event_false_alarms, exposure_min, false_alarms_per_min, latency_median_s; marks within
    ``tolerance_s`` after an interval count), excluded (the reason a row is not scored, or "").
    With ``exclude_catch``, a catch interval and the ``tolerance_s`` after it are left out of both
    P and C (:func:`_excluded_zones`). Reaction lags: ``lag`` moves every first-viewing mark
    earlier; ``lag_repeated`` (default ``lag``) moves only the repeated viewing's edges set while
    the clip played (:func:`analysis.scoring.viewings.lagged`)."""
    return score_tables(sessions, lag=lag, exclude_transitions=exclude_transitions, exclude_catch=exclude_catch,
                        segment_s=segment_s, tolerance_s=tolerance_s, lag_repeated=lag_repeated,
                        by_condition=False)[0]


def _median(x) -> float:
    import numpy as np

    return float(np.median(x)) if len(x) else math.nan


def participant_table(scores, exclude_participants=()):
    """Per participant x phase (scored rows only): n_clips, detection and ambiguity pooled over
    clips (see the module docstring), difference = detection - ambiguity, d' and c from pooled
    segment counts, event hit rate, false alarms per minute, median hit latency (s)."""
    import pandas as pd

    t = scores[(scores["excluded"] == "") & ~scores["participant"].isin(list(exclude_participants))]
    g = t.groupby(["participant", "phase"], sort=True)
    s = g[["predicted_marked_s", "predicted_s", "captured_marked_s", "captured_s", "hits", "signals",
           "false_alarms", "noises", "event_hits", "event_predicted", "event_false_alarms", "exposure_min"]].sum()
    out = pd.DataFrame({"n_clips": g.size()})
    out["detection"] = s["predicted_marked_s"] / s["predicted_s"].where(s["predicted_s"] > 0)
    out["ambiguity"] = s["captured_marked_s"] / s["captured_s"].where(s["captured_s"] > 0)
    out["difference"] = out["detection"] - out["ambiguity"]
    out["dprime"], out["criterion"] = dprimes(*(s[k].to_numpy(float) for k in ("hits", "signals", "false_alarms",
                                                                                 "noises")))
    out["event_hit_rate"] = s["event_hits"] / s["event_predicted"].where(s["event_predicted"] > 0)
    out["false_alarms_per_min"] = s["event_false_alarms"] / s["exposure_min"].where(s["exposure_min"] > 0)
    out["latency_median_s"] = g["latencies_s"].agg(lambda col: _median([x for row in col for x in row]))
    out = out.reset_index()
    out["phase"] = pd.Categorical(out["phase"], PHASES)
    out = out.sort_values(["participant", "phase"]).reset_index(drop=True)
    return typed(out.assign(phase=out["phase"].astype(object)), PARTICIPANT_DTYPES)


def condition_scores(sessions: Sessions, *, lag: float = DEFAULT_LAG_S, exclude_transitions: bool = True,
                     exclude_catch: bool = True, segment_s: float = 1.0, tolerance_s: float = 1.5,
                     lag_repeated: float | None = None):
    """One row per participant x clip x phase x condition (scored viewings only; the key's
    conditions, :class:`stimuli.bundle.key.Key`): participant, stimulus, item, clip, version, phase,
    condition, detection (eq. 7 with P = that condition's intervals), predicted_s,
    predicted_marked_s, hits and signals (segments of P), event_hits and event_predicted. The
    other conditions' intervals are left out of P and of C, so the captured time C, and eq. 8's
    ambiguity, are those of :func:`score_table` (both come from :func:`score_tables`' one pass)."""
    return score_tables(sessions, lag=lag, exclude_transitions=exclude_transitions, exclude_catch=exclude_catch,
                        segment_s=segment_s, tolerance_s=tolerance_s, lag_repeated=lag_repeated)[1]


def single_condition_scores(scores, condition: str):
    """:func:`condition_scores` of a study with one condition, from :func:`score_table`'s rows
    (the same numbers, without scoring every viewing again)."""
    cols = ["participant", "stimulus", "item", "clip", "version", "phase", "detection", "predicted_s",
            "predicted_marked_s", "hits", "signals", "event_hits", "event_predicted"]
    t = scores[(scores["excluded"] == "") & (scores["predicted_s"] > 0)][cols].copy()
    t.insert(6, "condition", condition)
    return typed(t.reset_index(drop=True), CONDITION_DTYPES)


def condition_participant_table(cond_scores, scores, exclude_participants=(), conditions=None):
    """Per participant x phase x condition: detection pooled over clips (``sum |P_c ∩ U| / sum
    |P_c|``), the participant's ambiguity (eq. 8 pooled, from ``scores``, :func:`score_table`),
    difference, d' and c from the condition's pooled segment hits and the participant's pooled
    noise segments, and the event hit rate; rows in the order of ``conditions`` (the key's)."""
    import pandas as pd

    skip = list(exclude_participants)
    t = cond_scores[~cond_scores["participant"].isin(skip)]
    g = t.groupby(["participant", "phase", "condition"], sort=True)
    s = g[["predicted_marked_s", "predicted_s", "hits", "signals", "event_hits", "event_predicted"]].sum()
    out = pd.DataFrame({"n_clips": g.size()})
    out["detection"] = s["predicted_marked_s"] / s["predicted_s"].where(s["predicted_s"] > 0)
    out["event_hit_rate"] = s["event_hits"] / s["event_predicted"].where(s["event_predicted"] > 0)
    out = out.join(s[["hits", "signals"]]).reset_index()
    scored = scores[(scores["excluded"] == "") & ~scores["participant"].isin(skip)]
    base = scored.groupby(["participant", "phase"])[["captured_marked_s", "captured_s", "false_alarms",
                                                     "noises"]].sum()
    base["ambiguity"] = base["captured_marked_s"] / base["captured_s"].where(base["captured_s"] > 0)
    out = out.join(base[["ambiguity", "false_alarms", "noises"]], on=["participant", "phase"])
    out["difference"] = out["detection"] - out["ambiguity"]
    out["dprime"], out["criterion"] = dprimes(*(out[k].to_numpy(float) for k in ("hits", "signals", "false_alarms",
                                                                                   "noises")))
    order = list(conditions) if conditions is not None else sorted(out["condition"].unique())
    out["condition"] = pd.Categorical(out["condition"], order)
    out = out.drop(columns=["false_alarms", "noises"]).sort_values(["condition", "participant", "phase"])
    return typed(out.assign(condition=out["condition"].astype(object)).reset_index(drop=True),
                 CONDITION_PARTICIPANT_DTYPES)


#: The lags (s) of the report's lag-sweep figure, and those of its table of the main results.
SWEEP_LAGS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5)
TABLE_LAGS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def lag_rows(sessions: Sessions, lags=SWEEP_LAGS, *, condition_lags=(), exclude_transitions: bool = True,
             exclude_catch: bool = True, exclude_participants=(), tolerance_s: float = 1.5):
    """Per lag x participant x phase x condition: |P ∩ U|, |P|, |C ∩ U|, |C| (s) summed over the
    participant's scored clips (columns lag_s, participant, phase, condition, pm, p, cm, c), with the
    reaction lag (s) applied as :func:`analysis.scoring.viewings.lagged` does in both viewings; condition
    "" is every predicted interval, and at the lags in ``condition_lags`` each of the key's
    conditions gets its own rows too (P = its intervals; C is the same captured time)."""
    import pandas as pd

    conditions = sessions.key.conditions if len(sessions.key.conditions) > 1 else ()
    sums: dict[tuple, list[float]] = {}  # (lag, participant, phase, condition) -> [pm, p, cm, c]
    prepared = {}
    all_lags = sorted(set(lags) | set(condition_lags))

    def add(key, pm, p, cm, c):
        acc = sums.get(key)
        if acc is None:
            sums[key] = [pm, p, cm, c]
        else:
            acc[0] += pm
            acc[1] += p
            acc[2] += cm
            acc[3] += c

    lag_arr = np.asarray(all_lags, float)
    with_cond = np.isin(lag_arr, list(condition_lags))
    for participant, sid, e, phase, raw, _ in _viewings(sessions, skip=set(exclude_participants)):
        if raw is None:
            continue
        if sid not in prepared:
            zones = _excluded_zones(e, exclude_transitions, exclude_catch, tolerance_s)
            sets = RateSets.of([(i.start_s, i.end_s) for i in e.predicted], e.duration_s, zones)
            named = [("", sets.p), (None, sets.c)]
            for cond in conditions:
                mine = intersect([(i.start_s, i.end_s) for i in e.predicted if i.condition == cond], sets.p)
                if mine:
                    named.append((cond, mine))
            prepared[sid] = (_LagSets.of(named), sets)
        lagsets, sets = prepared[sid]
        marked = lagsets.marked(raw, phase, lag_arr)
        if marked is None:  # edges moved past each other: the exact path, lag by lag
            marked = np.array([lagsets.exact(marked_within(*_swap(lagged(raw, phase, lag), e.duration_s)))
                               for lag in all_lags])
        for k, lag in enumerate(all_lags):
            pm, cm = marked[k, 0], marked[k, 1]
            add((lag, participant, phase, ""), pm, sets.lp, cm, sets.lc)
            if with_cond[k]:
                for j, (cond, length) in enumerate(lagsets.conditions, start=2):
                    add((lag, participant, phase, cond), marked[k, j], length, cm, sets.lc)
    return pd.DataFrame([(*k, *v) for k, v in sums.items()],
                        columns=["lag_s", "participant", "phase", "condition", "pm", "p", "cm", "c"])


def _swap(marks_shift, duration):
    """(marks, duration, shift) from :func:`analysis.scoring.viewings.lagged`'s (marks, shift)."""
    marks, shift = marks_shift
    return marks, duration, shift


@dataclass(frozen=True)
class _LagSets:
    """The sets one clip version's marks are measured against at every lag at once: P (all
    predicted intervals), C, and each condition's P, as one array of pieces (start, end, set)."""

    starts: np.ndarray
    ends: np.ndarray
    owner: np.ndarray  # set index of each piece: 0 P, 1 C, 2... the conditions
    n_sets: int
    conditions: tuple  # (condition, |P_condition|) of sets 2...

    @classmethod
    def of(cls, named) -> _LagSets:
        pieces = [(a, b, k) for k, (_, ivs) in enumerate(named) for a, b in ivs]
        arr = np.array(pieces, float).reshape(-1, 3)
        return cls(arr[:, 0], arr[:, 1], arr[:, 2].astype(int), len(named),
                   tuple((name, sum(b - a for a, b in ivs)) for name, ivs in named[2:]))

    def marked(self, raw, phase: str, lags: np.ndarray):
        """(lags x sets) seconds of each set marked, the marks moved earlier by each lag as
        :func:`analysis.scoring.viewings.lagged` moves them (every edge in the first viewing, the live
        edges in the repeated one); None when moved edges would overlap (merging needed: the
        caller measures those exactly)."""
        if not len(raw):
            return np.zeros((len(lags), self.n_sets))
        ab = np.asarray(raw, float)
        if phase == "repeated" and isinstance(raw, RepeatedMarks):
            live = np.asarray(raw.live, float)
            a = np.maximum(ab[:, 0][None, :] - lags[:, None] * live[:, 0][None, :], 0.0)
            b = np.maximum(ab[:, 1][None, :] - lags[:, None] * live[:, 1][None, :], 0.0)
            if np.any(b[:, :-1] > a[:, 1:]):
                return None
        else:
            a, b = ab[:, 0][None, :] - lags[:, None], ab[:, 1][None, :] - lags[:, None]
        # overlap of every (lag, mark, piece), summed per set; marks within a lag are disjoint
        ov = np.clip(np.minimum(b[:, :, None], self.ends) - np.maximum(a[:, :, None], self.starts), 0.0, None)
        per_piece = ov.sum(axis=1)  # (lags, pieces)
        out = np.zeros((len(lags), self.n_sets))
        for k in range(self.n_sets):
            out[:, k] = per_piece[:, self.owner == k].sum(axis=1)
        return out

    def exact(self, u) -> np.ndarray:
        """Seconds of each set inside U (a normal set), by interval arithmetic."""
        out = np.zeros(self.n_sets)
        for k in range(self.n_sets):
            pieces = list(zip(self.starts[self.owner == k], self.ends[self.owner == k], strict=True))
            out[k] = sum(y - x for x, y in intersect_normal(pieces, u))
        return out


def _participant_rates(rows):
    """:func:`lag_rows` summed per lag x phase x condition x participant, as rates."""
    g = rows.groupby(["lag_s", "phase", "condition", "participant"])[["pm", "p", "cm", "c"]].sum()
    g["detection"] = g["pm"] / g["p"].where(g["p"] > 0)
    g["ambiguity"] = g["cm"] / g["c"].where(g["c"] > 0)
    g["difference"] = g["detection"] - g["ambiguity"]
    return g.reset_index()


def lag_sweep(sessions: Sessions, lags=SWEEP_LAGS, *, exclude_transitions: bool = True,
              exclude_catch: bool = True, exclude_participants=(), tolerance_s: float = 1.5, rows=None):
    """Pooled detection rate and ambiguity (mean over participants) per phase for each reaction lag
    (s; in the repeated viewing it moves only the edges set while the clip played). ``rows``:
    :func:`lag_rows` already computed (with these lags)."""
    if rows is None:
        rows = lag_rows(sessions, lags, exclude_transitions=exclude_transitions, exclude_catch=exclude_catch,
                        exclude_participants=exclude_participants, tolerance_s=tolerance_s)
    t = _participant_rates(rows[(rows["condition"] == "") & rows["lag_s"].isin(list(lags))])
    out = t.groupby(["lag_s", "phase"])[["detection", "ambiguity"]].mean().reset_index()
    out["difference"] = out["detection"] - out["ambiguity"]
    return out


def lag_table(rows, lags=TABLE_LAGS, *, margin: float, alpha: float = 0.05):
    """The main results at each reaction lag in ``lags`` (s; :func:`lag_rows` with them as
    ``condition_lags``): per lag x phase x condition ("" = all predicted intervals) the
    participants, mean detection, ambiguity and difference, the paired t test's p, the TOST's 90%
    CI and its verdict (:func:`analysis.stats.tost_verdict`) against ``margin``."""
    import pandas as pd

    from analysis.stats import paired_t, tost_paired

    t = _participant_rates(rows[rows["lag_s"].isin(list(lags))])
    out = []
    for (lag, phase, cond), g in t.groupby(["lag_s", "phase", "condition"], sort=True):
        g = g.dropna(subset=["detection", "ambiguity"])
        x, y = g["detection"].to_numpy(), g["ambiguity"].to_numpy()
        row = {"lag_s": lag, "phase": phase, "condition": cond or "all", "n": len(g),
               "detection": float(x.mean()) if len(x) else math.nan,
               "ambiguity": float(y.mean()) if len(y) else math.nan}
        row["difference"] = row["detection"] - row["ambiguity"]
        if len(g) >= 2:
            tt, tost = paired_t(x, y), tost_paired(x, y, margin, alpha)
            row |= {"t_p": tt.p, "ci90_low": tost.ci90_low, "ci90_high": tost.ci90_high, "verdict": tost.verdict,
                    "side": tost.side}
        out.append(row)
    cols = ["lag_s", "phase", "condition", "n", "detection", "ambiguity", "difference", "t_p", "ci90_low",
            "ci90_high", "verdict", "side"]
    res = pd.DataFrame(out).reindex(columns=cols)
    order = {"first": 0, "repeated": 1}
    return res.sort_values(["phase", "condition", "lag_s"], key=lambda c: c.map(order) if c.name == "phase" else c,
                           kind="stable").reset_index(drop=True)


def item_rates(scores, cond_scores, exclude_participants=(), conditions=()):
    """Per item x phase x type: the pooled rate over every kept participant's viewings of the item
    (``sum |P ∩ U| / sum |P|`` for a condition's intervals, ``sum |C ∩ U| / sum |C|`` for type
    ``captured``, eq. 8) and the viewings counted; columns item, clip, phase, type, rate,
    viewings, marked_s, scored_s. ``conditions``: the key's order of the types after ``captured``."""
    import pandas as pd

    skip = list(exclude_participants)
    t = scores[(scores["excluded"] == "") & ~scores["participant"].isin(skip)]
    c = cond_scores[~cond_scores["participant"].isin(skip)]
    parts = [t.groupby(["item", "clip", "phase"]).agg(marked_s=("captured_marked_s", "sum"),
                                                      scored_s=("captured_s", "sum"),
                                                      viewings=("stimulus", "size")).reset_index()
             .assign(type="captured")]
    parts.append(c.groupby(["item", "clip", "phase", "condition"]).agg(
        marked_s=("predicted_marked_s", "sum"), scored_s=("predicted_s", "sum"),
        viewings=("stimulus", "size")).reset_index().rename(columns={"condition": "type"}))
    out = pd.concat(parts, ignore_index=True)
    out["rate"] = out["marked_s"] / out["scored_s"].where(out["scored_s"] > 0)
    order = {name: k for k, name in enumerate(["captured", *conditions])}
    out = out.sort_values(["item", "phase", "type"], key=lambda col: col.map(order) if col.name == "type" else col,
                          kind="stable")
    return out[["item", "clip", "phase", "type", "rate", "viewings", "marked_s", "scored_s"]].reset_index(drop=True)


def catch_table(sessions: Sessions, *, tolerance_s: float = 1.5):
    """Attention checks per participant and phase: a catch interval is hit when the participant's
    marks overlap [start, end + tolerance_s) (no lag shift: the tolerance covers the reaction)."""
    import pandas as pd

    rows = []
    for participant, sid, e, phase, marks, _ in _viewings(sessions):
        for c in e.catch if marks is not None else ():
            hit = bool(intersect(marks, [(c.start_s, min(e.duration_s, c.end_s + tolerance_s))]))
            rows.append({"participant": participant, "stimulus": sid, "phase": phase, "kind": c.kind,
                         "start_s": c.start_s, "hit": hit})
    return pd.DataFrame(rows, columns=["participant", "stimulus", "phase", "kind", "start_s", "hit"])


def attentive(catches, min_hit_rate: float) -> set[str]:
    """Participants whose catch hit rate (both phases) is at least ``min_hit_rate`` (the analyst's rule)."""
    if catches.empty:
        return set()
    rate = catches.groupby("participant")["hit"].mean()
    return set(rate[rate >= min_hit_rate].index)


def marks_table(sessions: Sessions):
    """Every scored mark as recorded (no lag shift): participant, stimulus, phase, start_s, end_s."""
    import pandas as pd

    rows = [(participant, sid, phase, a, b) for participant, sid, _, phase, marks, _ in _viewings(sessions)
            for a, b in marks or ()]
    return pd.DataFrame(rows, columns=["participant", "stimulus", "phase", "start_s", "end_s"])
