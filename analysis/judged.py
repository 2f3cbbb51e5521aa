"""The judged tests of a study (``ab``, ``rating``, ``real_or_generated``): their responses read
from the session logs into tidy tables, joined to the key (which condition each stimulus shows),
and each test's analyses (:mod:`analysis.paradigms`) with their APA sentences. Results apart from
their rendering (:mod:`analysis.page` draws them; :mod:`analysis.report` writes them).

Responses come from the logs :mod:`analysis.load` keeps (each replayed through the session plan,
which checked every record against its trial: the stimuli shown, the plays, the scale); a
participant's first session counts, as for the detection test. Tables (one row per trial, in
``tables/``): ``ab-<k>.csv`` (participant, item, a and b: the conditions shown left/first and
right/second, choice, rt_ms, plays), ``rating-<k>.csv`` and ``real_or_generated-<k>.csv``
(participant, item, condition, score or answer and confidence, rt_ms, plays), ``mushra-<k>.csv``
(participant, item, condition, score, rt_ms: one row per sample rated); ``<k>``: the test's place
in the session (1, 2, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from stimuli.bundle import CAPTURED

from . import apa

RECORDS = {"ab": "ab_choice", "rating": "rating", "real_or_generated": "real_or_generated",
           "mushra": "mushra_ratings"}
TITLES = {"ab": "Paired comparison (A/B)", "rating": "Mean opinion scores (ratings)",
          "real_or_generated": "Real or generated", "mushra": "MUSHRA-style ratings"}


@dataclass
class JudgedResult:
    """One judged test's responses and analyses."""

    index: int  # its place among the session's tests (0-based)
    type: str
    params: object
    conditions: list[str]  # the systems compared, captured motion first
    responses: object  # pandas DataFrame, one row per trial
    tables: dict = field(default_factory=dict)  # name -> DataFrame
    values: dict = field(default_factory=dict)  # name -> scalars (side bias, model fit)
    text: list[str] = field(default_factory=list)  # APA sentences
    notes: list[str] = field(default_factory=list)  # what could not be estimated, and why

    @property
    def title(self) -> str:
        return f"Test {self.index + 1}: {TITLES[self.type]}"

    @property
    def name(self) -> str:
        return f"{self.type}-{self.index + 1}"


def responses(sessions, index: int, kind: str):
    """The trials of test ``index`` (of type ``kind``) in the scored logs, joined to the key."""
    import pandas as pd

    key = sessions.key
    rows = []
    for log in sessions.logs:
        for r in log.records:
            d = r["data"]
            if r["event"] != RECORDS[kind] or d.get("test") != index:
                continue
            if kind == "mushra":
                for stim, score in zip(d["stimuli"], d["scores"], strict=True):
                    r_ = key.renderings[stim]
                    rows.append({"participant": log.participant, "trial": d["trial"], "item": r_.item,
                                 "condition": r_.condition, "score": score, "rt_ms": d["rt_ms"]})
                continue
            row = {"participant": log.participant, "trial": d["trial"], "rt_ms": d["rt_ms"], "plays": d["plays"]}
            if kind == "ab":
                a, b = key.renderings[d["stimulus_a"]], key.renderings[d["stimulus_b"]]
                row |= {"item": a.item, "a": a.condition, "b": b.condition, "choice": d["choice"]}
            else:
                s = key.renderings[d["stimulus"]]
                row |= {"item": s.item, "condition": s.condition}
                row |= {"score": d["score"]} if kind == "rating" else {"answer": d["answer"],
                                                                       "confidence": d.get("confidence")}
            rows.append(row)
    columns = ["participant", "trial", "item"] + (["a", "b", "choice"] if kind == "ab" else ["condition"]) + (
        ["score"] if kind in ("rating", "mushra") else ["answer", "confidence"] if kind == "real_or_generated"
        else []) + ["rt_ms"] + ([] if kind == "mushra" else ["plays"])
    return pd.DataFrame(rows, columns=columns).sort_values(["participant", "trial"], ignore_index=True)


def analyse_judged(sessions, *, seed: int = 0, n_boot: int = 2000) -> list[JudgedResult]:
    """Every judged test of the key, analysed (module docstring); [] for a key without them."""
    out = []
    for k, t in enumerate(sessions.key.tests):
        if t.spec.type not in RECORDS:
            continue
        order = [c for c in (CAPTURED, *sessions.key.conditions) if c in set(t.conditions.values())]
        res = JudgedResult(k, t.spec.type, t.params, order, responses(sessions, k, t.spec.type))
        if res.responses.empty:
            res.notes.append("no answers in these logs")
        else:
            {"ab": _ab, "rating": _rating, "real_or_generated": _real_or_generated,
             "mushra": _mushra}[res.type](res, seed, n_boot)
        out.append(res)
    return out


