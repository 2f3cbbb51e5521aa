"""Results in APA style (7th edition): statistics to two decimals, p to three without the leading
zero ("p = .024", "p < .001"), CIs in brackets, degrees of freedom in parentheses."""

from __future__ import annotations

import math


def num(x: float, digits: int = 2) -> str:
    """``x`` to ``digits`` decimals with a true minus sign; an exact 0 as "0", and a value too
    small for the decimals in scientific notation (never "0.000" for what is not 0)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    s = f"{x:.{digits}f}"
    if x == 0:
        s = "0"
    elif float(s) == 0:
        s = f"{x:.1e}"
    return s.replace("-", "\u2212")


def p(x: float) -> str:
    """'p = .240', 'p < .001' (p cannot be 1.000 or 0.000 in APA style)."""
    if x is None or not math.isfinite(x):
        return "p = n/a"
    if x < 0.001:
        return "p < .001"
    s = f"{x:.3f}"
    return "p > .999" if s == "1.000" else f"p = {s[1:] if s.startswith('0') else s}"


def sig(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, below 0.001 in scientific notation (a variance of
    0.00012 is "1.20e−04", never "0.000..."); an exact 0 as "0"."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    s = f"{x:.{digits - 1}e}" if abs(x) < 0.001 else f"{x:.{digits}g}"
    return s.replace("-", "\u2212")


def odds(log_odds: float) -> str:
    """An odds ratio from log odds; beyond what a float holds (a separated cell) "> 1e300" or
    "< 1e-300"."""
    if log_odds is None or math.isnan(log_odds):
        return "n/a"
    if abs(log_odds) > 690:
        return "> 1e300" if log_odds > 0 else "< 1e\u2212300"
    return num(math.exp(log_odds))


def p_value(x: float) -> str:
    """A table cell: '.240', '< .001', '> .999' (APA: no leading zero; empty when there is no p)."""
    return "" if x is None or not math.isfinite(x) else p(x)[2:].replace("= ", "")


def ci(lo: float, hi: float, level: int = 95, digits: int = 2) -> str:
    return f"{level}% CI [{num(lo, digits)}, {num(hi, digits)}]"


def t_test(r: dict, family: str = "") -> str:
    """From a :func:`analysis.stats.compare` row: 't(23) = 1.20, p = .240 (Holm over FAMILY: ...),
    d_z = 0.25, 95% CI [...]'."""
    return (f"t({r['t_df']}) = {num(r['t_t'])}, {p(r['t_p'])} ({_holm(family)}: {p(r['t_p_holm'])}), "
            f"M_diff = {num(r['t_mean_diff'], 3)}, {ci(r['t_ci_low'], r['t_ci_high'], digits=3)}, "
            f"d_z = {num(r['t_dz'])}, {ci(r['t_dz_ci_low'], r['t_dz_ci_high'])}")


def _holm(family: str) -> str:
    return f"Holm over {family}" if family else "Holm"


def wilcoxon(r: dict, family: str = "") -> str:
    if r.get("w_rb_ci_degenerate"):
        interval = (f"no bootstrap CI (every resample gave r_rb = {num(r['w_rank_biserial'])}: all differences "
                    "have one sign)")
    else:
        interval = ci(r["w_rb_ci_low"], r["w_rb_ci_high"])
    return (f"V = {num(r['w_V'], 1)}, {p(r['w_p'])} ({_holm(family)}: {p(r['w_p_holm'])}), "
            f"r_rb = {num(r['w_rank_biserial'])}, {interval}")


#: The TOST's verdict in words, by its verdict and side (:func:`analysis.stats.tost_verdict`).
VERDICT_WORDS = {("equivalent", ""): "equivalent (the 90% CI lies within the margin)",
                 ("not equivalent", "above"): "not equivalent: detection exceeds the margin (the 90% CI lies above it)",
                 ("not equivalent", "below"): "not equivalent: detection falls below the margin (the 90% CI lies "
                                              "below it)",
                 ("undecided", ""): "undecided (the 90% CI overlaps the margin)"}


def verdict(r: dict) -> str:
    """The TOST verdict of a row in words (:data:`VERDICT_WORDS`)."""
    return VERDICT_WORDS.get((r.get("tost_verdict", "undecided"), r.get("tost_side", "")), "undecided")


