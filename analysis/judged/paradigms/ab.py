"""Paired comparisons (A/B). Responses: one row per trial with ``participant``, ``item``, ``a`` and
``b`` (the conditions shown left/first and right/second) and ``choice`` (``"a"``, ``"b"`` or
``"none"`` for no preference); ``rt_ms`` optional. "No preference" answers are counted and left
out of every test of preference (each pair's binomial test, the Bradley-Terry model, the GLMM).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from analysis.judged.paradigms import _plugin
from conventions.paradigms import ab as _spec

COLUMNS = ("participant", "item", "a", "b", "choice")


def check(trials) -> None:
    missing = [c for c in COLUMNS if c not in trials.columns]
    if missing:
        raise ValueError(f"A/B responses need the columns {', '.join(COLUMNS)}; missing {', '.join(missing)}")
    bad = trials.loc[~trials["choice"].isin(["a", "b", "none"]), "choice"]
    if len(bad):
        raise ValueError(f"choice must be 'a', 'b' or 'none'; found {sorted(map(str, set(bad)))}")
    same = trials["a"] == trials["b"]
    if same.any():
        raise ValueError(f"{int(same.sum())} trial(s) compare a condition with itself")


def preferences(trials, conditions: list[str], *, conf: float = 0.95):
    """Per pair of ``conditions`` (x before y in their order): ``n`` answers with a preference,
    ``ties`` ("no preference"), ``wins_x``, ``wins_y``, ``share_x`` (x preferred, of ``n``) with
    its exact Clopper-Pearson CI, the exact two-sided binomial test of 0.5 (``p``) and ``p_holm``
    (Holm over the pairs)."""
    import pandas as pd
    from scipy.stats import binomtest

    from analysis.stats import holm

    check(trials)
    rows = []
    for x, y in itertools.combinations(conditions, 2):
        t = trials[((trials["a"] == x) & (trials["b"] == y)) | ((trials["a"] == y) & (trials["b"] == x))]
        chose = np.where(t["choice"] == "a", t["a"], np.where(t["choice"] == "b", t["b"], ""))
        wx, wy = int((chose == x).sum()), int((chose == y).sum())
        n = wx + wy
        row = {"condition_x": x, "condition_y": y, "n": n, "ties": int((t["choice"] == "none").sum()),
               "wins_x": wx, "wins_y": wy, "share_x": wx / n if n else np.nan}
        if n:
            r = binomtest(wx, n, 0.5)
            ci = r.proportion_ci(confidence_level=conf, method="exact")
            row.update(ci_low=float(ci.low), ci_high=float(ci.high), p=float(r.pvalue))
        else:
            row.update(ci_low=np.nan, ci_high=np.nan, p=np.nan)
        rows.append(row)
    out = pd.DataFrame(rows)
    out["p_holm"] = holm(out["p"]) if len(out) else []
    return out


def side_bias(trials, *, conf: float = 0.95) -> dict:
    """How often the left (first) rendering was chosen, of the answers with a preference, with its
    exact CI and binomial test of 0.5: a position bias the counterbalancing cancels out of the
    preferences but that the report states."""
    from scipy.stats import binomtest

    t = trials[trials["choice"] != "none"]
    k, n = int((t["choice"] == "a").sum()), len(t)
    if not n:
        return {"n": 0, "share_a": np.nan, "ci_low": np.nan, "ci_high": np.nan, "p": np.nan}
    r = binomtest(k, n, 0.5)
    ci = r.proportion_ci(confidence_level=conf, method="exact")
    return {"n": n, "share_a": k / n, "ci_low": float(ci.low), "ci_high": float(ci.high), "p": float(r.pvalue)}


@dataclass(frozen=True)
class BradleyTerry:
    """The Bradley-Terry model ``logit P(i beats j) = lambda_i - lambda_j`` by maximum likelihood
    (a binomial GLM without intercept on the pairs' win counts; lambda of ``reference`` = 0)."""
    conditions: list[str]
    reference: str
    ability: np.ndarray  # lambda per condition (log odds against the reference)
    se: np.ndarray  # 0 for the reference
    ci_low: np.ndarray
    ci_high: np.ndarray
    deviance: float  # residual deviance against the saturated model of the pairs
    df_resid: int
    aic: float
    n: int  # answers with a preference

    def table(self):
        import pandas as pd

        return pd.DataFrame({"condition": self.conditions, "ability": self.ability, "se": self.se,
                             "ci_low": self.ci_low, "ci_high": self.ci_high})


def bradley_terry(wins, conditions: list[str], reference: str | None = None, *, conf: float = 0.95) -> BradleyTerry:
    """Fit to ``wins[i][j]``: how often ``conditions[i]`` was preferred to ``conditions[j]`` (an
    array, or :func:`win_matrix` of A/B responses)."""
    import statsmodels.api as sm
    from scipy.stats import norm

    W = np.asarray(wins, float)
    k = len(conditions)
    if W.shape != (k, k):
        raise ValueError(f"wins must be {k} x {k} (one row and column per condition), got {W.shape}")
    reference = conditions[0] if reference is None else reference
    ref = conditions.index(reference)
    free = [i for i in range(k) if i != ref]
    X, Y = [], []
    for i, j in itertools.combinations(range(k), 2):
        if W[i, j] + W[j, i] == 0:
            continue
        x = np.zeros(k)
        x[i], x[j] = 1.0, -1.0
        X.append(x[free])
        Y.append([W[i, j], W[j, i]])
    if not X:
        raise ValueError("no pair of conditions was compared with a preference")
    fit = sm.GLM(np.array(Y), np.array(X), family=sm.families.Binomial()).fit()
    ability, se = np.zeros(k), np.zeros(k)
    ability[free], se[free] = fit.params, fit.bse
    q = norm.ppf(0.5 + conf / 2)
    return BradleyTerry(list(conditions), reference, ability, se, ability - q * se, ability + q * se,
                        float(fit.deviance), int(fit.df_resid), float(fit.aic), int(np.triu(W + W.T, 1).sum()))


def win_matrix(trials, conditions: list[str]) -> np.ndarray:
    """``W[i, j]``: answers preferring ``conditions[i]`` to ``conditions[j]`` ("no preference" left out)."""
    check(trials)
    idx = {c: k for k, c in enumerate(conditions)}
    W = np.zeros((len(conditions), len(conditions)))
    t = trials[trials["choice"] != "none"]
    winner = np.where(t["choice"] == "a", t["a"], t["b"])
    loser = np.where(t["choice"] == "a", t["b"], t["a"])
    for w, lo in zip(winner, loser, strict=True):
        W[idx[w], idx[lo]] += 1
    return W


def choice_glmm(trials, conditions: list[str], reference: str | None = None):
    """A logistic mixed model of the choice: ``logit P(a chosen) = side + lambda_a - lambda_b +
    u_participant + v_item`` (the Bradley-Terry model with the left/first position's bias as its
    intercept and participant and item random intercepts), by Laplace (:mod:`analysis.models.glmm`);
    the reference condition's lambda is 0. Returns the :class:`analysis.models.glmm.GLMMFit` (names:
    ``side (a)`` then each other condition)."""
    from analysis.models.glmm import fit_laplace

    check(trials)
    reference = conditions[0] if reference is None else reference
    t = trials[trials["choice"] != "none"]
    if t["participant"].nunique() < 2 or t["item"].nunique() < 2:
        raise ValueError("the choice model needs at least 2 participants and 2 items with a preference")
    others = [c for c in conditions if c != reference]
    X = np.column_stack([np.ones(len(t))] + [(t["a"] == c).to_numpy(float) - (t["b"] == c).to_numpy(float)
                                             for c in others])
    k = (t["choice"] == "a").to_numpy(float)
    terms = {"participant": (t["participant"].astype("category").cat.codes.to_numpy(), None),
             "item": (t["item"].astype("category").cat.codes.to_numpy(), None)}
    return fit_laplace(k, np.ones(len(t)), X, ["side (a)", *others], terms)


# The plugin (analysis.judged.analyse runs it; conventions.paradigms.ab declares the test and its record).

NAME, RECORD = _spec.NAME, _spec.RECORD
TITLE = "Paired comparison (A/B)"
#: the figure's caption (analysis.report.figures.judged draws the figure)
CAPTION = ("each pair's share of answers preferring its first condition, with exact 95% CIs (dashed: 50%, no "
           "preference)")
PLAN = ("per pair of conditions the share preferring each (exact Clopper-Pearson 95% CI, exact binomial test of "
        "0.5, Holm over the pairs; 'no preference' counted and left out); the side (position) bias; a "
        "Bradley-Terry model of all pairs, and a logistic mixed model of the choice with the side as intercept and "
        "participant and item random intercepts (Laplace)")
#: the responses table (tables/ab-<k>.csv): a and b are the conditions shown left/first and right/second
RESPONSE_COLUMNS = ["participant", "trial", "item", "a", "b", "choice", "rt_ms", "plays"]


def plan_section(params: dict, systems: list[str]) -> dict:
    """Its section of the analysis plan: the analysis in words and the models it fits (the
    Bradley-Terry model with three or more systems)."""
    return {"analysis": PLAN, "models": (["Bradley-Terry model"] if len(systems) > 2 else [])
            + ["logistic mixed model of the choice"]}


def rows(participant: str, d: dict, key) -> list[dict]:
    """A trial record's row of the responses table (its stimuli joined to the key's conditions)."""
    a, b = key.renderings[d["stimulus_a"]], key.renderings[d["stimulus_b"]]
    return [{"participant": participant, "trial": d["trial"], "item": a.item, "a": a.condition, "b": b.condition,
             "choice": d["choice"], "rt_ms": d["rt_ms"], "plays": d["plays"]}]


def analyse(res, seed: int, n_boot: int) -> None:
    """Preferences per pair, the side bias, the Bradley-Terry model (3 or more conditions) and the
    logistic mixed model of the choice, into ``res.tables`` and ``res.values``."""
    df, conds = res.responses, res.conditions
    res.tables["preferences"] = preferences(df, conds)
    res.values["side_bias"] = side_bias(df)
    if len(conds) > 2:
        try:
            bt = bradley_terry(win_matrix(df, conds), conds)
            res.tables["bradley_terry"] = bt.table()
            res.values["bradley_terry"] = {"reference": bt.reference, "deviance": bt.deviance, "df": bt.df_resid,
                                           "aic": bt.aic, "n": bt.n}
        except (ValueError, ArithmeticError) as exc:
            res.notes.append(f"Bradley-Terry model not fitted: {exc}")
    fit = _plugin.fit(res, "logistic mixed model of the choice", lambda: choice_glmm(df, conds))
    if fit is not None:
        res.tables["choice_glmm"] = _plugin.coefficients(fit.names, fit.beta, fit.se)
        res.values["choice_glmm"] = {"deviance": fit.deviance, "converged": fit.converged,
                                     "variances": fit.variances, "n": fit.n_obs}


def sentences(res) -> list[str]:
    """The APA sentences of :func:`analyse`'s results."""
    from analysis import apa

    out = []
    prefs = _plugin.records(res, "preferences")
    for r in prefs:
        if r["n"]:
            out.append(
                f"{r['condition_x']} was preferred to {r['condition_y']} in {r['wins_x']} of {r['n']} comparisons "
                f"({apa.num(100 * r['share_x'], 1)}%, exact {apa.ci(100 * r['ci_low'], 100 * r['ci_high'], digits=1)}"
                f"), binomial test of 50%: {apa.p(r['p'])}, Holm over the {len(prefs)} pair(s): "
                f"{apa.p(r['p_holm'])}" + (f"; {r['ties']} answered no preference" if r["ties"] else "") + ".")
    side = res.values.get("side_bias")
    if side and side["n"]:
        out.append(f"The {'left' if res.params.layout == 'side_by_side' else 'first'} rendering was chosen in "
                   f"{apa.num(100 * side['share_a'], 1)}% of the answers "
                   f"({apa.ci(100 * side['ci_low'], 100 * side['ci_high'], digits=1)}, {apa.p(side['p'])}); "
                   "sides were counterbalanced over participants.")
    return out


def simulated(step, params, q, rng, obs, u: float, v_item: float) -> dict:
    """A simulated judge's answer to a trial (:mod:`.simulate`: ``logit P(a) = side_bias + q_a - q_b
    + u + v``; "no preference" with probability ``tie_prob`` where the test offers it), by clip;
    ``q(stimulus)``: the quality of the stimulus's condition."""
    from analysis.judged.paradigms._plugin import logistic

    if params.no_preference and rng.random() < obs.tie_prob:
        return {step.clip: "none"}
    eta = obs.side_bias + q(step.shown[0]) - q(step.shown[1]) + u + v_item
    return {step.clip: "a" if rng.random() < logistic(eta) else "b"}


def figure(res) -> _plugin.IntervalFigure | None:
    t = res.tables.get("preferences")
    if t is None:
        return None
    return _plugin.IntervalFigure(
        [f"{x} over {y}" for x, y in zip(t["condition_x"], t["condition_y"], strict=True)], 100 * t["share_x"],
        100 * t["ci_low"], 100 * t["ci_high"], "preferred (% of answers with a preference), exact 95% CI",
        xlim=(0, 100), ref=50)
