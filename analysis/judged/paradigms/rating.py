"""Ratings (MOS). Responses: one row per trial with ``participant``, ``item``, ``condition`` and
``score`` (ACR 1-5, or 0-100 on the slider).

Mean opinion scores are taken over participants (each participant's mean per condition first), so
their CIs are over the people sampled, not over ratings that share a rater. The models of the scores:
a linear mixed model (``score ~ condition + (1 | participant) + (1 | item)``, REML,
:mod:`analysis.models.lmm`), which treats ACR scores as interval data, as ITU-T P.800's MOS does; and for
the ACR scale, which is ordinal, beside it the cumulative link mixed model of the same design
(:mod:`analysis.models.clmm`, as R's ``ordinal::clmm``), which assumes only the categories' order: its
coefficients are log odds of a higher rating.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from analysis.judged.paradigms import _plugin
from conventions.paradigms import rating as _spec

COLUMNS = ("participant", "item", "condition", "score")


def check(ratings) -> None:
    missing = [c for c in COLUMNS if c not in ratings.columns]
    if missing:
        raise ValueError(f"ratings need the columns {', '.join(COLUMNS)}; missing {', '.join(missing)}")
    s = ratings["score"].to_numpy(float)
    if not np.isfinite(s).all():
        raise ValueError("a score is missing or not a finite number")


def participant_means(ratings):
    """One row per participant x condition: the participant's mean score."""
    check(ratings)
    return ratings.groupby(["participant", "condition"], observed=True, as_index=False)["score"].mean()


def mos(ratings, conditions: list[str], *, conf: float = 0.95):
    """Per condition: ``participants``, ``ratings``, ``mos`` (the mean of participants' means),
    ``sd`` (of those means) and the t-based CI."""
    import pandas as pd
    from scipy.stats import t as t_dist

    means = participant_means(ratings)
    rows = []
    for c in conditions:
        m = means.loc[means["condition"] == c, "score"].to_numpy(float)
        n = len(m)
        sd = float(np.std(m, ddof=1)) if n > 1 else np.nan
        half = float(t_dist.ppf(0.5 + conf / 2, n - 1) * sd / np.sqrt(n)) if n > 1 else np.nan
        mean = float(m.mean()) if n else np.nan
        rows.append({"condition": c, "participants": n, "ratings": int((ratings["condition"] == c).sum()),
                     "mos": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half})
    return pd.DataFrame(rows)


def contrasts(ratings, conditions: list[str], *, seed: int = 0, n_boot: int = 2000):
    """Every pair of conditions over the participants who rated both: the paired t test (mean
    difference, its CI, d_z) and the Wilcoxon signed-rank test, each Holm-adjusted over the pairs."""
    import pandas as pd

    from analysis.stats import holm, paired_t, wilcoxon

    wide = participant_means(ratings).pivot(index="participant", columns="condition", values="score")
    rows = []
    for x, y in itertools.combinations(conditions, 2):
        if x not in wide or y not in wide:
            continue
        both = wide[[x, y]].dropna()
        row = {"condition_x": x, "condition_y": y, "n": len(both)}
        if len(both) >= 2:
            t = paired_t(both[x], both[y])
            w = wilcoxon(both[x], both[y], seed=seed, n_boot=n_boot)
            row.update(mean_diff=t.mean_diff, ci_low=t.ci_low, ci_high=t.ci_high, t=t.t, df=t.df, t_p=t.p, dz=t.dz,
                       wilcoxon_p=w.p)
        rows.append(row)
    out = pd.DataFrame(rows)
    for col in ("t_p", "wilcoxon_p"):
        if col in out:
            out[f"{col}_holm"] = holm(out[col])
    return out


def rating_lmm(ratings, conditions: list[str]):
    """The linear mixed model of the module docstring: (fit, coefficient names); the first condition
    is the reference."""
    from analysis.models.lmm import fit_reml

    check(ratings)
    others = conditions[1:]
    X = np.column_stack([np.ones(len(ratings))] + [(ratings["condition"] == c).to_numpy(float) for c in others])
    terms = {"participant": (ratings["participant"].astype("category").cat.codes.to_numpy(), None),
             "item": (ratings["item"].astype("category").cat.codes.to_numpy(), None)}
    names = [f"intercept ({conditions[0]})", *(f"{c} - {conditions[0]}" for c in others)]
    return fit_reml(ratings["score"].to_numpy(float), X, names, terms), names


def rating_clmm(ratings, conditions: list[str]):
    """The cumulative link mixed model of whole-number ratings (module docstring): its fit
    (:class:`analysis.models.clmm.ClmmFit`); the first condition is the reference. Only the categories
    used enter (a 1-5 scale of which 1 was never given is modelled as 2-5)."""
    from analysis.models.clmm import fit_clmm

    check(ratings)
    score = ratings["score"].to_numpy(float)
    if not np.all(score == np.round(score)):
        raise ValueError("the cumulative link model needs whole-number ratings (an ACR scale)")
    levels = np.unique(score)
    y = np.searchsorted(levels, score)
    others = conditions[1:]
    X = np.column_stack([(ratings["condition"] == c).to_numpy(float) for c in others])
    terms = {"participant": (ratings["participant"].astype("category").cat.codes.to_numpy(), None),
             "item": (ratings["item"].astype("category").cat.codes.to_numpy(), None)}
    return fit_clmm(y, X, [f"{c} - {conditions[0]}" for c in others], terms)


# The plugin (analysis.judged.analyse runs it; conventions.paradigms.rating declares the test and its record).

