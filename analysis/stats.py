"""Paired comparisons over participants: t test, Wilcoxon signed-rank, equivalence (TOST) and
non-inferiority, with effect sizes, confidence intervals and Holm's correction.

The unit is the participant: ``x`` and ``y`` are one value per participant (e.g. pooled detection
rate and ambiguity, both in [0, 1]); ``d = x - y``.

- Paired t test (scipy ``ttest_rel``): t, df, two-sided p, 95% CI of the mean difference; Cohen's
  d_z = mean(d) / sd(d) with a CI from inverting the noncentral t distribution.
- Wilcoxon signed-rank test as R's ``wilcox.test(paired = TRUE)`` computes it: zero differences
  dropped, exact p when n < 50 and there are no ties or zeros, otherwise the normal approximation with
  continuity and tie correction; V = sum of the ranks of positive differences; effect size: the
  matched-pairs rank-biserial correlation r = (W+ - W-) / (W+ + W-) (Kerby 2014) with a
  percentile bootstrap CI over participants (seeded).
- Equivalence (TOST, Schuirmann 1987; statsmodels ``ttost_paired``): H0 |mean(d)| >= margin,
  rejected when both one-sided tests are; its CI is the 1 - 2 alpha (90%) CI. Non-inferiority:
  the upper one-sided test alone, H0 mean(d) >= margin (predicted intervals noticed by at least
  the margin more than captured time), rejected when the 90% CI's upper end is below the margin.
  The verdict, in three words that match the CI (Lakens, Scheel & Isager 2018): *equivalent* (the
  90% CI inside +-margin), *not equivalent* (wholly beyond it: the difference exceeds the margin;
  the minimum-effect test, H0 |mean(d)| <= margin on that side, rejects), or *undecided* (the CI
  overlaps a bound).
- Multiple comparisons: Holm (1979) step-down over the contrasts of one test family
  (statsmodels ``multipletests(method="holm")``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class TTest:
    n: int
    mean_diff: float
    sd_diff: float
    t: float
    df: int
    p: float
    ci_low: float  # 95% CI of the mean difference
    ci_high: float
    dz: float  # Cohen's d_z
    dz_ci_low: float
    dz_ci_high: float


@dataclass(frozen=True)
class Wilcoxon:
    n: int  # pairs with a nonzero difference
    V: float  # sum of the ranks of positive differences (R's V)
    p: float
    method: str  # "exact" or "normal approximation with continuity correction"
    rank_biserial: float
    rb_ci_low: float  # NaN when the bootstrap CI is degenerate (every resample gave one value)
    rb_ci_high: float
    rb_ci_degenerate: bool = False  # every resample gave the same r_rb: no interval to show


@dataclass(frozen=True)
class TOST:
    n: int
    margin: float
    mean_diff: float
    t_lower: float  # H0 mean(d) <= -margin
    p_lower: float
    t_upper: float  # H0 mean(d) >= +margin (the non-inferiority test)
    p_upper: float
    df: int
    p: float  # max(p_lower, p_upper)
    ci90_low: float  # the 1 - 2 alpha CI (90% for alpha = .05)
    ci90_high: float
    alpha: float
    equivalent: bool
    noninferior: bool
    p_min_effect: float = math.nan  # minimum-effect test on the side the estimate lies: H0 |mean(d)| <= margin there
    verdict: str = "undecided"  # "equivalent", "not equivalent" (the 90% CI outside the margin) or "undecided"
    side: str = ""  # where the 90% CI lies when not equivalent: "above" (+margin) or "below" (-margin)


def _pairs(x, y) -> np.ndarray:
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples need two 1-D arrays of one length (got {x.shape} and {y.shape})")
    d = x - y
    return d[np.isfinite(d)]


def _dz_ci(t: float, df: int, n: int, conf: float) -> tuple[float, float]:
    """CI of d_z by inverting the noncentral t distribution in its noncentrality parameter."""
    from scipy.optimize import brentq
    from scipy.stats import nct

    a = (1 - conf) / 2

    def solve(target):  # cdf(t; ncp) falls as ncp rises: bracket outwards from ncp = t in unit steps
        f = lambda ncp: nct.cdf(t, df, ncp) - target  # noqa: E731
        step = -1.0 if f(t) < 0 else 1.0
        lo = t
        for _ in range(200):
            hi = lo + step
            if f(hi) * f(lo) <= 0:
                return brentq(f, min(lo, hi), max(lo, hi))
            lo = hi
        return math.nan

    return solve(1 - a) / math.sqrt(n), solve(a) / math.sqrt(n)


def paired_t(x, y, conf: float = 0.95) -> TTest:
    """Paired t test of x - y against 0 (see the module docstring)."""
    from scipy.stats import ttest_rel

    d = _pairs(x, y)
    n = len(d)
    if n < 2:
        raise ValueError(f"a paired t test needs at least 2 pairs, got {n}")
    sd = float(np.std(d, ddof=1))
    if sd == 0:
        nan = math.nan
        return TTest(n, float(d.mean()), 0.0, nan, n - 1, nan, nan, nan, nan, nan, nan)
    r = ttest_rel(d, np.zeros_like(d))
    ci = r.confidence_interval(conf)
    lo, hi = _dz_ci(float(r.statistic), n - 1, n, conf)
    return TTest(n, float(d.mean()), sd, float(r.statistic), n - 1, float(r.pvalue), float(ci.low), float(ci.high),
                 float(d.mean() / sd), lo, hi)


def _rank_biserial(d: np.ndarray) -> float:
    from scipy.stats import rankdata

    d = d[d != 0]
    if len(d) == 0:
        return math.nan
    r = rankdata(np.abs(d))
    plus, minus = r[d > 0].sum(), r[d < 0].sum()
    return float((plus - minus) / (plus + minus))


def _rank_biserial_rows(d: np.ndarray) -> np.ndarray:
    """:func:`_rank_biserial` of every row: zeros are the smallest |d|, so the ranks of the nonzero
    differences among themselves are their ranks among all minus the number of zeros."""
    from scipy.stats import rankdata

    ranks = rankdata(np.abs(d), axis=1) - (d == 0).sum(1, keepdims=True)
    plus, minus = (ranks * (d > 0)).sum(1), (ranks * (d < 0)).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (plus - minus) / (plus + minus)


def wilcoxon(x, y, *, n_boot: int = 2000, seed: int = 0, conf: float = 0.95) -> Wilcoxon:
    """Wilcoxon signed-rank test of x - y, computed as R's ``wilcox.test(x, y, paired = TRUE)``."""
    from scipy.stats import rankdata
    from scipy.stats import wilcoxon as sp_wilcoxon

    d = _pairs(x, y)
    nz = d[d != 0]
    n = len(nz)
    if n == 0:
        return Wilcoxon(0, 0.0, math.nan, "none (all differences are zero)", math.nan, math.nan, math.nan)
    ranks = rankdata(np.abs(nz))
    ties, zeros = len(np.unique(np.abs(nz))) < n, len(nz) < len(d)
    exact = n < 50 and not ties and not zeros  # R's rule
    method = "exact" if exact else "normal approximation with continuity correction"
    p = sp_wilcoxon(nz, zero_method="wilcox", correction=not exact, method="exact" if exact else "approx").pvalue
    rng = np.random.default_rng(seed)
    boots = _rank_biserial_rows(d[rng.integers(0, len(d), size=(n_boot, len(d)))])
    boots = boots[np.isfinite(boots)]
    a = (1 - conf) / 2
    lo, hi = (np.quantile(boots, [a, 1 - a]) if len(boots) else (math.nan, math.nan))
    degenerate = bool(len(boots)) and float(np.ptp(boots)) == 0.0  # e.g. every difference positive: r_rb = 1
    if degenerate:
        lo = hi = math.nan
    return Wilcoxon(n, float(ranks[nz > 0].sum()), float(p), method, _rank_biserial(nz), float(lo), float(hi),
                    degenerate)


