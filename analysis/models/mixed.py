"""The study's two mixed models, with the same fixed and random structure: a binomial GLMM of
marked segments (the primary model; Laplace by :mod:`analysis.models.glmm`, lme4's ``glmer``) and a
linear mixed model of the rates (REML by :mod:`analysis.models.lmm`, lme4's ``lmer``). Fixed effects:
interval type x phase; random: by-participant slopes for type, crossed random intercepts for
participant and item. Their comparisons by likelihood ratio are in :mod:`analysis.models.lrt`.

**Why the GLMM is primary.** Rates are bounded in [0, 1] and far from homoscedastic: the
captured time is rarely marked (ambiguity near 0, with a small spread), predicted intervals often
(detection with a spread ten times as large), and the LMM assumes one residual variance for both
and can predict rates outside [0, 1]. The GLMM's unit is the segment of the detection-theory view
(:mod:`analysis.scoring.sdt`): per viewing, ``k`` of ``n`` segments marked, with ``n`` the noise segments of
the captured time (``type = captured``) or the signal segments of one condition's intervals; its
binomial variance follows the mean and its coefficients are log odds. The LMM stays beside it: its
coefficients are differences of rates (eqs. 7-8) in the margin's units, and where both agree the
conclusion does not hang on the model.

**The GLMM** (``k`` marked of ``n`` segments per participant x viewing x type)::

    cbind(k, n - k) ~ type * phase + (1 | participant) + (0 + dummy(type, "c") | participant) ... + (1 | item),
        family = binomial(logit)

The segments of one viewing are not independent (a mark held across several marks them all); the
model's Pearson dispersion (sum of squared Pearson residuals / residual df) is reported, and a
value well above 1 says its standard errors are too small by about its square root.

**The LMM** of the rates:

Each scored participant x clip x phase gives one observation per type: ``captured`` (the
ambiguity, eq. 8) and one per condition whose intervals the clip holds (the detection rate, eq. 7
with P = that condition's intervals; with one condition, the detection rate), all in [0, 1]:

    rate ~ type * phase + (1 | participant) + (0 + dummy(type, "c") | participant) ... + (1 | item)

fitted by REML, with ``captured`` and ``first`` as reference levels, so a condition's ``type``
coefficient is its detection - ambiguity in the first viewing and its interaction with phase the
change in the repeated viewing. "Keep it maximal" (Barr et al. 2013) for the factor the study is
about: every participant has their own difference between each condition and the captured time
(a random slope per condition). The slopes are uncorrelated with the intercept and with each other
(in lme4 one term per condition, ``(0 + dummy(type, "c") | participant)``: lme4's ``||`` does not
split a factor's levels into uncorrelated terms). :func:`analysis.models.lmm.fit_reml` can fit the correlated
``(1 + type | participant)`` (it matches lme4's ``(Days | Subject)``), but on simulated studies of
the report benchmark's size its fit took 20-50 s, did not converge within its budget with three
conditions, and from a different start found a singular correlation of 1 that the default start
misses: not yet robust enough to be the report's model.
The same code reproduces lme4's ``(Days || Subject)`` fit of the sleepstudy data and its crossed
intercepts on Penicillin (tests). ``item`` is the clip's content (both versions of a clip share
its intercept). Wald z tests and 95% CIs for the fixed effects.

**Singular fits and the fallback** (both models; Barr et al.: simplify when the maximal model
cannot be fitted). A fit is *singular* when a variance is on its bound 0 (lme4's ``isSingular``:
a relative sd below :data:`analysis.models.lmm.SINGULAR_TOL` = 1e-4; for the LMM relative to the
residual sd, for the GLMM the sd on the logit scale), and every such variance is named
(``singular``), intercepts included. Slopes at 0 are dropped from the model (the LMM is refitted;
the GLMM's fit is already that of the model without them, its Hessian holding them at 0); when a
fit does not converge, every slope is dropped and the model refitted. The result says which
(``slopes``, ``fallback``); with none left it is the random-intercept model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from analysis.models.lmm import SINGULAR_TOL

CAPTURED = "captured"  # the reference type: the captured time's ambiguity
TYPE = f"C(type, Treatment('{CAPTURED}'))"
PHASE = "C(phase, Treatment('first'))"
RHS = f"{TYPE} * {PHASE}"
FORMULA = f"rate ~ {RHS}"
GLMM_FORMULA = f"cbind(k, n - k) ~ {RHS}"
#: The fixed part as lme4 writes it (the formulas the report and the plan show; type's reference
#: level is captured, phase's first, both treatment-coded).
LME4_LMM = "rate ~ type * phase"
LME4_GLMM = "cbind(k, n - k) ~ type * phase"
METHOD = "REML (lme4's penalized least squares, analysis.models.lmm)"
GLMM_METHOD = "Laplace approximation (lme4's glmer, nAGQ = 1; analysis.models.glmm)"

#: Which mixed model the report takes as primary, and why (its settings line and stats.json).
PRIMARY_MODEL = ("the binomial GLMM of marked segments: rates are bounded in [0, 1] and far from homoscedastic "
                 "(the captured time's ambiguity has a spread about a tenth of the detection's), which the LMM's one "
                 "residual variance does not describe; the LMM of the rates is shown beside it, its coefficients in "
                 "the margin's units (docs/analysis.md, analysis.models.mixed)")


@dataclass
class MixedResult:
    """One fitted study model (either family), as the report shows it."""

    fixed: object  # DataFrame: term, coef, se, z, p, ci_low, ci_high (rate units; log odds for the GLMM)
    variance: dict[str, float]  # participant, one "slope: CONDITION - captured" per slope kept, item[, residual]
    n_obs: int
    n_participants: int
    n_items: int
    converged: bool
    slopes: list[str] = field(default_factory=list)  # conditions with a by-participant random slope
    fallback: str | None = None  # why slopes were dropped, or None: the maximal model was fitted
    method: str = METHOD
    formula: str = ""
    reml_criterion: float = float("nan")  # -2 log-likelihood (REML for the LMM, Laplace for the GLMM)
    warnings: list[str] = field(default_factory=list)
    at_zero: list[str] = field(default_factory=list)  # variances of the final fit on their bound (0)
    family: str = "gaussian"  # "gaussian" (the LMM) or "binomial" (the GLMM)
    singular: list[str] = field(default_factory=list)  # every variance at 0, of the maximal fit and the final one
    loglik: float = float("nan")
    aic: float = float("nan")
    bic: float = float("nan")
    dispersion: float = float("nan")  # GLMM: Pearson chi-square / residual df
    se_method: str = ""
    theta: dict[str, float] = field(default_factory=dict)  # relative sds (LMM) or sds (GLMM) of the final fit
    starts: list[dict] = field(default_factory=list)  # each start of the final fit: its sds and the deviance it reached
    disagreement: str | None = None  # why the starts disagree (analysis.models.optimum), or None
    maximal_criterion: float = float("nan")  # reml_criterion of the maximal model's fit (before any fallback)
    cov: object = None  # the fixed effects' covariance (rows of ``fixed``), for contrasts of several of them
    cov_robust: object = None  # GLMM: their cluster-robust (CR1, by participant) covariance
    clusters: int = 0  # GLMM: the clusters of cov_robust (participants)

    @property
    def is_singular(self) -> bool:
        return bool(self.singular)


#: :func:`long_rates`' columns and dtypes (``type`` is categorical, its categories in the key's
#: order); the segment counts are float64 since a table without them leaves them missing.
LONG_DTYPES = {"participant": "object", "item": "object", "stimulus": "object", "phase": "object",
               "type": "category", "rate": "float64", "k": "float64", "n": "float64"}


def long_rates(scores, cond_scores=None):
    """One observation per participant x clip x phase x type (columns and dtypes
    :data:`LONG_DTYPES`: participant, item, stimulus, phase, type, rate, and the segment counts k
    of n): ``captured`` from ``scores`` (:func:`analysis.scoring.table.score_table`, scored rows: its
    ambiguity, and its marked noise segments of all noise segments), and each condition from
    ``cond_scores`` (:func:`analysis.scoring.table.condition_scores`: its detection, its marked signal
    segments); without it, type ``predicted`` from ``scores``' detection and signal segments."""
    import pandas as pd

    cols = list(LONG_DTYPES)

    def rows(t, type_, rate, k, n):  # counts left NaN for tables without them (rates only: no GLMM)
        return t.assign(type=type_, rate=t[rate], k=t[k] if k in t else np.nan, n=t[n] if n in t else np.nan)[cols]

    t = scores[scores["excluded"] == ""]
    parts = [rows(t, CAPTURED, "ambiguity", "false_alarms", "noises")]
    if cond_scores is None:
        parts.append(rows(t, "predicted", "detection", "hits", "signals"))
    else:
        if (cond_scores["condition"] == CAPTURED).any():
            raise ValueError(f"a condition is named {CAPTURED!r}, the mixed model's name for the captured time")
        parts.append(rows(cond_scores, cond_scores["condition"], "detection", "hits", "signals"))
    out = pd.concat([p.astype({c: d for c, d in LONG_DTYPES.items() if c != "type"}) for p in parts],
                    ignore_index=True)
    out["type"] = pd.Categorical(out["type"].astype(object), list(dict.fromkeys(out["type"])))  # the key's order
    return out[out["rate"].notna()].reset_index(drop=True)


