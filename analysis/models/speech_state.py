"""Detection by speech state: whether the avatar was speaking or listening (the other party's turn,
or a pause) when a predicted interval played, from the speaking time the key records for each
stimulus (``speaking``, :mod:`stimuli.design.speech`; keys written before it have none, and then this
analysis is not made).

Each scored viewing is scored again in each state on its own: eq. 7 with P = a condition's
intervals within that state's time (the other state's time left out of P and C, as the crossfades
and catch intervals are), eq. 8 likewise, and the segments of :mod:`analysis.scoring.sdt` counted within
it. The rows (participant x clip x phase x type x state: rate, k marked of n segments) give

- a table of detection per condition, state and viewing (and the ambiguity per state), pooled over
  participants (sum of marked time / sum of time) with each state's share of the predicted time;
- where both states hold predicted time, the study's GLMM with speech state as a fixed effect,
  ``cbind(k, n - k) ~ state + type * phase`` with the study GLMM's random part: the
  conditions' differences from the captured time adjusted for the state they fell in.
"""

from __future__ import annotations

import math

STATES = ("speaking", "listening")
STATE = "C(state, Treatment('speaking'))"


def _complement(spans, duration: float) -> list[tuple[float, float]]:
    from analysis.scoring.intervals import normalize, subtract

    return subtract([(0.0, duration)], normalize(list(spans)))


def state_rows(sessions, *, lag: float, lag_repeated: float | None, exclude_transitions: bool, exclude_catch: bool,
               segment_s: float, tolerance_s: float, exclude_participants=()):
    """One row per scored participant x clip x phase x type x state (module docstring): participant,
    item, stimulus, phase, type ("captured" or a condition), state, rate, time_s (|P| or |C| in the
    state), marked_s, k, n. Empty when the key records no speaking time."""
    import pandas as pd

    from analysis.models.mixed import CAPTURED
    from analysis.scoring.intervals import normalize
    from analysis.scoring.sdt import Segments
    from analysis.scoring.table import _excluded_zones, _viewings
    from analysis.scoring.viewings import RateSets, lagged, marked_within

    rows = []
    prepared: dict = {}
    for participant, sid, e, phase, raw, _ in _viewings(sessions, skip=set(exclude_participants)):
        if raw is None or getattr(e, "speaking", None) is None:
            continue
        if sid not in prepared:
            zones = _excluded_zones(e, exclude_transitions, exclude_catch, tolerance_s)
            speaking = normalize(list(e.speaking))
            other_state = {"speaking": _complement(speaking, e.duration_s), "listening": speaking}
            prep = []
            allp = [(i.start_s, i.end_s) for i in e.predicted]
            for state in STATES:
                ex = zones + other_state[state]
                prep.append((state, CAPTURED, RateSets.of(allp, e.duration_s, ex),
                             Segments.of(allp, e.duration_s, ex, segment_s)))
                for cond in sessions.key.conditions:
                    mine = [(i.start_s, i.end_s) for i in e.predicted if i.condition == cond]
                    if not mine:
                        continue
                    others = [(i.start_s, i.end_s) for i in e.predicted if i.condition != cond]
                    prep.append((state, cond, RateSets.of(mine, e.duration_s, ex + others),
                                 Segments.of(mine, e.duration_s, ex + others, segment_s)))
            prepared[sid] = prep
        marks, shift = lagged(raw, phase, lag, lag_repeated)
        u = marked_within(marks, e.duration_s, shift)
        for state, typ, sets, segs in prepared[sid]:
            r, k = sets.rates(u), segs.counts(u)
            captured = typ == CAPTURED
            rows.append({"participant": participant, "item": e.item, "stimulus": sid, "phase": phase, "type": typ,
                         "state": state, "rate": r.ambiguity if captured else r.detection,
                         "time_s": r.captured_s if captured else r.predicted_s,
                         "marked_s": r.captured_marked_s if captured else r.predicted_marked_s,
                         "k": float(k.false_alarms if captured else k.hits),
                         "n": float(k.noises if captured else k.signals)})
    cols = ["participant", "item", "stimulus", "phase", "type", "state", "rate", "time_s", "marked_s", "k", "n"]
    out = pd.DataFrame(rows, columns=cols)
    return out.astype({"participant": object, "item": object, "stimulus": object, "phase": object, "type": object,
                       "state": object, "rate": float, "time_s": float, "marked_s": float, "k": float, "n": float})


def state_table(rows):
    """Per type x state x phase: the time scored (s), its share of the type's time in the phase,
    the rate pooled over participants (marked / time), participants."""
    import pandas as pd

    if rows is None or rows.empty:
        return pd.DataFrame()
    g = rows.groupby(["type", "phase", "state"], sort=False)[["time_s", "marked_s"]].sum().reset_index()
    total = g.groupby(["type", "phase"])["time_s"].transform("sum")
    g["share"] = g["time_s"] / total.where(total > 0)
    g["rate"] = g["marked_s"] / g["time_s"].where(g["time_s"] > 0)
    g["participants"] = rows.groupby(["type", "phase", "state"], sort=False)["participant"].nunique().to_numpy()
    return g[["type", "phase", "state", "time_s", "share", "rate", "participants"]]


def both_states(rows) -> bool:
    """Whether some condition's predicted time (segments) falls in each state."""
    if rows is None or rows.empty:
        return False
    signal = rows[(rows["type"] != "captured") & (rows["n"] > 0)]
    return set(signal["state"]) >= set(STATES)


def state_glmm(rows):
    """(the GLMM with speech state, :class:`analysis.models.mixed.MixedResult`) on ``rows`` (module
    docstring), or (None, why not)."""
    import pandas as pd
    import patsy

    from analysis.models.mixed import CAPTURED, RHS, binomial_model, check_data

    if not both_states(rows):
        return None, "no condition's predicted time falls in both speech states"
    data = rows[rows["n"] > 0].reset_index(drop=True)
    order = [CAPTURED, *[c for c in dict.fromkeys(data["type"]) if c != CAPTURED]]
    data = data.assign(type=pd.Categorical(data["type"], order))
    try:
        check_data(data)
        X = patsy.dmatrix(f"{RHS} + {STATE}", data, return_type="dataframe")
        glmm, _ = binomial_model(None, None, data, X)
    except (ValueError, ArithmeticError) as exc:
        return None, str(exc)
    glmm.fixed["term"] = [t.replace(f"{STATE}[T.listening]", "listening - speaking") for t in glmm.fixed["term"]]
    glmm.formula = glmm.formula.replace("cbind(k, n - k) ~ ", "cbind(k, n - k) ~ state + ", 1)
    return glmm, None


def listening_effect(glmm) -> dict:
    """The state coefficient of :func:`state_glmm`'s fit (log odds of a segment marked, listening
    against speaking): coef, se, p, and its odds ratio."""
    if glmm is None:
        return {}
    row = glmm.fixed[glmm.fixed["term"] == "listening - speaking"]
    if row.empty:
        return {}
    x = row.iloc[0]
    return {"coef": float(x["coef"]), "se": float(x["se"]), "p": float(x["p"]), "odds_ratio": math.exp(x["coef"])}
