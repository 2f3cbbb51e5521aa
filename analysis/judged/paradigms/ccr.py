"""Comparison category ratings (CCR, ITU-T P.800 Annex E). Responses: one row per trial with
``participant``, ``item``, ``a`` and ``b`` (the conditions shown first and second) and ``score``
(-3 .. 3: the second compared to the first).

Analysed as paired preference scores with the order balanced (every pair is shown both ways
over participants, :mod:`conventions.paradigms.ccr`):

- per pair of conditions (x before y in the study's order), each trial's preference for y over x
  is its score when y came second and minus its score when y came first; the pair's score is the
  mean of participants' mean preferences, with its t 95% CI over participants and the t test of 0
  (Holm over the pairs);
- the order effect: the mean score whatever was shown (a preference for the second presentation,
  which the balanced orders cancel out of every pair's score), with its t test of 0;
- Scheffé's paired-comparison model as a linear mixed model: ``score = order + q_second - q_first
  + u_participant + v_item + e`` (REML, :mod:`analysis.models.lmm`), each condition's ``q`` against the
  first condition (captured motion where it is compared), the categories treated as interval data
  as P.800's CMOS does.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from analysis.judged.paradigms import _plugin
from conventions.paradigms import ccr as _spec

COLUMNS = ("participant", "item", "a", "b", "score")


def check(trials) -> None:
    missing = [c for c in COLUMNS if c not in trials.columns]
    if missing:
        raise ValueError(f"CCR responses need the columns {', '.join(COLUMNS)}; missing {', '.join(missing)}")
    s = trials["score"].to_numpy(float)
    if not (np.isfinite(s).all() and np.all(np.abs(s) <= 3)):
        raise ValueError("a CCR score is missing or outside -3 .. 3")
    same = trials["a"] == trials["b"]
    if same.any():
        raise ValueError(f"{int(same.sum())} trial(s) compare a condition with itself")


def _t_over_participants(means) -> dict:
    """Mean, t 95% CI and the t test of 0 of participants' means."""
    from analysis.stats import paired_t

    m = np.asarray(means, float)
    row = {"participants": len(m), "mean": float(m.mean()) if len(m) else math.nan}
    if len(m) >= 2:
        t = paired_t(m, np.zeros_like(m))
        row.update(ci_low=t.ci_low, ci_high=t.ci_high, t=t.t, df=t.df, p=t.p, dz=t.dz)
    return row


def preference_scores(trials, conditions: list[str]):
    """Per pair of ``conditions`` (x before y): ``trials``, ``participants``, ``mean`` (y over x,
    module docstring) with its CI, ``t``, ``df``, ``p`` and ``p_holm`` (Holm over the pairs)."""
    import pandas as pd

    from analysis.stats import holm

    check(trials)
    rows = []
    for x, y in itertools.combinations(conditions, 2):
        fwd = (trials["a"] == x) & (trials["b"] == y)
        back = (trials["a"] == y) & (trials["b"] == x)
        t = trials[fwd | back]
        pref = np.where(fwd[fwd | back], t["score"], -t["score"]).astype(float)
        means = pd.Series(pref, index=t.index).groupby(t["participant"], observed=True).mean()
        rows.append({"condition_x": x, "condition_y": y, "trials": len(t),
                     "first_x": int(fwd.sum()), "first_y": int(back.sum()), **_t_over_participants(means)})
    out = pd.DataFrame(rows)
    if "p" in out:
        out["p_holm"] = holm(out["p"])
    return out


def order_effect(trials) -> dict:
    """The mean score whatever was shown (the second presentation's advantage), over participants."""
    check(trials)
    return _t_over_participants(trials.groupby("participant", observed=True)["score"].mean())


def ccr_lmm(trials, conditions: list[str]):
    """Scheffé's model of the module docstring as an LMM: the :class:`analysis.models.lmm.LMMFit` (names:
    ``order (second)`` then each other condition against the first)."""
    from analysis.models.lmm import fit_reml

    check(trials)
    ref, others = conditions[0], conditions[1:]
    shown = [(trials["b"] == c).to_numpy(float) - (trials["a"] == c).to_numpy(float) for c in others]
    X = np.column_stack([np.ones(len(trials)), *shown])
    terms = {"participant": (trials["participant"].astype("category").cat.codes.to_numpy(), None),
             "item": (trials["item"].astype("category").cat.codes.to_numpy(), None)}
    return fit_reml(trials["score"].to_numpy(float), X, ["order (second)", *(f"{c} - {ref}" for c in others)], terms)


# The plugin (analysis.judged.analyse runs it; conventions.paradigms.ccr declares the test and its record).