def tost(r: dict, family: str = "") -> str:
    """The equivalence test in words that match its CI: the verdict, the CI, then the test that
    decides it (TOST when equivalent or undecided; the minimum-effect test when the CI lies beyond
    the margin), with its Holm-adjusted p."""
    m, df = r["tost_margin"], r["tost_df"]
    bounds = f"[{num(-m, 3)}, {num(m, 3)}]"
    ci90 = f"90% CI [{num(r['tost_ci90_low'], 3)}, {num(r['tost_ci90_high'], 3)}]"
    head = f"Equivalence (bounds {bounds}): {verdict(r)}, {ci90}"
    if r.get("tost_verdict") == "not equivalent":
        above = r.get("tost_side") == "above"
        t = r["tost_t_upper"] if above else r["tost_t_lower"]
        h0 = f"difference <= {num(m, 3)}" if above else f"difference >= {num(-m, 3)}"
        return (f"{head}; minimum-effect test (H0: {h0}), t({df}) = {num(t)}, {p(r['tost_p_min_effect'])} "
                f"({_holm(family)}: {p(r['min_effect_p_holm'])})")
    return (f"{head}; TOST, the larger of two one-sided tests: t_lower({df}) = {num(r['tost_t_lower'])}, "
            f"t_upper({df}) = {num(r['tost_t_upper'])}, {p(r['tost_p'])} ({_holm(family)}: {p(r['tost_p_holm'])})")


def sentences(tests, bootstrap, mixed=None, glmm=None, lrt=None, *, pooled=(), robust: bool = True) -> list[str]:
    """The report's results in sentences: per contrast the paired t, Wilcoxon and TOST results
    (rows of :func:`analysis.stats.compare`), per bootstrap row its CI, per fixed effect of each
    mixed model (:class:`analysis.models.mixed.MixedResult`, or None) its estimate, per likelihood-ratio
    test (:func:`analysis.models.lrt.likelihood_ratio_tests`) its result. ``pooled``: the conditions
    whose predicted intervals the pooled tests pool (two or more are named in each sentence);
    ``robust``: the GLMM's coefficients are tested with their cluster-robust standard errors."""
    out = []
    scope = (f"All predicted intervals, pooled over {_names(pooled)}: " if len(pooled) > 1 else "")
    for r in tests.to_dict(orient="records"):
        if not isinstance(r.get("t_t"), float) or math.isnan(r["t_t"]):
            out.append(f"{r['description'].capitalize()}: fewer than 2 participants.")
            continue
        if r["contrast"] == "repeated - first":
            what = (f"From the first to the repeated viewing, detection - ambiguity changed by "
                    f"M = {num(r['t_mean_diff'], 3)} (n = {r['n']})")
        else:
            what = (f"In the {r['contrast']} viewing, detection (M = {num(r['mean_x'], 3)}) vs ambiguity "
                    f"(M = {num(r['mean_y'], 3)}), n = {r['n']}")
        fam = f"the {len(tests)} pooled contrasts"
        out.append(f"{scope}{what}: paired t test, {t_test(r, fam)}; Wilcoxon signed-rank test, "
                   f"{wilcoxon(r, fam)}; {tost(r, fam)}.")
    for r in bootstrap.to_dict(orient="records"):
        out.append(f"{scope}Cluster bootstrap ({r['resampled']}, {r['n_boot']} resamples, seed {r['seed']}): "
                   f"detection - ambiguity, {r['statistic']}: {num(r['estimate'], 3)}, "
                   f"{ci(r['ci_low'], r['ci_high'], digits=3)}.")
    for model in (mixed, glmm):
        if model is not None:
            out += model_sentences(model, robust=robust and model is glmm)
    if lrt is not None:
        out += lrt_sentences(lrt)
    return out


