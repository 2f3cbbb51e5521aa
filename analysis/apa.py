"""Results in APA style (7th edition): statistics to two decimals, p to three without the leading
zero ("p = .024", "p < .001"), CIs in brackets, degrees of freedom in parentheses."""

from __future__ import annotations

import math


def num(x: float, digits: int = 2) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}".replace("-", "\u2212")


def p(x: float) -> str:
    """'p = .240', 'p < .001' (p cannot be 1.000 or 0.000 in APA style)."""
    if x is None or not math.isfinite(x):
        return "p = n/a"
    if x < 0.001:
        return "p < .001"
    s = f"{x:.3f}"
    return "p > .999" if s == "1.000" else f"p = {s[1:] if s.startswith('0') else s}"


def ci(lo: float, hi: float, level: int = 95, digits: int = 2) -> str:
    return f"{level}% CI [{num(lo, digits)}, {num(hi, digits)}]"


def t_test(r: dict) -> str:
    """From a :func:`analysis.stats.compare` row: 't(23) = 1.20, p = .240, d_z = 0.25, 95% CI [...]'."""
    return (f"t({r['t_df']}) = {num(r['t_t'])}, {p(r['t_p'])} (Holm: {p(r['t_p_holm'])}), "
            f"M_diff = {num(r['t_mean_diff'], 3)}, {ci(r['t_ci_low'], r['t_ci_high'], digits=3)}, "
            f"d_z = {num(r['t_dz'])}, {ci(r['t_dz_ci_low'], r['t_dz_ci_high'])}")


def wilcoxon(r: dict) -> str:
    return (f"V = {num(r['w_V'], 1)}, {p(r['w_p'])} (Holm: {p(r['w_p_holm'])}), "
            f"r_rb = {num(r['w_rank_biserial'])}, {ci(r['w_rb_ci_low'], r['w_rb_ci_high'])}")


def tost(r: dict) -> str:
    m = r["tost_margin"]
    verdict = "equivalent" if r["tost_equivalent"] else "equivalence not shown"
    return (f"TOST with bounds [{num(-m, 3)}, {num(m, 3)}]: lower t({r['tost_df']}) = {num(r['tost_t_lower'])}, "
            f"{p(r['tost_p_lower'])}; upper t({r['tost_df']}) = {num(r['tost_t_upper'])}, {p(r['tost_p_upper'])}; "
            f"90% CI [{num(r['tost_ci90_low'], 3)}, {num(r['tost_ci90_high'], 3)}] ({verdict}; Holm: "
            f"{p(r['tost_p_holm'])}). Non-inferiority (H0: difference >= {num(m, 3)}): {p(r['tost_p_upper'])} "
            f"(Holm: {p(r['noninferiority_p_holm'])}), {'rejected' if r['tost_noninferior'] else 'not rejected'}")


def sentences(tests, bootstrap, mixed=None) -> list[str]:
    """The report's results in sentences: per contrast the paired t, Wilcoxon and TOST results
    (rows of :func:`analysis.stats.compare`), per bootstrap row its CI, per fixed effect of the
    mixed model (an :class:`analysis.mixed.MixedResult`, or None) its estimate."""
    out = []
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
        out.append(f"{what}: paired t test, {t_test(r)}; Wilcoxon signed-rank test, {wilcoxon(r)}; {tost(r)}.")
    for r in bootstrap.to_dict(orient="records"):
        out.append(f"Cluster bootstrap ({r['resampled']}, {r['n_boot']} resamples, seed {r['seed']}): "
                   f"detection - ambiguity, {r['statistic']}: {num(r['estimate'], 3)}, "
                   f"{ci(r['ci_low'], r['ci_high'], digits=3)}.")
    if mixed is not None:
        for f in mixed.fixed.to_dict(orient="records"):
            if f["term"].startswith("intercept"):
                continue
            rand = (f"by-participant random slopes for {', '.join(mixed.slopes)}" if mixed.slopes
                    else "random intercepts only") + (" after a fallback" if mixed.fallback else "")
            out.append(f"Mixed model ({mixed.method}, crossed random intercepts for participant and clip, {rand}, "
                       f"{mixed.n_obs} observations): {f['term']}, b = {num(f['coef'], 3)}, SE = "
                       f"{num(f['se'], 3)}, z = {num(f['z'])}, {p(f['p'])}, "
                       f"{ci(f['ci_low'], f['ci_high'], digits=3)}.")
    return out


def condition_sentences(cond_tests, pairs) -> list[str]:
    """Per condition and phase its detection against the ambiguity (rows of
    :func:`analysis.stats.compare_conditions`), per pair of conditions their detection rates
    compared (rows of :func:`analysis.stats.condition_pairs`)."""
    out = []
    for r in cond_tests.to_dict(orient="records"):
        if r["contrast"] not in ("first", "repeated"):
            continue
        if not isinstance(r.get("t_t"), float) or math.isnan(r["t_t"]):
            out.append(f"Condition {r['condition']}, {r['contrast']} viewing: fewer than 2 participants.")
            continue
        out.append(f"Condition {r['condition']}, {r['contrast']} viewing: detection M = {num(r['mean_x'], 3)} "
                   f"against ambiguity M = {num(r['mean_y'], 3)} (n = {r['n']}), {t_test(r)}; {wilcoxon(r)}.")
    for r in pairs.to_dict(orient="records"):
        if not isinstance(r.get("t_t"), float) or math.isnan(r["t_t"]):
            continue
        out.append(f"{r['condition_x']} vs {r['condition_y']}, {r['phase']} viewing: detection M = "
                   f"{num(r['mean_x'], 3)} vs {num(r['mean_y'], 3)} (n = {r['n']}), {t_test(r)}; {wilcoxon(r)}.")
    return out