def _terms(conditions) -> dict[str, str]:
    """patsy's column names -> readable ones."""
    out = {"Intercept": "intercept (ambiguity, first viewing)",
           f"{PHASE}[T.repeated]": "repeated - first (captured time)"}
    for c in conditions:
        out[f"{TYPE}[T.{c}]"] = f"{c} - captured (first viewing)"
        out[f"{TYPE}[T.{c}]:{PHASE}[T.repeated]"] = f"interaction: change of {c} - captured in the repeated viewing"
    return out


def random_terms(data, slopes) -> dict:
    """The random part as :func:`analysis.models.lmm.fit_reml` terms: participant intercepts, a
    by-participant slope for each condition in ``slopes`` (on its indicator), item intercepts."""
    import pandas as pd

    person = pd.factorize(data["participant"])[0]
    terms = {"participant": (person, None)}
    for c in slopes:
        terms[f"slope: {c} - captured"] = (person, (data["type"] == c).to_numpy(float))
    return terms | {"item": (pd.factorize(data["item"])[0], None)}


def design(data):
    """The fixed effects' design matrix of ``type * phase`` on ``data`` (a DataFrame with patsy's
    column names; treatment coding, ``captured`` and ``first`` the references)."""
    import patsy

    return patsy.dmatrix(RHS, data, return_type="dataframe")


