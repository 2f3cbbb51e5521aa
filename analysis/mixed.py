"""Linear mixed model of the rates: interval type x phase as fixed effects, crossed random
intercepts for participant and clip (statsmodels ``MixedLM`` with variance components).

Each scored participant x clip x phase row gives two observations: the detection rate (type
``predicted``) and the ambiguity (type ``captured``), both in [0, 1]. The model is

    rate ~ type * phase + (1 | participant) + (1 | item)

fitted by REML, with ``captured`` and ``first`` as reference levels, so the ``type`` coefficient is
detection - ambiguity in the first viewing and the interaction is its change in the repeated
viewing. Crossed random intercepts are variance components of a single all-covering group (the
statsmodels idiom for crossed designs); ``item`` is the clip's content (both versions of a clip
share its intercept). Sparse design matrices and a Powell search polished by L-BFGS keep 32,000
observations fast (L-BFGS alone crawls when a variance is near 0; bench/report_speed.py).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

FORMULA = "rate ~ C(type, Treatment('captured')) * C(phase, Treatment('first'))"
TERMS = {  # statsmodels' term names -> readable ones
    "Intercept": "intercept (ambiguity, first viewing)",
    "C(type, Treatment('captured'))[T.predicted]": "predicted - captured (first viewing)",
    "C(phase, Treatment('first'))[T.repeated]": "repeated - first (captured time)",
    "C(type, Treatment('captured'))[T.predicted]:C(phase, Treatment('first'))[T.repeated]":
        "interaction: change of predicted - captured in the repeated viewing",
}


@dataclass
class MixedResult:
    fixed: object  # DataFrame: term, coef, se, z, p, ci_low, ci_high
    variance: dict[str, float]  # participant, item, residual
    n_obs: int
    n_participants: int
    n_items: int
    converged: bool
    method: str = "REML (Powell, then L-BFGS from its optimum)"
    formula: str = FORMULA + " + (1 | participant) + (1 | item)"
    warnings: list[str] = field(default_factory=list)


def long_rates(scores):
    """The scored rows as one observation per participant x clip x phase x type (column ``rate``)."""
    import pandas as pd

    t = scores[scores["excluded"] == ""]
    parts = [t.assign(type=kind, rate=t[col])[["participant", "item", "stimulus", "phase", "type", "rate"]]
             for kind, col in (("predicted", "detection"), ("captured", "ambiguity"))]
    out = pd.concat(parts, ignore_index=True)
    return out[out["rate"].notna()].reset_index(drop=True)


def fit_crossed(data, formula: str, vc: dict[str, str]):
    """REML fit of ``formula`` with crossed random intercepts given as variance components,
    e.g. ``{"participant": "0 + C(participant)"}``; returns the statsmodels result and its warnings."""
    import statsmodels.formula.api as smf

    data = data.assign(_all=1)
    model = smf.mixedlm(formula, data, groups="_all", re_formula="0", vc_formula=vc, use_sparse=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rough = model.fit(reml=True, method="powell")  # robust near a variance of 0, fast
        result = model.fit(reml=True, start_params=rough.params_object, method="lbfgs")  # polished
    return result, sorted({str(w.message) for w in caught})


def mixed_model(scores) -> MixedResult:
    """Fit the study's model (module docstring) to a score table."""
    import pandas as pd

    data = long_rates(scores)
    if data["participant"].nunique() < 2 or data["item"].nunique() < 2 or data["phase"].nunique() < 2:
        raise ValueError("the mixed model needs at least 2 participants, 2 clips and both phases "
                         f"(got {data['participant'].nunique()}, {data['item'].nunique()}, "
                         f"{sorted(data['phase'].unique())})")
    r, caught = fit_crossed(data, FORMULA, {"participant": "0 + C(participant)", "item": "0 + C(item)"})
    ci = r.conf_int()
    fe = r.fe_params.index
    fixed = pd.DataFrame({"term": [TERMS.get(k, k) for k in fe], "coef": r.fe_params.to_numpy(),
                          "se": r.bse_fe.to_numpy(), "z": (r.fe_params / r.bse_fe).to_numpy(),
                          "p": r.pvalues[fe].to_numpy(), "ci_low": ci.loc[fe, 0].to_numpy(),
                          "ci_high": ci.loc[fe, 1].to_numpy()})
    variance = dict(zip(r.model.exog_vc.names, map(float, r.vcomp), strict=True)) | {"residual": float(r.scale)}
    return MixedResult(fixed, variance, int(r.nobs), int(data["participant"].nunique()),
                       int(data["item"].nunique()), bool(r.converged), warnings=caught)