NAME, RECORD = _spec.NAME, _spec.RECORD
TITLE = "Comparison category rating (CCR)"
#: the figure's caption (analysis.report.figures.judged draws the figure)
CAPTION = ("each pair's mean CCR score of its second condition over its first (-3 much worse .. +3 much better), "
           "orders balanced, with t 95% CIs over participants (dashed: 0, about the same)")
PLAN = ("per pair of conditions the mean preference score (the second's CCR score over the first, orders "
        "balanced; t 95% CI over participants' means, t test of 0, Holm over the pairs); the order effect (mean "
        "score whatever was shown, t test of 0); score ~ order + q_second - q_first + (1 | participant) + "
        "(1 | item), REML (Scheffé's paired-comparison model; categories treated as interval data)")
#: the responses table (tables/ccr-<k>.csv): a and b are the conditions shown first and second
RESPONSE_COLUMNS = ["participant", "trial", "item", "a", "b", "score", "rt_ms", "plays"]


def plan_section(params: dict, systems: list[str]) -> dict:
    """Its section of the analysis plan: the analysis in words and the model it fits."""
    return {"analysis": PLAN, "models": ["linear mixed model of the CCR scores"]}


def rows(participant: str, d: dict, key) -> list[dict]:
    """A trial record's row of the responses table (its stimuli joined to the key's conditions)."""
    a, b = key.renderings[d["stimulus_a"]], key.renderings[d["stimulus_b"]]
    return [{"participant": participant, "trial": d["trial"], "item": a.item, "a": a.condition, "b": b.condition,
             "score": d["score"], "rt_ms": d["rt_ms"], "plays": d["plays"]}]


def analyse(res, seed: int, n_boot: int) -> None:
    """Preference scores per pair, the order effect and the LMM, into ``res.tables`` and
    ``res.values``."""
    df, conds = res.responses, res.conditions
    res.tables["preference_scores"] = preference_scores(df, conds)
    res.values["order_effect"] = order_effect(df)
    if df["score"].nunique() < 2:
        res.notes.append("linear mixed model of the scores not fitted: every score is the same")
        return
    fit = _plugin.fit(res, "linear mixed model of the CCR scores", lambda: ccr_lmm(df, conds))
    if fit is not None:
        res.tables["ccr_lmm"] = _plugin.coefficients(fit.names, fit.beta,
                                                     [math.sqrt(v) for v in fit.cov_beta.diagonal()])
        res.values["ccr_lmm"] = {"converged": fit.converged, "n": fit.n_obs}


def sentences(res) -> list[str]:
    """The APA sentences of :func:`analyse`'s results."""
    from analysis import apa

    out = []
    pairs = _plugin.records(res, "preference_scores")
    for r in pairs:
        if math.isfinite(r.get("t", math.nan)):
            out.append(f"{r['condition_y']} compared to {r['condition_x']}: mean CCR score M = {apa.num(r['mean'])}, "
                       f"{apa.ci(r['ci_low'], r['ci_high'])} over {r['participants']} participants "
                       f"({r['trials']} trials, {r['first_x']} with {r['condition_x']} first), t({r['df']:.0f}) = "
                       f"{apa.num(r['t'])}, {apa.p(r['p'])}, Holm over the {len(pairs)} pair(s): "
                       f"{apa.p(r['p_holm'])}.")
    o = res.values.get("order_effect")
    if o and math.isfinite(o.get("t", math.nan)):
        out.append(f"Order effect (the second rendering's mean score whatever was shown): M = {apa.num(o['mean'])}, "
                   f"{apa.ci(o['ci_low'], o['ci_high'])}, t({o['df']:.0f}) = {apa.num(o['t'])}, {apa.p(o['p'])}; "
                   "orders were balanced over participants.")
    return out


def simulated(step, params, q, rng, obs, u: float, v_item: float) -> dict:
    """A simulated judge's score (:mod:`.simulate`): the second's quality minus the first's plus
    normal noise (sd 1), rounded to a category and held to -3 .. 3, by clip."""
    eta = q(step.shown[1]) - q(step.shown[0])
    return {step.clip: int(np.clip(np.rint(eta + rng.normal(0, 1.0)), -3, 3))}


def figure(res) -> _plugin.IntervalFigure | None:
    t = res.tables.get("preference_scores")
    if t is None or "ci_low" not in t:
        return None
    return _plugin.IntervalFigure(
        [f"{y} over {x}" for x, y in zip(t["condition_x"], t["condition_y"], strict=True)], t["mean"],
        t["ci_low"], t["ci_high"], "mean CCR score (second over first), t 95% CI", xlim=(-3, 3), ref=0)
