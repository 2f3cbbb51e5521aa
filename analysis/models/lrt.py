"""Model comparison of the study's mixed models (:mod:`analysis.models.mixed`) by likelihood ratio, with
information criteria (AIC, BIC) of every model fitted.

Each test compares the fitted model with one nested in it that lacks one term, both with the same
random part (the fixed effects are what is tested; Barr et al. 2013):

- **type**: ``type * phase`` against ``phase``: no interval type differs from the captured time,
  in either viewing (2 x conditions degrees of freedom);
- **condition** (with more than one condition): against ``kind * phase``, ``kind`` being captured
  or predicted: the conditions' rates alike (2 x (conditions - 1) df);
- **type x phase**: against ``type + phase``: each condition's difference from the captured time
  the same in both viewings (conditions df);
- **by-participant slopes**: the random slopes against none (random intercepts only). A variance
  tested at 0 lies on the boundary of its range, so the likelihood ratio is not chi-square with k
  df under the null but, for k independent variance components, the mixture
  ``sum_i C(k, i) / 2^k chi2_i`` (Self & Liang 1987; Stram & Lee 1994): its p-value is the one
  reported, the naive chi-square's beside it.

The LMM's comparisons use maximum-likelihood fits (REML criteria of models with different fixed
effects are not comparable); the GLMM's use its Laplace fits. The tests answer separate
questions and are not adjusted for multiplicity. AIC = deviance + 2 parameters, BIC = deviance +
log(observations) x parameters, parameters counting the fixed effects, the variances and, for the
LMM, the residual variance.
"""

from __future__ import annotations

import math

import numpy as np

from analysis.models.mixed import conditions_of, design, fit_binomial, fit_model, reduced_design

#: term -> (the reduced model's fixed effects, what its null hypothesis says)
FIXED_TESTS = {
    "type": ("phase", "no interval type differs from the captured time, in either viewing"),
    "condition": ("kind * phase", "the conditions' rates alike (one predicted type)"),
    "type x phase": ("type + phase", "each type's difference from the captured time the same in both viewings"),
}
SLOPES_TEST = "by-participant slopes"


def chibar_p(lr: float, k: int) -> float:
    """P(chi-bar-squared >= lr) for the mixture sum_i C(k, i) / 2^k chi2_i (i = 0: a point mass at 0)."""
    from scipy.stats import chi2

    if lr <= 1e-9:
        return 1.0
    return float(sum(math.comb(k, i) / 2 ** k * chi2.sf(lr, i) for i in range(1, k + 1)))


#: What a fit can raise on data it cannot be fitted to (a singular design, a factor that is not
#: positive definite, a non-finite criterion): the test is then reported as not computed.
FIT_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)

#: The parametric bootstrap is run for the GLMM tests whose chi-square p is at least this: below it
#: the bootstrap's p (at best 1 / (simulations + 1)) could only confirm the rejection.
PB_MIN_P = 1e-4

COLUMNS = ["model", "term", "hypothesis", "df", "reference", "lr", "p", "p_naive", "loglik_full", "loglik_reduced",
           "aic_full", "aic_reduced", "bic_full", "bic_reduced", "converged", "note", "starts", "p_pb", "pb_sims"]


def _agreement(full, reduced) -> str:
    """Where the starts of the full or the reduced model disagree (analysis.models.optimum), what they say."""
    parts = [f"{name}: {fit.disagreement}" for name, fit in (("full", full), ("reduced", reduced))
             if fit is not None and getattr(fit, "disagreement", None)]
    return "; ".join(parts) or "agree"


def _attempt(fit):
    """(the fit ``fit()`` returns, "") or (None, why it could not be fitted)."""
    try:
        return fit(), ""
    except FIT_ERRORS as exc:
        return None, f"{type(exc).__name__}: {exc}"


def _fit_job(job):
    """One model of a test: ("glmm" | "lmm", rows, slopes, design, start) -> (fit, why not)."""
    family, rows, slopes, X, start = job
    if family == "glmm":
        return _attempt(lambda: fit_binomial(rows, slopes, X=X, start=start, se="schur"))
    return _attempt(lambda: fit_model(rows, slopes, X=X, reml=False, start=start))


