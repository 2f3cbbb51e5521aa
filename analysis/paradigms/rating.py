"""Ratings (MOS). Responses: one row per trial with ``participant``, ``item``, ``condition`` and
``score`` (ACR 1-5, or 0-100 on the slider).

Mean opinion scores are taken over participants (each participant's mean per condition first), so
their CIs are over the people sampled, not over ratings that share a rater. The models of the scores:
a linear mixed model (``score ~ condition + (1 | participant) + (1 | item)``, REML,
:mod:`analysis.lmm`), which treats ACR scores as interval data, as ITU-T P.800's MOS does; and for
the ACR scale, which is ordinal, beside it the cumulative link mixed model of the same design
(:mod:`analysis.clmm`, as R's ``ordinal::clmm``), which assumes only the categories' order: its
coefficients are log odds of a higher rating.
"""

from __future__ import annotations

import itertools

import numpy as np

COLUMNS = ("participant", "item", "condition", "score")


def check(ratings) -> None:
    missing = [c for c in COLUMNS if c not in ratings.columns]
    if missing:
        raise ValueError(f"ratings need the columns {', '.join(COLUMNS)}; missing {', '.join(missing)}")
    s = ratings["score"].to_numpy(float)
    if not np.isfinite(s).all():
        raise ValueError("a score is missing or not a finite number")


def participant_means(ratings):
    """One row per participant x condition: the participant's mean score."""
    check(ratings)
    return ratings.groupby(["participant", "condition"], observed=True, as_index=False)["score"].mean()


def mos(ratings, conditions: list[str], *, conf: float = 0.95):
    """Per condition: ``participants``, ``ratings``, ``mos`` (the mean of participants' means),
    ``sd`` (of those means) and the t-based CI."""
    import pandas as pd
    from scipy.stats import t as t_dist

    means = participant_means(ratings)
    rows = []
    for c in conditions:
        m = means.loc[means["condition"] == c, "score"].to_numpy(float)
        n = len(m)
        sd = float(np.std(m, ddof=1)) if n > 1 else np.nan
        half = float(t_dist.ppf(0.5 + conf / 2, n - 1) * sd / np.sqrt(n)) if n > 1 else np.nan
        mean = float(m.mean()) if n else np.nan
        rows.append({"condition": c, "participants": n, "ratings": int((ratings["condition"] == c).sum()),
                     "mos": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half})
    return pd.DataFrame(rows)


def contrasts(ratings, conditions: list[str], *, seed: int = 0, n_boot: int = 2000):
    """Every pair of conditions over the participants who rated both: the paired t test (mean
    difference, its CI, d_z) and the Wilcoxon signed-rank test, each Holm-adjusted over the pairs."""
    import pandas as pd

    from ..stats import holm, paired_t, wilcoxon

    wide = participant_means(ratings).pivot(index="participant", columns="condition", values="score")
    rows = []
    for x, y in itertools.combinations(conditions, 2):
        if x not in wide or y not in wide:
            continue
        both = wide[[x, y]].dropna()
        row = {"condition_x": x, "condition_y": y, "n": len(both)}
        if len(both) >= 2:
            t = paired_t(both[x], both[y])
            w = wilcoxon(both[x], both[y], seed=seed, n_boot=n_boot)
            row.update(mean_diff=t.mean_diff, ci_low=t.ci_low, ci_high=t.ci_high, t=t.t, df=t.df, t_p=t.p, dz=t.dz,
                       wilcoxon_p=w.p)
        rows.append(row)
    out = pd.DataFrame(rows)
    for col in ("t_p", "wilcoxon_p"):
        if col in out:
            out[f"{col}_holm"] = holm(out[col])
    return out


def rating_lmm(ratings, conditions: list[str]):
    """The linear mixed model of the module docstring: (fit, coefficient names); the first condition
    is the reference."""
    from ..lmm import fit_reml

    check(ratings)
    others = conditions[1:]
    X = np.column_stack([np.ones(len(ratings))] + [(ratings["condition"] == c).to_numpy(float) for c in others])
    terms = {"participant": (ratings["participant"].astype("category").cat.codes.to_numpy(), None),
             "item": (ratings["item"].astype("category").cat.codes.to_numpy(), None)}
    names = [f"intercept ({conditions[0]})", *(f"{c} - {conditions[0]}" for c in others)]
    return fit_reml(ratings["score"].to_numpy(float), X, names, terms), names


def rating_clmm(ratings, conditions: list[str]):
    """The cumulative link mixed model of whole-number ratings (module docstring): its fit
    (:class:`analysis.clmm.ClmmFit`); the first condition is the reference. Only the categories
    used enter (a 1-5 scale of which 1 was never given is modelled as 2-5)."""
    from ..clmm import fit_clmm

    check(ratings)
    score = ratings["score"].to_numpy(float)
    if not np.all(score == np.round(score)):
        raise ValueError("the cumulative link model needs whole-number ratings (an ACR scale)")
    levels = np.unique(score)
    y = np.searchsorted(levels, score)
    others = conditions[1:]
    X = np.column_stack([(ratings["condition"] == c).to_numpy(float) for c in others])
    terms = {"participant": (ratings["participant"].astype("category").cat.codes.to_numpy(), None),
             "item": (ratings["item"].astype("category").cat.codes.to_numpy(), None)}
    return fit_clmm(y, X, [f"{c} - {conditions[0]}" for c in others], terms)