def _participants(df) -> int:
    return int(df["participant"].nunique())


def _ab(res: JudgedResult, seed: int, n_boot: int) -> None:
    from .paradigms import ab

    df, conds = res.responses, res.conditions
    prefs = ab.preferences(df, conds)
    res.tables["preferences"] = prefs
    side = ab.side_bias(df)
    res.values["side_bias"] = side
    for r in prefs.to_dict(orient="records"):
        if r["n"]:
            res.text.append(
                f"{r['condition_x']} was preferred to {r['condition_y']} in {r['wins_x']} of {r['n']} comparisons "
                f"({apa.num(100 * r['share_x'], 1)}%, exact {apa.ci(100 * r['ci_low'], 100 * r['ci_high'], digits=1)}"
                f"), binomial test of 50%: {apa.p(r['p'])}, Holm over the {len(prefs)} pair(s): "
                f"{apa.p(r['p_holm'])}" + (f"; {r['ties']} answered no preference" if r["ties"] else "") + ".")
    if side["n"]:
        res.text.append(f"The {'left' if res.params.layout == 'side_by_side' else 'first'} rendering was chosen in "
                        f"{apa.num(100 * side['share_a'], 1)}% of the answers "
                        f"({apa.ci(100 * side['ci_low'], 100 * side['ci_high'], digits=1)}, {apa.p(side['p'])}); "
                        "sides were counterbalanced over participants.")
    if len(conds) > 2:
        try:
            bt = ab.bradley_terry(ab.win_matrix(df, conds), conds)
            res.tables["bradley_terry"] = bt.table()
            res.values["bradley_terry"] = {"reference": bt.reference, "deviance": bt.deviance, "df": bt.df_resid,
                                           "aic": bt.aic, "n": bt.n}
        except (ValueError, ArithmeticError) as exc:
            res.notes.append(f"Bradley-Terry model not fitted: {exc}")
    fit = _fit(res, "logistic mixed model of the choice", lambda: ab.choice_glmm(df, conds))
    if fit is not None:
        res.tables["choice_glmm"] = _coefficients(fit.names, fit.beta, fit.se)
        res.values["choice_glmm"] = {"deviance": fit.deviance, "converged": fit.converged,
                                     "variances": fit.variances, "n": fit.n_obs}


def _rating(res: JudgedResult, seed: int, n_boot: int) -> None:
    from .paradigms import rating

    df, conds = res.responses, res.conditions
    mos = rating.mos(df, conds)
    res.tables["mos"] = mos
    for r in mos.to_dict(orient="records"):
        res.text.append(f"{r['condition']}: MOS = {apa.num(r['mos'])}, "
                        f"{apa.ci(r['ci_low'], r['ci_high'])} over {r['participants']} participant(s).")
    if _participants(df) >= 2 and len(conds) >= 2:
        con = rating.contrasts(df, conds, seed=seed, n_boot=n_boot)
        res.tables["contrasts"] = con
        for r in con.to_dict(orient="records"):
            if "t" in r and math.isfinite(r.get("t", math.nan)):
                res.text.append(f"{r['condition_x']} - {r['condition_y']}: M = {apa.num(r['mean_diff'])}, "
                                f"{apa.ci(r['ci_low'], r['ci_high'])}, t({r['df']:.0f}) = {apa.num(r['t'])}, "
                                f"{apa.p(r['t_p'])} (Holm: {apa.p(r['t_p_holm'])}).")
    else:
        res.notes.append("paired contrasts need two participants and two conditions")
    if df["score"].nunique() < 2:
        res.notes.append("linear mixed model of the scores not fitted: every score is the same")
        return
    fit = _fit(res, "linear mixed model of the scores", lambda: rating.rating_lmm(df, conds)[0])
    acr = getattr(res.params, "scale", "acr5") == "acr5"
    if fit is not None:
        res.tables["rating_lmm"] = _coefficients(fit.names, fit.beta, [math.sqrt(v) for v in fit.cov_beta.diagonal()])
        res.values["rating_lmm"] = {"converged": fit.converged, "n": fit.n_obs,
                                    "justification": "scores treated as interval data (ITU-T P.800's MOS)" + (
                                        "; the ordinal model (CLMM) is beside it" if acr else
                                        "; the 0-100 slider is near-continuous")}
    if acr and len(conds) >= 2 and df["score"].nunique() >= 3:
        clmm = _fit(res, "cumulative link mixed model of the ratings", lambda: rating.rating_clmm(df, conds))
        if clmm is not None:
            res.tables["rating_clmm"] = _coefficients(clmm.names, clmm.beta, clmm.se_beta)
            res.values["rating_clmm"] = {"converged": clmm.converged, "n": clmm.n_obs, "loglik": clmm.loglik,
                                         "thresholds": clmm.thresholds.tolist(), "sd": clmm.sd}
            for name, b, se in zip(clmm.names, clmm.beta, clmm.se_beta, strict=True):
                res.text.append(f"CLMM (ordinal), {name}: b = {apa.num(b)} (log odds of a higher rating), SE = "
                                f"{apa.num(se)}, OR = {apa.num(math.exp(b))}.")