def likelihood_ratio_tests(data, lmm, glmm, glmm_fit=None, X=None, *, pb_sims: int = 0, seed: int = 0):
    """One row per model (``GLMM``, ``LMM``) x test (module docstring): model, term, hypothesis
    (the null), df, reference (the null distribution), lr, p, p_naive (chi-square with df, for
    the boundary tests), and each model's loglik, aic and bic (full and reduced), converged, note
    (why a test was not computed: a model of it could not be fitted; "" otherwise: the report
    goes on without that test), starts (whether each model's starts agree). ``lmm``, ``glmm``:
    :class:`analysis.models.mixed.MixedResult` (either may be None: not fitted); ``glmm_fit``: the GLMM's
    :class:`analysis.models.glmm.GLMMFit`, whose estimates are one start of the reduced fits (each has
    its own generic start too). ``data``: :func:`analysis.models.mixed.long_rates`; ``X``: its design
    (:func:`analysis.models.mixed.design`). The reduced models (and the LMM's ML fit) are independent
    fits, run on the machine's cores (:func:`analysis.models.parallel.pool_map`). ``pb_sims``: simulations
    of the parametric bootstrap of each GLMM fixed-effect test (:mod:`analysis.models.pboot`; columns
    p_pb, pb_sims), seeded by ``seed``."""
    import pandas as pd

    from analysis.models.parallel import pool_map

    conditions = conditions_of(data)
    X = design(data) if X is None else X
    tests = {t: v for t, v in FIXED_TESTS.items() if t != "condition" or len(conditions) > 1}
    with_glmm = glmm is not None and glmm_fit is not None
    mask = (data["n"] > 0).to_numpy()
    counted, Xc = data[mask], X[mask]
    plan = _plan(data, X, counted, Xc, lmm, glmm if with_glmm else None, glmm_fit, tests, conditions)
    fits = dict(zip([(m, t) for m, t, _, _ in plan], pool_map(_fit_job, [job for *_, job in plan]), strict=True))
    widths = {(m, t): w for m, t, w, _ in plan}
    rows: list[dict] = []
    if with_glmm:
        rows += _glmm_rows(glmm, glmm_fit, fits, widths, tests, counted, Xc, conditions, pb_sims, seed)
    if lmm is not None:
        rows += _lmm_rows(lmm, fits, widths, tests, X.shape[1])
    return pd.DataFrame(rows, columns=COLUMNS)


_SLOPES_H = "no by-participant variance in any type's difference from the captured time"
_NAN4 = (math.nan, math.nan, math.nan, False)


def _row(model, term, hypothesis, df, full, reduced, boundary=False, note="", starts="agree") -> dict:
    """One test's row. ``full``, ``reduced``: (loglik, aic, bic, converged) of each model, or None:
    not fitted; ``starts``: whether each model's starts reached one optimum ("agree"), or what
    they reached."""
    from scipy.stats import chi2

    computed = full is not None and reduced is not None
    lr = max(2.0 * (full[0] - reduced[0]), 0.0) if computed else math.nan
    p_naive = float(chi2.sf(lr, df)) if df > 0 and computed else math.nan
    full, reduced = full or _NAN4, reduced or _NAN4
    return {"model": model, "term": term, "hypothesis": hypothesis, "df": df,
            "reference": (f"chi-bar-squared mixture of χ²(0..{df})" if boundary else f"χ²({df})"),
            "lr": lr, "p": (chibar_p(lr, df) if boundary else p_naive) if computed else math.nan,
            "p_naive": p_naive if boundary else math.nan, "loglik_full": full[0], "loglik_reduced": reduced[0],
            "aic_full": full[1], "aic_reduced": reduced[1], "bic_full": full[2], "bic_reduced": reduced[2],
            "converged": bool(full[3] and reduced[3]),
            "note": "" if computed else f"not computed: {note or 'a model could not be fitted'}",
            "starts": starts, "p_pb": math.nan, "pb_sims": 0}


def _plan(data, X, counted, Xc, lmm, glmm, glmm_fit, tests, conditions) -> list[tuple]:
    """Every model to fit, as (model, what it is for, its design's width, its job): run together,
    then read in this order. ``glmm``: None when the GLMM is not tested."""
    plan = []
    if glmm is not None:
        for term in tests:
            Xr = reduced_design(Xc, conditions, term)
            plan.append(("GLMM", term, Xr.shape[1],
                         ("glmm", counted, glmm.slopes, Xr, _start(glmm_fit, term, conditions))))
        if glmm.slopes:
            plan.append(("GLMM", SLOPES_TEST, Xc.shape[1],
                         ("glmm", counted, [], Xc, {k: v for k, v in glmm_fit.theta.items()
                                                    if not k.startswith("slope")})))
    if lmm is not None:
        start = lmm.theta  # the REML estimates: the ML ones lie close
        plan.append(("LMM", "full", X.shape[1], ("lmm", data, lmm.slopes, X, start)))
        for term in tests:
            Xr = reduced_design(X, conditions, term)
            plan.append(("LMM", term, Xr.shape[1], ("lmm", data, lmm.slopes, Xr, start)))
        if lmm.slopes:
            plan.append(("LMM", SLOPES_TEST, X.shape[1], ("lmm", data, [], X, start)))
    return plan