def tost_paired(x, y, margin: float, alpha: float = 0.05) -> TOST:
    """Equivalence of x and y within +-margin (TOST) and the non-inferiority test (upper side)."""
    from statsmodels.stats.weightstats import DescrStatsW, ttost_paired

    if not margin > 0:
        raise ValueError(f"the equivalence margin must be positive, got {margin}")
    d = _pairs(x, y)
    n = len(d)
    if n < 2 or np.std(d) == 0:
        nan = math.nan
        return TOST(n, margin, float(d.mean()) if n else nan, nan, nan, nan, nan, max(n - 1, 0), nan, nan, nan,
                    alpha, False, False)
    p, (t1, p1, _), (t2, p2, _) = ttost_paired(d, np.zeros_like(d), -margin, margin)
    lo, hi = DescrStatsW(d).tconfint_mean(alpha=2 * alpha)
    # the minimum-effect test on the estimate's side: H0 mean <= +margin (p = 1 - p_upper), or
    # H0 mean >= -margin (p = 1 - p_lower); it rejects exactly when the 90% CI lies beyond the margin
    above = float(d.mean()) >= 0
    p_me = float(1 - p2) if above else float(1 - p1)
    verdict, side = tost_verdict(float(lo), float(hi), margin)
    return TOST(n, margin, float(d.mean()), float(t1), float(p1), float(t2), float(p2), n - 1, float(p), float(lo),
                float(hi), alpha, bool(p < alpha), bool(p2 < alpha), p_me, verdict, side)