def reduced_design(X, conditions, drop: str):
    """The design of a model nested in ``type * phase`` (:func:`design`'s ``X``), by its columns:
    ``drop = "type"``: ``phase`` alone; ``"condition"``: ``kind * phase``, ``kind`` being captured
    or predicted (each row's condition columns summed); ``"type x phase"``: ``type + phase``."""
    import pandas as pd

    main = [f"{TYPE}[T.{c}]" for c in conditions]
    inter = [f"{TYPE}[T.{c}]:{PHASE}[T.repeated]" for c in conditions]
    phase = f"{PHASE}[T.repeated]"
    if drop == "type":
        return X[["Intercept", phase]]
    if drop == "type x phase":
        return X[["Intercept", *main, phase]]
    if drop == "condition":
        return pd.DataFrame({"Intercept": X["Intercept"], "kind[T.predicted]": X[main].sum(axis=1), phase: X[phase],
                             f"kind[T.predicted]:{phase}": X[inter].sum(axis=1)})
    raise ValueError(f"no nested model drops {drop!r}")


def fit_model(data, slopes, *, X=None, reml: bool = True, start=1.0):
    """The LMM fit (:class:`analysis.models.lmm.LMMFit`) with random slopes for ``slopes`` (REML, or ML);
    ``X``: the fixed effects' design (default :func:`design`); ``start``: relative sds to start from."""
    from analysis.models.lmm import fit_reml

    X = design(data) if X is None else X
    terms = random_terms(data, slopes)
    if isinstance(start, dict):
        start = {k: v for k, v in start.items() if k in terms}
    return fit_reml(data["rate"].to_numpy(float), X.to_numpy(), list(X.columns), terms, reml=reml, start=start)


def fit_binomial(data, slopes, *, X=None, start=1.0, se: str = "hessian", robust: bool = False, **kw):
    """The GLMM fit (:class:`analysis.models.glmm.GLMMFit`) with random slopes for ``slopes``; ``data``:
    rows with at least one segment; ``X``: the fixed effects' design (default :func:`design`);
    ``robust``: also the cluster-robust covariance, by participant; ``kw``: to
    :func:`analysis.models.glmm.fit_laplace` (starts, polish)."""
    from analysis.models.glmm import fit_laplace

    X = design(data) if X is None else X
    clusters = pd_codes(data["participant"]) if robust else None
    return fit_laplace(data["k"].to_numpy(float), data["n"].to_numpy(float), X.to_numpy(), list(X.columns),
                       random_terms(data, slopes), start=start, se=se, clusters=clusters, **kw)