def _names(names) -> str:
    names = [str(n) for n in names]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def model_sentences(m, robust: bool = False) -> list[str]:
    """A study model (:class:`analysis.models.mixed.MixedResult`): one sentence saying what it is, then
    one per fixed effect but the intercept; with ``robust`` (a GLMM with cluster-robust standard
    errors) each coefficient's test and CI are the robust ones, t on participants - 1 df."""
    binomial = m.family == "binomial"
    rand = (f"by-participant random slopes for {', '.join(m.slopes)}" if m.slopes
            else "random intercepts only") + (" after a fallback" if m.fallback else "")
    name = "The binomial GLMM of marked segments (the primary model)" if binomial else \
        "The linear mixed model of the rates"
    singular = f"; a singular fit: {', '.join(m.singular)} at 0" if m.singular else ""
    out = [f"{name}: {m.method}, crossed random intercepts for participant and item, {rand}{singular}, "
           f"{m.n_obs} observations" + ("; coefficients in log odds, with odds ratios (OR)." if binomial else
                                         "; coefficients in rate units.")]
    robust = robust and binomial and "se_robust" in m.fixed
    if robust:
        out[0] = out[0][:-1] + (f"; tests and CIs use cluster-robust (CR1) standard errors by participant, "
                                f"t on {m.clusters - 1} df.")
    for f in m.fixed.to_dict(orient="records"):
        if f["term"].startswith("intercept"):
            continue
        sfx = "_robust" if robust else ""
        lo, hi = f["ci_low" + sfx], f["ci_high" + sfx]
        ratio = (f", OR = {odds(f['coef'])}, 95% CI of the OR [{odds(lo)}, {odds(hi)}]" if binomial
                 else f", {ci(lo, hi, digits=3)}")
        test = (f"robust SE = {num(f['se_robust'], 3)}, t({f['df_robust']}) = {num(f['t_robust'])}, "
                f"{p(f['p_robust'])}" if robust else f"SE = {num(f['se'], 3)}, z = {num(f['z'])}, {p(f['p'])}")
        out.append(f"{'GLMM' if binomial else 'LMM'}, {f['term']}: b = {num(f['coef'], 3)}, {test}{ratio}.")
    return out


def lrt_sentences(lrt) -> list[str]:
    """Each likelihood-ratio test (rows of :func:`analysis.models.lrt.likelihood_ratio_tests`)."""
    out = []
    for r in lrt.to_dict(orient="records"):
        if r.get("note"):
            out.append(f"Likelihood-ratio test ({r['model']}), {r['term']} (H0: {r['hypothesis']}): {r['note']}.")
            continue
        boundary = r["reference"].startswith("chi-bar")
        ref = (f"chi-bar-squared mixture of χ²(0..{r['df']}) for variances on their boundary; "
               f"naive χ²({r['df']}) {p(r['p_naive'])}" if boundary else "")
        pb = (f"; parametric bootstrap ({int(r['pb_sims'])} simulations) {p(r['p_pb'])}"
              if r.get("pb_sims") and not math.isnan(r.get("p_pb", math.nan)) else "")
        out.append(f"Likelihood-ratio test ({r['model']}), {r['term']} (H0: {r['hypothesis']}): "
                   f"χ²({r['df']}) = {num(r['lr'])}, {p(r['p'])}" + (f" ({ref})" if ref else "") + pb
                   + f"; AIC {num(r['aic_full'], 1)} against {num(r['aic_reduced'], 1)} without it.")
    return out


def condition_sentences(cond_tests, pairs) -> list[str]:
    """Per condition and phase its detection against the ambiguity with its equivalence test (rows
    of :func:`analysis.stats.compare_conditions`), per pair of conditions their detection rates
    compared (rows of :func:`analysis.stats.condition_pairs`); each Holm family named."""
    out = []
    fam = f"the {len(cond_tests)} condition x contrast tests"
    for r in cond_tests.to_dict(orient="records"):
        if r["contrast"] not in ("first", "repeated"):
            continue
        if not isinstance(r.get("t_t"), float) or math.isnan(r["t_t"]):
            out.append(f"Condition {r['condition']}, {r['contrast']} viewing: fewer than 2 participants.")
            continue
        out.append(f"Condition {r['condition']}, {r['contrast']} viewing: detection M = {num(r['mean_x'], 3)} "
                   f"against ambiguity M = {num(r['mean_y'], 3)} (n = {r['n']}), {t_test(r, fam)}; "
                   f"{wilcoxon(r, fam)}; {tost(r, fam)}.")
    pfam = f"the {len(pairs)} pair x viewing tests"
    for r in pairs.to_dict(orient="records"):
        if not isinstance(r.get("t_t"), float) or math.isnan(r["t_t"]):
            continue
        out.append(f"{r['condition_x']} vs {r['condition_y']}, {r['phase']} viewing: detection M = "
                   f"{num(r['mean_x'], 3)} vs {num(r['mean_y'], 3)} (n = {r['n']}), {t_test(r, pfam)}; "
                   f"{wilcoxon(r, pfam)}.")
    return out
