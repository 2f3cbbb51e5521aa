"""How firm each planned test's verdict is: the same question answered by every model the report
fits, and at every reaction lag of the lag table.

A planned test is one condition's detection - ambiguity in the first viewing, in the repeated
viewing, and its change (repeated - first). For each, four estimates of that difference in rate
units with their 90% intervals (the 1 - 2 alpha interval an equivalence verdict reads), each read
against the margin (:func:`analysis.stats.tost_verdict`), and a test of the difference against 0:

- **t test**: the paired t test and TOST on participants' rates (:func:`analysis.stats.compare_conditions`;
  the summary's verdict; its p Holm-adjusted over the condition family);
- **bootstrap**: the cluster bootstrap resampling participants (percentile intervals;
  :mod:`analysis.models.bootstrap`); "differs from 0" where its 95% interval excludes 0;
- **LMM**: the linear mixed model's coefficients (REML; Wald z on the model's covariance);
- **GLMM**: the binomial GLMM's log odds, turned into the population-averaged difference in the
  fraction of *segments* marked (each rate the mean of ``expit(eta + b)`` over the random effects b
  of its row, a normal with the sum of the fitted variances, by Gauss-Hermite quadrature; the
  delta method for its interval), tested on the log-odds scale with the standard errors the plan
  names (``glmm_inference``: cluster-robust by participant with t on participants - 1 df, or the
  model's with z). A segment counts as marked when any of it is, so this fraction is not eq. 7's
  share of time and the margin does not apply to it: the GLMM gives no equivalence verdict here,
  only its test against 0.

Where the methods' verdicts, or their tests against 0, differ, a sentence says how; where the
t test's verdict changes within the lag table's lags (0.3-0.9 s), the row says at which lags.
"""

from __future__ import annotations

import math

import numpy as np

CONTRASTS = ("first", "repeated", "repeated - first")
METHODS = ("t test", "bootstrap", "LMM", "GLMM")


def _root(v) -> float:
    """A standard error from a variance, NaN where the covariance gave none (not positive)."""
    v = float(v)
    return math.sqrt(v) if v > 0 and math.isfinite(v) else math.nan


def _verdict(lo: float, hi: float, margin: float) -> str:
    from analysis.stats import tost_verdict

    v, side = tost_verdict(lo, hi, margin)
    return f"{v} ({side})" if side else v


def _terms(fixed, condition: str) -> dict[str, int]:
    """Row indices of the coefficients one contrast needs (:func:`analysis.models.mixed._terms` names)."""
    names = list(fixed["term"])
    want = {"intercept": "intercept (ambiguity, first viewing)", "phase": "repeated - first (captured time)",
            "type": f"{condition} - captured (first viewing)",
            "inter": f"interaction: change of {condition} - captured in the repeated viewing"}
    return {k: names.index(v) for k, v in want.items() if v in names}


def _combo(idx: dict, contrast: str, p: int) -> np.ndarray | None:
    """The weights of the coefficients whose sum is the contrast (logit or rate scale)."""
    c = np.zeros(p)
    if "type" not in idx:
        return None
    if contrast in ("first", "repeated"):
        c[idx["type"]] = 1.0
    if contrast in ("repeated", "repeated - first"):
        if "inter" not in idx:
            return None
        c[idx["inter"]] = 1.0
    return c


def _lmm_row(lmm, condition, contrast, alpha):
    from scipy.stats import norm

    if lmm is None or lmm.cov is None:
        return None
    idx = _terms(lmm.fixed, condition)
    c = _combo(idx, contrast, len(lmm.fixed))
    if c is None:
        return None
    beta = lmm.fixed["coef"].to_numpy(float)
    est, se = float(c @ beta), _root(c @ np.asarray(lmm.cov) @ c)
    q = norm.ppf(1 - alpha)
    return est, est - q * se, est + q * se, float(2 * norm.sf(abs(est / se))) if se > 0 else math.nan


def _glmm_row(glmm, condition, contrast, alpha, robust: bool):
    """(rate difference, its 90% interval by the delta method, p of the log-odds contrast)."""
    from scipy.special import expit
    from scipy.stats import norm
    from scipy.stats import t as student

    if glmm is None or glmm.cov is None:
        return None
    idx = _terms(glmm.fixed, condition)
    c = _combo(idx, contrast, len(glmm.fixed))
    if c is None or "intercept" not in idx:
        return None
    beta = glmm.fixed["coef"].to_numpy(float)
    cov = np.asarray(glmm.cov_robust if robust and glmm.cov_robust is not None else glmm.cov)
    df = max(glmm.clusters - 1, 1) if robust and glmm.cov_robust is not None else None

    var = glmm.variance
    v_captured = var.get("participant", 0.0) + var.get("item", 0.0)
    v_condition = v_captured + var.get(f"slope: {condition} - captured", 0.0)
    nodes, weights = np.polynomial.hermite.hermgauss(40)

    def mean_rate(eta, v):  # E[expit(eta + b)], b ~ N(0, v)
        return float(weights @ expit(eta + math.sqrt(2.0 * v) * nodes) / math.sqrt(math.pi))

    def rate(b):
        def at(phase_on):
            base = b[idx["intercept"]] + (b[idx["phase"]] if phase_on and "phase" in idx else 0.0)
            shift = b[idx["type"]] + (b[idx["inter"]] if phase_on and "inter" in idx else 0.0)
            return mean_rate(base + shift, v_condition) - mean_rate(base, v_captured)
        return {"first": at(False), "repeated": at(True), "repeated - first": at(True) - at(False)}[contrast]

    est = float(rate(beta))
    grad = np.zeros(len(beta))
    for k in range(len(beta)):
        h = 1e-6 * max(1.0, abs(beta[k]))
        b = beta.copy()
        b[k] += h
        grad[k] = (rate(b) - est) / h
    se = _root(grad @ cov @ grad)
    q = norm.ppf(1 - alpha)
    logit, lse = float(c @ beta), _root(c @ cov @ c)
    z = logit / lse if lse > 0 else math.nan
    p = float(2 * (student.sf(abs(z), df) if df else norm.sf(abs(z))))
    return est, est - q * se, est + q * se, p