def pd_codes(column) -> np.ndarray:
    """Integer codes of a column's values, in order of appearance."""
    import pandas as pd

    return pd.factorize(column)[0]


def check_data(data) -> None:
    if data["participant"].nunique() < 2 or data["item"].nunique() < 2 or data["phase"].nunique() < 2:
        raise ValueError("the mixed model needs at least 2 participants, 2 items and both phases "
                         f"(got {data['participant'].nunique()}, {data['item'].nunique()}, "
                         f"{sorted(data['phase'].unique())})")


def conditions_of(data) -> list[str]:
    return [c for c in data["type"].cat.categories if c != CAPTURED]


def random_formula(slopes) -> str:
    """The random part in lme4's syntax: participant intercepts, an uncorrelated by-participant
    slope on each condition in ``slopes`` (lme4's ``dummy(type, "c")``: 1 on that condition's rows),
    item intercepts."""
    parts = ["(1 | participant)", *(f'(0 + dummy(type, "{c}") | participant)' for c in slopes), "(1 | item)"]
    return " + ".join(parts)


def _fixed(names, beta, se, conditions, se_robust=None, clusters: int = 0):
    """The fixed effects' table: term, coef, se, z, p, ci_low, ci_high (Wald, normal reference);
    with ``se_robust`` (cluster-robust, ``clusters`` clusters) also se_robust, df_robust (clusters
    - 1), t_robust, p_robust, ci_low_robust, ci_high_robust (t reference on clusters - 1 df)."""
    import pandas as pd
    from scipy.stats import norm
    from scipy.stats import t as student

    z = beta / se
    q = norm.ppf(0.975)
    readable = _terms(conditions)
    out = pd.DataFrame({"term": [readable.get(k, k) for k in names], "coef": beta, "se": se, "z": z,
                        "p": 2 * norm.sf(np.abs(z)), "ci_low": beta - q * se, "ci_high": beta + q * se})
    if se_robust is not None:
        df = max(clusters - 1, 1)
        tr, qt = beta / se_robust, student.ppf(0.975, df)
        out = out.assign(se_robust=se_robust, df_robust=df, t_robust=tr, p_robust=2 * student.sf(np.abs(tr), df),
                         ci_low_robust=beta - qt * se_robust, ci_high_robust=beta + qt * se_robust)
    return out


def _slope_name(c: str) -> str:
    return f"slope: {c} - captured"


def mixed_model(scores, cond_scores=None, data=None, X=None) -> MixedResult:
    """Fit the study's LMM (module docstring) to a score table and, with several conditions, the
    per-condition scores (both of the participants kept); ``data``, ``X``: :func:`long_rates` and
    its :func:`design` already made."""
    data = long_rates(scores, cond_scores) if data is None else data
    check_data(data)
    X = design(data) if X is None else X
    conditions = conditions_of(data)
    slopes, fallback = list(conditions), None
    r = fit_model(data, slopes, X=X)
    maximal = r.reml_criterion
    singular = list(r.singular)
    flat = [c for c in slopes if _slope_name(c) in r.singular]
    if flat:
        fallback = (f"singular fit: the by-participant slope variance of {', '.join(flat)} is at 0 "
                    f"(sd < {SINGULAR_TOL:.0e} x the residual sd); refitted without "
                    f"{'it' if len(flat) == 1 else 'them'}")
        slopes = [c for c in slopes if c not in flat]
    elif not r.converged and slopes:
        fallback = f"the maximal model did not converge ({r.message}); refitted with random intercepts only"
        slopes = []
    if fallback is not None:
        r = fit_model(data, slopes, X=X)
        singular += [k for k in r.singular if k not in singular]
    caught = ([] if r.converged else [f"the optimizer stopped before convergence: {r.message}"]) + (
        [r.disagreement] if r.disagreement else [])
    return MixedResult(_fixed(r.names, r.beta, r.se, conditions), r.variances | {"residual": r.sigma2}, r.n_obs,
                       int(data["participant"].nunique()), int(data["item"].nunique()), r.converged, slopes=slopes,
                       fallback=fallback, formula=f"{LME4_LMM} + {random_formula(slopes)}",
                       reml_criterion=r.reml_criterion, warnings=caught, at_zero=list(r.singular),
                       singular=singular, loglik=r.loglik, aic=r.aic, bic=r.bic,
                       se_method="REML: sigma^2 (R_X' R_X)^-1", theta=dict(r.theta), starts=start_records(r),
                       disagreement=r.disagreement, maximal_criterion=maximal, cov=r.cov_beta)