def _real_or_generated(res: JudgedResult, seed: int, n_boot: int) -> None:
    from .paradigms import real_or_generated

    df = res.responses
    try:
        table = real_or_generated.sdt(df, res.conditions)
    except ValueError as exc:
        res.notes.append(str(exc))
        return
    res.tables["sdt"] = table
    for r in table.to_dict(orient="records"):
        res.text.append(f"{r['condition']}: d' = {apa.num(r['d'])}, c = {apa.num(r['c'])} (pooled, log-linear "
                        f"correction); taken for captured in {apa.num(100 * r['share_captured'], 1)}% of its clips.")


def _mushra(res: JudgedResult, seed: int, n_boot: int) -> None:
    from .paradigms import mushra

    p = res.params
    try:
        screening = mushra.screen(res.responses, CAPTURED, reference_min=p.reference_min,
                                  max_failed_share=p.max_failed_share, exclude=p.exclude_flagged)
    except ValueError as exc:
        res.notes.append(str(exc))
        screening = None
    if screening is not None:
        res.values["screening"] = {"rule": screening.rule, "flagged": screening.flagged,
                                   "excluded": screening.excluded}
        flagged = ", ".join(f"{k} ({apa.num(100 * v, 0)}% of items)" for k, v in screening.flagged.items())
        res.text.append(f"Post-screening (ITU-R BS.1534-3): {screening.rule}. Flagged: {flagged or 'none'}; left "
                        f"out: {', '.join(screening.excluded) or 'none'}.")
    table = mushra.summary(res.responses, res.conditions, screening)
    res.tables["summary"] = table
    for r in table.to_dict(orient="records"):
        res.text.append(f"{r['condition']}{' (hidden reference)' if r['condition'] == CAPTURED else ''}"
                        f"{' (anchor)' if r['condition'] == p.anchor else ''}: median {apa.num(r['median'], 1)}, "
                        f"{apa.ci(r['median_ci_low'], r['median_ci_high'], digits=1)}; mean {apa.num(r['mean'], 1)}, "
                        f"{apa.ci(r['mean_ci_low'], r['mean_ci_high'], digits=1)} over {r['participants']} "
                        "participant(s).")


def _fit(res: JudgedResult, what: str, fn):
    """A model fit, or None with the reason noted (too few participants, items or answers)."""
    if _participants(res.responses) < 2:
        res.notes.append(f"{what} not fitted: it needs at least two participants")
        return None
    try:
        return fn()
    except (ValueError, ArithmeticError, IndexError, KeyError) as exc:
        res.notes.append(f"{what} not fitted: {exc}")
        return None


def _coefficients(names, beta, se):
    import pandas as pd

    return pd.DataFrame({"term": list(names), "estimate": list(beta), "se": list(se)})


def stats_records(results: list[JudgedResult]) -> list[dict]:
    """What stats.json holds of the judged tests (``perceptual_tests``)."""
    from dataclasses import asdict

    out = []
    for r in results:
        out.append({"test": r.index + 1, "type": r.type, "params": asdict(r.params), "conditions": r.conditions,
                    "participants": _participants(r.responses) if len(r.responses) else 0,
                    "trials": len(r.responses), "notes": r.notes, "text": r.text, "values": r.values,
                    **{name: t.to_dict(orient="records") for name, t in r.tables.items()}})
    return out