def sensitivity_table(r):
    """One row per condition x contrast (module docstring): condition, contrast, and per method
    (``t``, ``boot``, ``lmm``, ``glmm``) its estimate, ci90 low and high, verdict and p (the
    bootstrap instead: boot_excludes_0, whether its 95% interval excludes 0); agree (every
    verdict the same and every test against 0 decided alike), lags (where the t test's verdict
    changes within the lag table), note (the sentence where they disagree)."""
    import pandas as pd

    s = r.settings
    robust = s.glmm_inference == "cluster-robust"
    tests = r.condition_tests.set_index(["condition", "contrast"]) if len(r.condition_tests) else None
    boot = r.condition_bootstrap if r.condition_bootstrap is not None and len(r.condition_bootstrap) else (
        r.bootstrap.assign(condition=r.key.conditions[0]) if len(r.key.conditions) == 1 else None)
    rows = []
    for cond in r.key.conditions:
        for contrast in CONTRASTS:
            row = {"condition": cond, "contrast": contrast}
            if tests is not None and (cond, contrast) in tests.index:
                x = tests.loc[(cond, contrast)]
                row |= {"t_estimate": x["t_mean_diff"], "t_ci90_low": x["tost_ci90_low"],
                        "t_ci90_high": x["tost_ci90_high"], "t_p": x["t_p_holm"]}
            if boot is not None:
                b = boot[(boot["condition"] == cond) & (boot["statistic"] == contrast)
                         & (boot["resampled"] == "participants")]
                if len(b):
                    b = b.iloc[0]
                    excl = not (b["ci_low"] <= 0 <= b["ci_high"])
                    row |= {"boot_estimate": b["estimate"], "boot_ci90_low": b["ci90_low"],
                            "boot_ci90_high": b["ci90_high"], "boot_excludes_0": bool(excl)}
            for key, res in (("lmm", _lmm_row(r.mixed, cond, contrast, s.alpha)),
                             ("glmm", _glmm_row(r.glmm, cond, contrast, s.alpha, robust))):
                if res is not None:
                    row |= dict(zip([f"{key}_estimate", f"{key}_ci90_low", f"{key}_ci90_high", f"{key}_p"], res,
                                    strict=True))
            rows.append(_judge(row, s, r.lag_table))
    return pd.DataFrame(rows)


def _judge(row: dict, s, lag_table) -> dict:
    """The row's verdicts, whether they agree, the lags where the t test's verdict changes, and
    the sentence where the methods disagree."""
    verdicts, decided = {}, {}
    for key, name in zip(("t", "boot", "lmm", "glmm"), METHODS, strict=True):
        lo, hi, p = row.get(f"{key}_ci90_low"), row.get(f"{key}_ci90_high"), row.get(f"{key}_p")
        if lo is None or not (isinstance(lo, float) and math.isfinite(lo)):
            continue
        if key != "glmm":  # the GLMM's unit is segments, not eq. 7's time (module docstring)
            row[f"{key}_verdict"] = verdicts[name] = _verdict(lo, hi, s.margin)
        if key == "boot" and "boot_excludes_0" in row:
            decided[name] = row["boot_excludes_0"]
        elif p is not None and math.isfinite(p):
            decided[name] = p < s.alpha
    agree = len(set(verdicts.values())) <= 1 and len(set(decided.values())) <= 1
    row["agree"] = agree
    notes = []
    if not agree:
        parts = []
        if len(set(verdicts.values())) > 1:
            parts.append("equivalence verdict " + ", ".join(f"{m}: {v}" for m, v in verdicts.items()))
        if len(set(decided.values())) > 1:
            parts.append("difference from 0 at alpha " + f"{s.alpha:g}: " + ", ".join(
                f"{m}: {'yes' if d else 'no'}" for m, d in decided.items()))
        notes.append(f"{row['condition']}, {row['contrast']}: the methods disagree ({'; '.join(parts)})")
    row["lags"] = _lag_firmness(row, lag_table, s)
    if row["lags"]:
        notes.append(f"{row['condition']}, {row['contrast']}: the t test's verdict changes with the reaction lag "
                     f"({row['lags']})")
    row["note"] = "; ".join(notes)
    return row


def _lag_firmness(row: dict, lag_table, s) -> str:
    """"" where the t test's verdict is the same at every lag of the lag table; else each lag
    whose verdict differs from the verdict at the report's lag, with that verdict."""
    if lag_table is None or not len(lag_table) or row["contrast"] not in ("first", "repeated"):
        return ""
    t = lag_table[(lag_table["condition"] == row["condition"]) & (lag_table["phase"] == row["contrast"])]
    if t.empty:
        return ""
    verdicts = {float(x["lag_s"]): (f"{x['verdict']} ({x['side']})" if x["side"] else x["verdict"])
                for x in t.to_dict(orient="records")}
    lag = s.lag_s if row["contrast"] == "first" else s.lag_repeated_s
    here = verdicts.get(round(lag, 6)) or row.get("t_verdict")
    other = {k: v for k, v in verdicts.items() if v != here}
    if not other:
        return ""
    return ", ".join(f"{v} at {k:g} s" for k, v in sorted(other.items()))


def sentences(table) -> list[str]:
    """The table's disagreements, one sentence each."""
    return [f"{n}." for n in table["note"] if n] if len(table) else []