def start_records(fit) -> list[dict]:
    """Each start of a fit (:class:`analysis.models.optimum.StartResult`) as stats.json holds it: the sds
    it started from (term -> sd), the deviance it reached, its restarts from the boundary probe."""
    names = list(fit.theta)
    return [{"start": dict(zip(names, s.start[:len(names)], strict=True)), "deviance": s.deviance,
             "escapes": s.escapes} for s in fit.starts]


def separation(data) -> list[str]:
    """A warning per type x phase cell in which no segment, or every segment, was marked: its
    coefficient's maximum-likelihood estimate is unbounded (separation), so its estimate, standard
    error and odds ratio are not to be read."""
    out = []
    for (typ, phase), g in data.groupby(["type", "phase"], observed=True):
        k, n = float(g["k"].sum()), float(g["n"].sum())
        if n > 0 and k in (0.0, n):
            out.append(f"separation: {'no' if k == 0 else 'every'} segment of {typ} in the {phase} viewing was "
                       f"marked; the coefficients of that cell are unbounded and not to be read")
    return out


def binomial_model(scores, cond_scores=None, data=None, X=None) -> tuple[MixedResult, object]:
    """Fit the study's GLMM (module docstring): (the result, the :class:`analysis.models.glmm.GLMMFit` of
    the final model, the start of the likelihood-ratio tests' fits). ``data``, ``X``: as for
    :func:`mixed_model`."""
    data = long_rates(scores, cond_scores) if data is None else data
    check_data(data)
    X = design(data) if X is None else X
    counted = (data["n"] > 0).to_numpy()
    data, X = data[counted], X[counted]
    conditions = conditions_of(data)
    slopes, fallback = list(conditions), None
    r = fit_binomial(data, slopes, X=X, robust=True)
    maximal = r.deviance
    singular = list(r.singular)
    flat = [c for c in slopes if _slope_name(c) in r.singular]
    if not r.converged and slopes:
        fallback = "the maximal model did not converge; refitted with random intercepts only"
        slopes = []
        r = fit_binomial(data, slopes, X=X, start={k: v for k, v in r.theta.items() if not k.startswith("slope")},
                         robust=True)
        singular += [k for k in r.singular if k not in singular]
    elif flat:
        fallback = (f"singular fit: the by-participant slope variance of {', '.join(flat)} is at 0 "
                    f"(sd < {SINGULAR_TOL:.0e} on the logit scale); dropped (the fit is that of the model without "
                    f"{'it' if len(flat) == 1 else 'them'})")
        slopes = [c for c in slopes if c not in flat]
    kept = {"participant", "item", *(_slope_name(c) for c in slopes)}
    variance = {k: v for k, v in r.variances.items() if k in kept}
    n_params = len(r.beta) + len(variance)
    warnings = list(r.warnings) + separation(data)
    aic, bic = r.deviance + 2 * n_params, r.deviance + np.log(r.n_obs) * n_params
    return MixedResult(_fixed(r.names, r.beta, r.se, conditions, r.se_robust, r.n_clusters), variance, r.n_obs,
                       int(data["participant"].nunique()), int(data["item"].nunique()), r.converged, slopes=slopes,
                       fallback=fallback, method=GLMM_METHOD,
                       formula=f"{LME4_GLMM} + {random_formula(slopes)}, binomial (logit)",
                       reml_criterion=r.deviance, warnings=warnings,
                       at_zero=[k for k in r.singular if k in variance], singular=singular, family="binomial",
                       loglik=r.loglik, aic=aic, bic=bic, dispersion=r.pearson_dispersion,
                       se_method="Hessian of the deviance" if r.se_method == "hessian" else
                       "Schur complement (the Hessian was not positive definite)", theta=dict(r.theta),
                       starts=start_records(r), disagreement=r.disagreement, maximal_criterion=maximal,
                       cov=r.cov_beta, cov_robust=r.cov_robust, clusters=r.n_clusters), r
