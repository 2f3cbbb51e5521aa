"""The report's HTML pieces: escaping, a table cell, a table, and the tables' column names.

**One precision rule** for every table: p-values in APA style (``.024``, ``< .001``, never
``0.000``); whole numbers without decimals; any other number with the decimals that give the
largest value of its column three significant digits (0.266 and 0.031 in a column of rates,
24.1 and 3.2 in a column of statistics up to 99, 330 and 24 in a column up to 999), at most three
and at least none. The sentences follow APA's rule: statistics to two decimals, rates and their
differences to three (:mod:`analysis.apa`).

**Column names** are read through :data:`COLUMN_NAMES` (``t_t`` is shown as "t", ``w_V`` as
"Wilcoxon V", ``t_p_holm`` as "t test p (Holm)"); a name not listed is shown with its underscores
as spaces. Every text is escaped, so a table holds no markup of its own.
"""

from __future__ import annotations

import html
import math

from analysis import apa

e = html.escape

COLUMN_NAMES = {
    "n": "n", "t_n": "n (t test)", "mean_x": "mean detection", "mean_y": "mean ambiguity",
    "t_mean_diff": "mean difference", "t_sd_diff": "sd of differences", "t_t": "t", "t_df": "df", "t_p": "t test p",
    "t_p_holm": "t test p (Holm)", "t_ci_low": "95% CI low", "t_ci_high": "95% CI high", "t_dz": "d_z",
    "t_dz_ci_low": "d_z 95% CI low", "t_dz_ci_high": "d_z 95% CI high", "w_n": "n (Wilcoxon)", "w_V": "Wilcoxon V",
    "w_p": "Wilcoxon p", "w_p_holm": "Wilcoxon p (Holm)", "w_method": "Wilcoxon method",
    "w_rank_biserial": "rank-biserial r", "w_rb_ci_low": "r 95% CI low", "w_rb_ci_high": "r 95% CI high",
    "w_rb_ci_degenerate": "r CI degenerate", "tost_n": "n (TOST)", "tost_margin": "margin",
    "tost_mean_diff": "mean difference", "tost_t_lower": "t lower", "tost_p_lower": "p lower",
    "tost_t_upper": "t upper", "tost_p_upper": "p upper", "tost_df": "df (TOST)", "tost_p": "TOST p",
    "tost_ci90_low": "90% CI low", "tost_ci90_high": "90% CI high", "tost_alpha": "alpha",
    "tost_equivalent": "equivalent", "tost_noninferior": "non-inferior", "tost_p_min_effect": "minimum-effect p",
    "tost_verdict": "equivalence", "tost_side": "side", "tost_p_holm": "TOST p (Holm)",
    "noninferiority_p_holm": "non-inferiority p (Holm)", "min_effect_p_holm": "minimum-effect p (Holm)",
    "coef": "b", "se": "SE", "z": "z", "p": "p", "ci_low": "95% CI low", "ci_high": "95% CI high",
    "ci90_low": "90% CI low", "ci90_high": "90% CI high", "se_robust": "SE (cluster-robust)",
    "df_robust": "df (robust)", "t_robust": "t (robust)", "p_robust": "p (robust)",
    "ci_low_robust": "robust 95% CI low", "ci_high_robust": "robust 95% CI high", "lr": "likelihood ratio",
    "p_naive": "p (plain chi-square)", "p_pb": "p (parametric bootstrap)", "pb_sims": "bootstrap simulations",
    "loglik_full": "log-likelihood (full)", "loglik_reduced": "log-likelihood (reduced)", "aic_full": "AIC (full)",
    "aic_reduced": "AIC (reduced)", "bic_full": "BIC (full)", "bic_reduced": "BIC (reduced)",
    "reference": "null distribution", "n_boot": "resamples", "estimate": "estimate", "lag_s": "lag (s)",
    "t_estimate": "t test: difference", "t_ci90_low": "t test: 90% CI low", "t_ci90_high": "t test: 90% CI high",
    "t_verdict": "t test: verdict", "boot_estimate": "bootstrap: difference", "boot_ci90_low": "bootstrap: 90% CI low",
    "boot_ci90_high": "bootstrap: 90% CI high", "boot_verdict": "bootstrap: verdict",
    "boot_excludes_0": "bootstrap: 95% CI excludes 0", "lmm_estimate": "LMM: difference",
    "lmm_ci90_low": "LMM: 90% CI low", "lmm_ci90_high": "LMM: 90% CI high", "lmm_verdict": "LMM: verdict",
    "lmm_p": "LMM p", "glmm_estimate": "GLMM: segment difference", "glmm_ci90_low": "GLMM: 90% CI low",
    "glmm_ci90_high": "GLMM: 90% CI high", "glmm_p": "GLMM p", "agree": "methods agree",
    "lags": "verdict at other lags",
}


def _is_p(column: str) -> bool:
    return column == "p" or column.endswith("_p") or "_p_" in column or column.startswith("p_")


def decimals(values) -> int:
    """The decimals of a column (module docstring): three significant digits of its largest value."""
    xs = [abs(v) for v in values if isinstance(v, float) and math.isfinite(v) and not float(v).is_integer()]
    if not xs:
        return 0
    top = max(xs)
    return int(min(3, max(0, 2 - math.floor(math.log10(top))))) if top > 0 else 3


def cell(x, column: str = "", digits: int = 3) -> str:
    """One table cell: p-values in APA style; whole numbers without decimals; others to ``digits``
    decimals (tiny ones in scientific notation: never "0.000" for what is not 0); missing as
    empty; escaped."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        if _is_p(column):
            return e(apa.p_value(x))
        if x.is_integer() and abs(x) < 1e15:  # counts, rank sums: no decimals to show
            return e(apa.num(x, 0))
        return e(apa.num(x, digits))
    return e(str(x))


def table(df, columns=None, names: dict | None = None, wrap: bool = False) -> str:
    """A DataFrame as an HTML table in a sideways-scrolling box (:func:`cell` formats each value,
    each column to its own decimals; text left-aligned, numbers right-aligned); ``names``: column
    names beside :data:`COLUMN_NAMES`; ``wrap``: long text may wrap."""
    if df is None or len(df) == 0:
        return "<p class='note'>(no rows)</p>"
    cols = [c for c in (columns or list(df.columns)) if c in df.columns]
    shown = COLUMN_NAMES | (names or {})
    head = "".join(f"<th>{e(shown.get(c, str(c).replace('_', ' ')))}</th>" for c in cols)
    digits = {c: decimals([v for v in df[c] if isinstance(v, float)]) for c in cols}

    def td(v, c):
        text = isinstance(v, str) and not v.lstrip("<>= .").replace(".", "", 1).isdigit()
        return f"<td class='s'>{cell(v, c, digits[c])}</td>" if text else f"<td>{cell(v, c, digits[c])}</td>"

    body = "".join("<tr>" + "".join(td(v, c) for c, v in zip(cols, row, strict=True)) + "</tr>"
                   for row in df[cols].itertuples(index=False, name=None))
    kind = "t wrap" if wrap else "t"
    return (f'<div class="scroll"><table class="{kind}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody>'
            '</table></div>')