NAME, RECORD = _spec.NAME, _spec.RECORD
TITLE = "Mean opinion scores (ratings)"
#: the figure's caption (analysis.report.figures.judged draws the figure)
CAPTION = "mean opinion score per condition with t 95% CIs over participants (drawn to the scale's ends)"
PLAN = ("mean opinion score per condition over participants' means (t 95% CI); every pair of conditions by "
        "paired t and Wilcoxon tests, Holm over the pairs; score ~ condition + (1 | participant) + (1 | item), "
        "REML (scores treated as interval data)")
#: the responses table (tables/rating-<k>.csv)
RESPONSE_COLUMNS = ["participant", "trial", "item", "condition", "score", "rt_ms", "plays"]


def plan_section(params: dict, systems: list[str]) -> dict:
    """Its section of the analysis plan: the analysis in words and the models it fits (the CLMM
    on the ACR scale)."""
    acr = params.get("scale", "acr5") == "acr5" and len(systems) >= 2
    return {"analysis": PLAN, "models": ["linear mixed model of the scores"]
            + (["cumulative link mixed model of the ratings"] if acr else [])}


def rows(participant: str, d: dict, key) -> list[dict]:
    """A trial record's row of the responses table (its stimulus joined to the key's condition)."""
    s = key.renderings[d["stimulus"]]
    return [{"participant": participant, "trial": d["trial"], "item": s.item, "condition": s.condition,
             "score": d["score"], "rt_ms": d["rt_ms"], "plays": d["plays"]}]


def analyse(res, seed: int, n_boot: int) -> None:
    """MOS per condition, the paired contrasts, the LMM of the scores and, on the ACR scale, the
    CLMM, into ``res.tables`` and ``res.values``."""
    df, conds = res.responses, res.conditions
    res.tables["mos"] = mos(df, conds)
    if _plugin.participants(df) >= 2 and len(conds) >= 2:
        res.tables["contrasts"] = contrasts(df, conds, seed=seed, n_boot=n_boot)
    else:
        res.notes.append("paired contrasts need two participants and two conditions")
    if df["score"].nunique() < 2:
        res.notes.append("linear mixed model of the scores not fitted: every score is the same")
        return
    fit = _plugin.fit(res, "linear mixed model of the scores", lambda: rating_lmm(df, conds)[0])
    acr = getattr(res.params, "scale", "acr5") == "acr5"
    if fit is not None:
        res.tables["rating_lmm"] = _plugin.coefficients(fit.names, fit.beta,
                                                        [math.sqrt(v) for v in fit.cov_beta.diagonal()])
        res.values["rating_lmm"] = {"converged": fit.converged, "n": fit.n_obs,
                                    "justification": "scores treated as interval data (ITU-T P.800's MOS)" + (
                                        "; the ordinal model (CLMM) is beside it" if acr else
                                        "; the 0-100 slider is near-continuous")}
    if acr and len(conds) >= 2 and df["score"].nunique() >= 3:
        clmm = _plugin.fit(res, "cumulative link mixed model of the ratings", lambda: rating_clmm(df, conds))
        if clmm is not None:
            res.tables["rating_clmm"] = _plugin.coefficients(clmm.names, clmm.beta, clmm.se_beta)
            res.values["rating_clmm"] = {"converged": clmm.converged, "n": clmm.n_obs, "loglik": clmm.loglik,
                                         "thresholds": clmm.thresholds.tolist(), "sd": clmm.sd}


def sentences(res) -> list[str]:
    """The APA sentences of :func:`analyse`'s results."""
    from analysis import apa

    out = []
    for r in _plugin.records(res, "mos"):
        out.append(f"{r['condition']}: MOS = {apa.num(r['mos'])}, "
                   f"{apa.ci(r['ci_low'], r['ci_high'])} over {r['participants']} participant(s).")
    for r in _plugin.records(res, "contrasts"):
        if "t" in r and math.isfinite(r.get("t", math.nan)):
            out.append(f"{r['condition_x']} - {r['condition_y']}: M = {apa.num(r['mean_diff'])}, "
                       f"{apa.ci(r['ci_low'], r['ci_high'])}, t({r['df']:.0f}) = {apa.num(r['t'])}, "
                       f"{apa.p(r['t_p'])} (Holm: {apa.p(r['t_p_holm'])}).")
    for r in _plugin.records(res, "rating_clmm"):
        out.append(f"CLMM (ordinal), {r['term']}: b = {apa.num(r['estimate'])} (log odds of a higher rating), SE = "
                   f"{apa.num(r['se'])}, OR = {apa.num(math.exp(r['estimate']))}.")
    return out


def simulated(step, params, q, rng, obs, u: float, v_item: float) -> dict:
    """A simulated judge's score of a clip (:mod:`.simulate`: ACR by the cumulative logit on
    ``q + u + v``; the slider ``100 * logistic(q + u + v)`` plus noise), by clip."""
    from analysis.judged.paradigms._plugin import acr_probabilities, logistic

    eta = q(step.shown[0]) + u + v_item
    if params.scale == "acr5":
        return {step.clip: int(rng.choice(5, p=acr_probabilities(eta, obs.cuts))) + 1}
    return {step.clip: round(float(np.clip(100 * logistic(eta) + rng.normal(0, obs.noise), 0, 100)))}


def figure(res) -> _plugin.IntervalFigure | None:
    t = res.tables.get("mos")
    if t is None:
        return None
    return _plugin.IntervalFigure(
        list(t["condition"]), t["mos"], t["ci_low"], t["ci_high"], "mean opinion score, t 95% CI over participants",
        xlim=(1, 5) if res.params.scale == "acr5" else (0, 100))
