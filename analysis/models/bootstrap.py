"""Cluster bootstrap CIs of detection - ambiguity, resampling participants, or participants and
clips (items) independently (the two-way bootstrap for crossed designs; Field & Welsh 2007).

In each resample, participant p's pooled rates are ``sum_c v_c |P ∩ U|_pc / sum_c v_c |P|_pc``
(likewise ambiguity), with ``v_c`` how often item c was drawn (all 1 when only participants are
resampled); the statistic is the mean over drawn participants (with their multiplicity) of
detection - ambiguity, per phase, and of its change from the first to the repeated viewing.
Percentile intervals; every resample is drawn from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import numpy as np

STATISTICS = ("first", "repeated", "repeated - first")


def _matrices(scores, phase, participants, items):
    t = scores[(scores["excluded"] == "") & (scores["phase"] == phase)]
    out = []
    for col in ("predicted_marked_s", "predicted_s", "captured_marked_s", "captured_s"):
        m = t.pivot_table(index="participant", columns="item", values=col, aggfunc="sum")
        out.append(m.reindex(index=participants, columns=items).fillna(0.0).to_numpy())
    return out


def _diff(v, pm, p, cm, c):
    """(B, participants) detection - ambiguity for item weights v (B, items)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return (v @ pm.T) / (v @ p.T) - (v @ cm.T) / (v @ c.T)


def cluster_bootstrap(scores, *, by: str = "participant", n_boot: int = 2000, seed: int = 0, conf: float = 0.95,
                      alpha: float = 0.05):
    """A DataFrame: statistic, estimate, ci_low, ci_high (``conf``), ci90_low, ci90_high (the 1 - 2
    ``alpha`` interval an equivalence verdict reads, as the TOST's), resampled ("participants" or
    "participants and clips"), n_boot, seed (statistics of phases without data are left out).
    ``by`` is "participant" or "participant+item"."""
    import pandas as pd

    if by not in ("participant", "participant+item"):
        raise ValueError(f"by must be 'participant' or 'participant+item', not {by!r}")
    t = scores[scores["excluded"] == ""]
    participants, items = sorted(t["participant"].unique()), sorted(t["item"].unique())
    n_p, n_i = len(participants), len(items)
    rng = np.random.default_rng(seed)
    w = rng.multinomial(n_p, np.full(n_p, 1 / n_p), size=n_boot).astype(float)
    v = (rng.multinomial(n_i, np.full(n_i, 1 / n_i), size=n_boot).astype(float) if by == "participant+item"
         else np.ones((n_boot, n_i)))
    ones = np.ones((1, n_i))
    diffs, point = {}, {}
    present = [ph for ph in ("first", "repeated") if (t["phase"] == ph).any()]
    for phase in present:
        mats = _matrices(scores, phase, participants, items)
        diffs[phase], point[phase] = _diff(v, *mats), _diff(ones, *mats)[0]
    if len(present) == 2:
        diffs["repeated - first"] = diffs["repeated"] - diffs["first"]
        point["repeated - first"] = point["repeated"] - point["first"]
    a = (1 - conf) / 2
    rows = []
    for name in (n for n in STATISTICS if n in diffs):
        d, d0 = diffs[name], point[name]
        ok = np.isfinite(d)
        with np.errstate(invalid="ignore", divide="ignore"):  # a resample may draw nobody with data
            stat = (np.where(ok, d, 0) * w).sum(1) / (ok * w).sum(1)
        stat = stat[np.isfinite(stat)]
        est = float(np.nanmean(d0)) if np.isfinite(d0).any() else np.nan
        lo, hi, lo90, hi90 = np.quantile(stat, [a, 1 - a, alpha, 1 - alpha]) if len(stat) else (np.nan,) * 4
        rows.append({"statistic": name, "estimate": est, "ci_low": float(lo), "ci_high": float(hi),
                     "ci90_low": float(lo90), "ci90_high": float(hi90),
                     "resampled": "participants" if by == "participant" else "participants and clips",
                     "n_boot": n_boot, "seed": seed})
    return pd.DataFrame(rows)


def condition_bootstrap(cond_scores, scores, conditions, *, n_boot: int = 2000, seed: int = 0,
                        conf: float = 0.95, alpha: float = 0.05):
    """:func:`cluster_bootstrap` (both resampling schemes) of each condition's detection (P = its
    intervals) - ambiguity, on the viewings that show that condition, with a ``condition`` column."""
    import pandas as pd

    keys = ["participant", "stimulus", "phase"]
    base = scores[scores["excluded"] == ""][[*keys, "item", "captured_marked_s", "captured_s", "excluded"]]
    parts = []
    for cond in conditions:
        mine = cond_scores[cond_scores["condition"] == cond][[*keys, "predicted_marked_s", "predicted_s"]]
        table = base.merge(mine, on=keys, how="inner")
        if table.empty:
            continue
        for by in ("participant", "participant+item"):
            parts.append(cluster_bootstrap(table, by=by, n_boot=n_boot, seed=seed, conf=conf, alpha=alpha)
                         .assign(condition=cond))
    if not parts:
        return pd.DataFrame()
    out = pd.concat(parts, ignore_index=True)
    return out[["condition", *[c for c in out.columns if c != "condition"]]]
