"""Linear mixed model of the rates: interval type x phase as fixed effects, by-participant random
slopes for type, crossed random intercepts for participant and clip (REML by
:mod:`analysis.lmm`, lme4's algorithm).

Each scored participant x clip x phase gives one observation per type: ``captured`` (the
ambiguity, eq. 8) and one per condition whose intervals the clip holds (the detection rate, eq. 7
with P = that condition's intervals; with one condition, the detection rate), all in [0, 1]:

    rate ~ type * phase + (1 + type || participant) + (1 | item)

fitted by REML, with ``captured`` and ``first`` as reference levels, so a condition's ``type``
coefficient is its detection - ambiguity in the first viewing and its interaction with phase the
change in the repeated viewing. "Keep it maximal" (Barr et al. 2013) for the factor the study is
about: every participant has their own difference between each condition and the captured time
(a random slope per condition). The slopes are uncorrelated with the intercept and with each other
(lme4's ``||``, the zero-correlation form). :func:`analysis.lmm.fit_reml` can fit the correlated
``(1 + type | participant)`` (it matches lme4's ``(Days | Subject)``), but on simulated studies of
the report benchmark's size its fit took 20-50 s, did not converge within its budget with three
conditions, and from a different start found a singular correlation of 1 that the default start
misses: not yet robust enough to be the report's model.
The same code reproduces lme4's ``(Days || Subject)`` fit of the sleepstudy data and its crossed
intercepts on Penicillin (tests). ``item`` is the clip's content (both versions of a clip share
its intercept). Wald z tests and 95% CIs for the fixed effects.

Fallback (Barr et al.: simplify when the maximal model cannot be fitted): a fit is singular when a
slope's relative sd (its sd / the residual sd) is below 1e-4 (lme4's ``isSingular`` tolerance; the
bounded optimizer puts a variance the data do not support at exactly 0); those slopes are dropped
and the model refitted; when the fit does not converge, every slope is dropped. The result says
which (``slopes``, ``fallback``); with none left it is the random-intercept model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lmm import SINGULAR_TOL

CAPTURED = "captured"  # the reference type: the captured time's ambiguity
TYPE = f"C(type, Treatment('{CAPTURED}'))"
PHASE = "C(phase, Treatment('first'))"
FORMULA = f"rate ~ {TYPE} * {PHASE}"
METHOD = "REML (lme4's penalized least squares, analysis.lmm)"


@dataclass
class MixedResult:
    fixed: object  # DataFrame: term, coef, se, z, p, ci_low, ci_high
    variance: dict[str, float]  # participant, one "slope: CONDITION - captured" per slope kept, item, residual
    n_obs: int
    n_participants: int
    n_items: int
    converged: bool
    slopes: list[str] = field(default_factory=list)  # conditions with a by-participant random slope
    fallback: str | None = None  # why slopes were dropped, or None: the maximal model was fitted
    method: str = METHOD
    formula: str = ""
    reml_criterion: float = float("nan")  # -2 REML log-likelihood
    warnings: list[str] = field(default_factory=list)
    at_zero: list[str] = field(default_factory=list)  # variances of the final fit on their bound (0)


def long_rates(scores, cond_scores=None):
    """One observation per participant x clip x phase x type (columns participant, item, stimulus,
    phase, type, rate): ``captured`` from ``scores`` (:func:`analysis.table.score_table`, scored
    rows), and each condition from ``cond_scores`` (:func:`analysis.table.condition_scores`); without
    it, type ``predicted`` from ``scores``' detection."""
    import pandas as pd

    cols = ["participant", "item", "stimulus", "phase", "type", "rate"]
    t = scores[scores["excluded"] == ""]
    parts = [t.assign(type=CAPTURED, rate=t["ambiguity"])[cols]]
    if cond_scores is None:
        parts.append(t.assign(type="predicted", rate=t["detection"])[cols])
    else:
        if (cond_scores["condition"] == CAPTURED).any():
            raise ValueError(f"a condition is named {CAPTURED!r}, the mixed model's name for the captured time")
        parts.append(cond_scores.assign(type=cond_scores["condition"], rate=cond_scores["detection"])[cols])
    out = pd.concat(parts, ignore_index=True)
    out["type"] = pd.Categorical(out["type"], list(dict.fromkeys(out["type"])))  # the key's order of conditions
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
    """The random part as :func:`analysis.lmm.fit_reml` terms: participant intercepts, a
    by-participant slope for each condition in ``slopes`` (on its indicator), clip intercepts."""
    import pandas as pd

    person = pd.factorize(data["participant"])[0]
    terms = {"participant": (person, None)}
    for c in slopes:
        terms[f"slope: {c} - captured"] = (person, (data["type"] == c).to_numpy(float))
    return terms | {"item": (pd.factorize(data["item"])[0], None)}


def fit_model(data, slopes):
    """The REML fit (:class:`analysis.lmm.LMMFit`) of the study's model with random slopes for ``slopes``."""
    import patsy

    from .lmm import fit_reml

    y, X = patsy.dmatrices(FORMULA, data, return_type="dataframe")
    return fit_reml(y.to_numpy().ravel(), X.to_numpy(), list(X.columns), random_terms(data, slopes))


def mixed_model(scores, cond_scores=None) -> MixedResult:
    """Fit the study's model (module docstring) to a score table and, with several conditions,
    the per-condition scores (both of the participants kept)."""
    import pandas as pd

    data = long_rates(scores, cond_scores)
    if data["participant"].nunique() < 2 or data["item"].nunique() < 2 or data["phase"].nunique() < 2:
        raise ValueError("the mixed model needs at least 2 participants, 2 clips and both phases "
                         f"(got {data['participant'].nunique()}, {data['item'].nunique()}, "
                         f"{sorted(data['phase'].unique())})")
    conditions = [c for c in data["type"].cat.categories if c != CAPTURED]
    slopes, fallback = list(conditions), None
    r = fit_model(data, slopes)
    flat = [c for c in slopes if f"slope: {c} - captured" in r.singular]
    if flat:
        fallback = (f"singular fit: the by-participant slope variance of {', '.join(flat)} is at 0 "
                    f"(sd < {SINGULAR_TOL:g} x the residual sd); refitted without {'it' if len(flat) == 1 else 'them'}")
        slopes = [c for c in slopes if c not in flat]
    elif not r.converged and slopes:
        fallback = f"the maximal model did not converge ({r.message}); refitted with random intercepts only"
        slopes = []
    if fallback is not None:
        r = fit_model(data, slopes)
    from scipy.stats import norm

    z = r.beta / r.se
    q = norm.ppf(0.975)
    names = _terms(conditions)
    fixed = pd.DataFrame({"term": [names.get(k, k) for k in r.names], "coef": r.beta, "se": r.se, "z": z,
                          "p": 2 * norm.sf(np.abs(z)), "ci_low": r.beta - q * r.se, "ci_high": r.beta + q * r.se})
    caught = [] if r.converged else [f"the optimizer stopped before convergence: {r.message}"]
    rand = ("(1 + type || participant)" if len(slopes) == len(conditions) else
            f"(1 + type[{', '.join(slopes)}] || participant)") if slopes else "(1 | participant)"
    return MixedResult(fixed, r.variances | {"residual": r.sigma2}, r.n_obs, int(data["participant"].nunique()),
                       int(data["item"].nunique()), r.converged, slopes=slopes, fallback=fallback,
                       formula=f"{FORMULA} + {rand} + (1 | item)", reml_criterion=r.reml_criterion, warnings=caught,
                       at_zero=list(r.singular))