def tost_verdict(ci_low: float, ci_high: float, margin: float) -> tuple[str, str]:
    """(verdict, side) from the 1 - 2 alpha CI: "equivalent" (inside +-margin), "not equivalent"
    (wholly above +margin or below -margin: side "above" or "below"), else "undecided"."""
    if not (math.isfinite(ci_low) and math.isfinite(ci_high)):
        return "undecided", ""
    if -margin < ci_low and ci_high < margin:
        return "equivalent", ""
    if ci_low > margin:
        return "not equivalent", "above"
    if ci_high < -margin:
        return "not equivalent", "below"
    return "undecided", ""


def holm(pvalues) -> list[float]:
    """Holm-adjusted p-values (NaNs stay NaN and are not counted)."""
    from statsmodels.stats.multitest import multipletests

    p = np.asarray(pvalues, float)
    out = np.full_like(p, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        out[ok] = multipletests(p[ok], method="holm")[1]
    return out.tolist()


#: (adjusted column, raw column): each test whose p-values Holm adjusts within a family.
HOLM_COLUMNS = (("t_p_holm", "t_p"), ("w_p_holm", "w_p"), ("tost_p_holm", "tost_p"),
                ("noninferiority_p_holm", "tost_p_upper"), ("min_effect_p_holm", "tost_p_min_effect"))

#: The three contrasts of the study, each a paired comparison over participants.
CONTRASTS = {
    "first": "detection vs ambiguity, first viewing",
    "repeated": "detection vs ambiguity, repeated viewing",
    "repeated - first": "change of (detection - ambiguity) from the first to the repeated viewing",
}


def contrast_pairs(participants) -> dict[str, tuple[np.ndarray, np.ndarray, list[str]]]:
    """For each contrast, (x, y, participant ids) from :func:`analysis.scoring.table.participant_table`."""
    out = {}
    wide = participants.pivot(index="participant", columns="phase", values=["detection", "ambiguity", "difference"])
    for phase in ("first", "repeated"):
        if ("detection", phase) in wide:
            w = wide[[("detection", phase), ("ambiguity", phase)]].dropna()
            out[phase] = (w.iloc[:, 0].to_numpy(), w.iloc[:, 1].to_numpy(), list(w.index))
    if ("difference", "first") in wide and ("difference", "repeated") in wide:
        w = wide[[("difference", "repeated"), ("difference", "first")]].dropna()
        out["repeated - first"] = (w.iloc[:, 0].to_numpy(), w.iloc[:, 1].to_numpy(), list(w.index))
    return out


def compare(participants, *, margin: float, alpha: float = 0.05, seed: int = 0, n_boot: int = 2000):
    """Every test for every contrast, one tidy row each, with Holm-adjusted p-values per test family.

    Columns: contrast, description, n, mean_x, mean_y, then the fields of :class:`TTest` (``t_``),
    :class:`Wilcoxon` (``w_``) and :class:`TOST` (``tost_``), and p_holm for t, Wilcoxon, TOST and
    non-inferiority."""
    import pandas as pd

    rows = []
    for name, (x, y, ids) in contrast_pairs(participants).items():
        row = {"contrast": name, "description": CONTRASTS[name], "n": len(ids), "mean_x": float(np.mean(x)),
               "mean_y": float(np.mean(y))}
        if len(ids) >= 2:
            row |= {f"t_{k}": v for k, v in asdict(paired_t(x, y)).items()}
            row |= {f"w_{k}": v for k, v in asdict(wilcoxon(x, y, seed=seed, n_boot=n_boot)).items()}
            row |= {f"tost_{k}": v for k, v in asdict(tost_paired(x, y, margin, alpha)).items()}
        rows.append(row)
    t = pd.DataFrame(rows)
    for col, src in HOLM_COLUMNS:
        t[col] = holm(t[src]) if src in t else np.nan
    return t


def compare_conditions(cond_participants, *, margin: float, alpha: float = 0.05, seed: int = 0,
                       n_boot: int = 2000):
    """Each condition's detection against the ambiguity (:func:`compare`'s contrasts, on
    :func:`analysis.scoring.table.condition_participant_table` rows of that condition), one row per
    condition x contrast with a ``condition`` column; Holm over the whole family (every condition
    and contrast) for each test. With one condition the numbers are :func:`compare`'s."""
    import pandas as pd

    parts = []
    for cond, t in cond_participants.groupby("condition", sort=False):
        c = compare(t[["participant", "phase", "detection", "ambiguity", "difference"]], margin=margin, alpha=alpha,
                    seed=seed, n_boot=n_boot)
        parts.append(c.assign(condition=cond))
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    for col, src in HOLM_COLUMNS:
        if src in out:
            out[col] = holm(out[src])
    return out[["condition", *[c for c in out.columns if c != "condition"]]] if len(out) else out


def condition_pairs(cond_participants, *, seed: int = 0, n_boot: int = 2000):
    """Every pair of conditions, per phase: paired t and Wilcoxon on the participants' detection
    rates (x = the first condition of the pair in the study's order), Holm over all pairs and
    phases for each test."""
    import pandas as pd

    order = list(dict.fromkeys(cond_participants["condition"]))
    wide = cond_participants.pivot_table(index="participant", columns=["phase", "condition"], values="detection")
    rows = []
    for phase in ("first", "repeated"):
        for i, a in enumerate(order):
            for b in order[i + 1:]:
                if (phase, a) not in wide or (phase, b) not in wide:
                    continue
                w = wide[[(phase, a), (phase, b)]].dropna()
                x, y = w.iloc[:, 0].to_numpy(), w.iloc[:, 1].to_numpy()
                row = {"phase": phase, "condition_x": a, "condition_y": b, "n": len(w),
                       "mean_x": float(np.mean(x)) if len(x) else np.nan,
                       "mean_y": float(np.mean(y)) if len(y) else np.nan}
                if len(w) >= 2:
                    row |= {f"t_{k}": v for k, v in asdict(paired_t(x, y)).items()}
                    row |= {f"w_{k}": v for k, v in asdict(wilcoxon(x, y, seed=seed, n_boot=n_boot)).items()}
                rows.append(row)
    out = pd.DataFrame(rows)
    for col, src in (("t_p_holm", "t_p"), ("w_p_holm", "w_p")):
        if src in out:
            out[col] = holm(out[src])
    return out


def condition_summary(cond_participants, level: float = 0.95):
    """Per condition x phase: participants, mean detection with its t-based CI over participants,
    mean ambiguity (the report's per-condition table and figure)."""
    import pandas as pd
    from scipy import stats as st

    rows = []
    for (cond, phase), t in cond_participants.groupby(["condition", "phase"], sort=False):
        x = t["detection"].dropna().to_numpy()
        n = len(x)
        half = st.t.ppf(0.5 + level / 2, n - 1) * x.std(ddof=1) / np.sqrt(n) if n >= 2 else np.nan
        m = float(x.mean()) if n else np.nan
        rows.append({"condition": cond, "phase": phase, "n": n, "detection": m, "ci_low": m - half,
                     "ci_high": m + half, "ambiguity": float(t["ambiguity"].mean())})
    return pd.DataFrame(rows, columns=["condition", "phase", "n", "detection", "ci_low", "ci_high", "ambiguity"])