def _glmm_rows(glmm, glmm_fit, fits, widths, tests, counted, Xc, conditions, pb_sims, seed) -> list[dict]:
    """The GLMM's tests, with the parametric bootstrap of its fixed-effect tests (:mod:`analysis.models.pboot`)."""
    n_var = len(glmm.variance)
    full = (glmm.loglik, glmm.aic, glmm.bic, glmm.converged)

    def crit(fit, n_fixed, n_variances=n_var):
        k = n_fixed + n_variances
        return fit.loglik, fit.deviance + 2 * k, fit.deviance + math.log(fit.n_obs) * k, fit.converged

    rows, pb_tests = [], []
    for term, (_, hypothesis) in tests.items():
        fit, why = fits[("GLMM", term)]
        rows.append(_row("GLMM", term, hypothesis, len(glmm_fit.beta) - widths[("GLMM", term)], full,
                         crit(fit, len(fit.beta)) if fit is not None else None, note=f"the reduced model: {why}",
                         starts=_agreement(glmm_fit, fit)))
        if fit is not None and rows[-1]["p"] >= PB_MIN_P:
            pb_tests.append({"term": term, "lr": rows[-1]["lr"], "X_red": reduced_design(Xc, conditions, term),
                             "beta": fit.beta, "theta": fit.theta, "row": rows[-1]})
    if pb_sims > 0 and pb_tests:
        from analysis.models.pboot import pb_pvalues

        for t, res in zip(pb_tests, pb_pvalues(pb_tests, counted, glmm.slopes, Xc, pb_sims, seed).values(),
                          strict=True):
            t["row"].update(res)
    if glmm.slopes:
        fit, why = fits[("GLMM", SLOPES_TEST)]
        rows.append(_row("GLMM", SLOPES_TEST, _SLOPES_H, len(glmm.slopes), full,
                         crit(fit, len(fit.beta), 2) if fit is not None else None, boundary=True,
                         note=f"the reduced model: {why}", starts=_agreement(glmm_fit, fit)))
    return rows


def _lmm_rows(lmm, fits, widths, tests, width) -> list[dict]:
    """The LMM's tests, by maximum likelihood (its ML fit is the full model)."""
    ml, why_full = fits[("LMM", "full")]
    full = (ml.loglik, ml.aic, ml.bic, ml.converged) if ml is not None else None

    def reduced(key):
        if ml is None:
            return None, f"the full model's ML fit: {why_full}", "agree"
        fit, why = fits[key]
        return ((fit.loglik, fit.aic, fit.bic, fit.converged) if fit is not None else None,
                f"the reduced model: {why}", _agreement(ml, fit))

    rows = []
    for term, (_, hypothesis) in tests.items():
        red, why, agree = reduced(("LMM", term))
        rows.append(_row("LMM", term, hypothesis, width - widths[("LMM", term)], full, red, note=why, starts=agree))
    if lmm.slopes:
        red, why, agree = reduced(("LMM", SLOPES_TEST))
        rows.append(_row("LMM", SLOPES_TEST, _SLOPES_H, len(lmm.slopes), full, red, boundary=True, note=why,
                         starts=agree))
    return rows


def _start(fit, term: str, conditions) -> dict[str, float]:
    """Where a nested GLMM's fit starts: the full fit's sds; without the type effects
    (``term = "type"``) the slopes take them on, so each slope's sd starts at the hypotenuse of
    its sd and its condition's first-viewing effect (a random effect of mean 0 as wide as both)."""
    start = dict(fit.theta)
    if term == "type":
        for i, c in enumerate(conditions):
            name = f"slope: {c} - captured"
            if name in start:
                start[name] = float(math.hypot(start[name], fit.beta[1 + i]))
    return start


def criteria(lmm, glmm, lrts) -> dict:
    """Each model's log-likelihood, AIC and BIC (the LMM's from its ML fit, as the tests use; its
    REML criterion beside), for stats.json."""
    out = {}
    if glmm is not None:
        out["GLMM"] = {"fit": "Laplace", "loglik": glmm.loglik, "deviance": -2 * glmm.loglik, "aic": glmm.aic,
                       "bic": glmm.bic, "n_obs": glmm.n_obs}
    if lmm is not None:
        ml = lrts[(lrts["model"] == "LMM") & lrts["loglik_full"].notna()]
        first = ml.iloc[0] if len(ml) else None
        out["LMM"] = {"fit": "ML (for comparison; the estimates are REML)", "reml_criterion": lmm.reml_criterion,
                      "n_obs": lmm.n_obs} | (
            {"loglik": first["loglik_full"], "deviance": -2 * first["loglik_full"], "aic": first["aic_full"],
             "bic": first["bic_full"]} if first is not None else {})
    return out
