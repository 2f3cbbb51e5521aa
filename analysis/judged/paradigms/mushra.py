"""MUSHRA-style ratings. Responses: one row per rated stimulus with ``participant``, ``item``,
``condition`` and ``score`` (0-100); the hidden reference's condition is ``reference``
(captured motion), the anchor's ``anchor``.

Post-screening (ITU-R BS.1534-3, 4.1.2): a participant who rated the hidden reference below
``reference_min`` (90) on more than ``max_failed_share`` (15%) of the items is flagged, and left
out when ``exclude`` (the study's ``exclude_flagged``). Medians come with distribution-free CIs
(binomial order statistics: :func:`scipy.stats.quantile_test`), means with t CIs, both over
participants' per-condition means (medians over participants' medians).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.judged.paradigms import _plugin
from conventions.paradigms import mushra as _spec
from stimuli.bundle.manifest import CAPTURED  # the hidden reference's condition


@dataclass(frozen=True)
class Screening:
    rule: str  # the rule in words, for the report
    flagged: dict[str, float]  # participant -> share of items whose hidden reference scored below the threshold
    excluded: list[str]


def screen(ratings, reference: str, *, reference_min: float = 90.0, max_failed_share: float = 0.15,
           exclude: bool = True) -> Screening:
    ref = ratings[ratings["condition"] == reference]
    if ref.empty:
        raise ValueError(f"no rating of the hidden reference ({reference!r}): the post-screening rule needs it")
    per_item = ref.groupby(["participant", "item"], observed=True)["score"].min()
    failed = (per_item < reference_min).groupby(level="participant").mean()
    flagged = {str(p): float(s) for p, s in failed.items() if s > max_failed_share}
    rule = (f"a participant who rated the hidden reference ({reference}) below {reference_min:g} on more than "
            f"{max_failed_share:.0%} of the items is {'excluded' if exclude else 'flagged (kept)'} (ITU-R BS.1534-3)")
    return Screening(rule, flagged, sorted(flagged) if exclude else [])


def summary(ratings, conditions: list[str], screening: Screening | None = None, *, conf: float = 0.95):
    """Per condition over the participants kept: ``participants``, ``median`` with its CI,
    ``mean`` with its t CI."""
    import pandas as pd
    from scipy.stats import quantile_test
    from scipy.stats import t as t_dist

    kept = ratings[~ratings["participant"].isin(screening.excluded)] if screening else ratings
    rows = []
    for c in conditions:
        g = kept[kept["condition"] == c].groupby("participant", observed=True)["score"]
        means, medians = g.mean().to_numpy(float), g.median().to_numpy(float)
        n = len(means)
        row = {"condition": c, "participants": n, "median": float(np.median(medians)) if n else np.nan,
               "mean": float(means.mean()) if n else np.nan}
        if n >= 2:
            ci = quantile_test(medians, q=row["median"], p=0.5).confidence_interval(conf)
            half = float(t_dist.ppf(0.5 + conf / 2, n - 1) * np.std(means, ddof=1) / np.sqrt(n))
            row.update(median_ci_low=float(ci.low), median_ci_high=float(ci.high), mean_ci_low=row["mean"] - half,
                       mean_ci_high=row["mean"] + half)
        else:
            row.update(median_ci_low=np.nan, median_ci_high=np.nan, mean_ci_low=np.nan, mean_ci_high=np.nan)
        rows.append(row)
    return pd.DataFrame(rows)


# The plugin (analysis.judged.analyse runs it; conventions.paradigms.mushra declares the test and its record).

NAME, RECORD = _spec.NAME, _spec.RECORD
TITLE = "MUSHRA-style ratings"
#: the figure's caption (analysis.report.figures.judged draws the figure)
CAPTION = "per system the median score over the participants kept by the post-screening, with its 95% CI"
PLAN = ("post-screening (ITU-R BS.1534-3: hidden reference below reference_min on more than max_failed_share "
        "of the items); per condition the median of participants' medians (order-statistic 95% CI) and the "
        "mean (t 95% CI)")
#: the responses table (tables/mushra-<k>.csv): one row per sample rated
RESPONSE_COLUMNS = ["participant", "trial", "item", "condition", "score", "rt_ms"]


def plan_section(params: dict, systems: list[str]) -> dict:
    """Its section of the analysis plan: the analysis in words (no model is fitted)."""
    return {"analysis": PLAN, "models": []}


def rows(participant: str, d: dict, key) -> list[dict]:
    """A trial record's rows of the responses table, one per sample rated."""
    out = []
    for stim, score in zip(d["stimuli"], d["scores"], strict=True):
        r = key.renderings[stim]
        out.append({"participant": participant, "trial": d["trial"], "item": r.item, "condition": r.condition,
                    "score": score, "rt_ms": d["rt_ms"]})
    return out


def analyse(res, seed: int, n_boot: int) -> None:
    """The post-screening into ``res.values["screening"]`` and the summary per condition into
    ``res.tables["summary"]``."""
    p = res.params
    try:
        screening = screen(res.responses, CAPTURED, reference_min=p.reference_min,
                           max_failed_share=p.max_failed_share, exclude=p.exclude_flagged)
    except ValueError as exc:
        res.notes.append(str(exc))
        screening = None
    if screening is not None:
        res.values["screening"] = {"rule": screening.rule, "flagged": screening.flagged,
                                   "excluded": screening.excluded}
    res.tables["summary"] = summary(res.responses, res.conditions, screening)


def sentences(res) -> list[str]:
    from analysis import apa

    out, p = [], res.params
    sc = res.values.get("screening")
    if sc is not None:
        flagged = ", ".join(f"{k} ({apa.num(100 * v, 0)}% of items)" for k, v in sc["flagged"].items())
        out.append(f"Post-screening (ITU-R BS.1534-3): {sc['rule']}. Flagged: {flagged or 'none'}; left "
                   f"out: {', '.join(sc['excluded']) or 'none'}.")
    for r in _plugin.records(res, "summary"):
        out.append(f"{r['condition']}{' (hidden reference)' if r['condition'] == CAPTURED else ''}"
                   f"{' (anchor)' if r['condition'] == p.anchor else ''}: median {apa.num(r['median'], 1)}, "
                   f"{apa.ci(r['median_ci_low'], r['median_ci_high'], digits=1)}; mean {apa.num(r['mean'], 1)}, "
                   f"{apa.ci(r['mean_ci_low'], r['mean_ci_high'], digits=1)} over {r['participants']} "
                   "participant(s).")
    return out


def simulated(step, params, q, rng, obs, u: float, v_item: float) -> dict:
    """A simulated judge's scores of a screen (:mod:`.simulate`: ``100 * logistic(q + u + v)``
    plus noise), by sample clip."""
    import numpy as np

    from analysis.judged.paradigms._plugin import logistic

    out = {}
    for clip in step.shown:
        score = 100 * logistic(q(clip) + u + v_item) + rng.normal(0, obs.noise)
        out[clip] = round(float(np.clip(score, 0, 100)))
    return out


def figure(res) -> _plugin.IntervalFigure | None:
    t = res.tables.get("summary")
    if t is None:
        return None
    return _plugin.IntervalFigure(
        list(t["condition"]), t["median"], t["median_ci_low"], t["median_ci_high"],
        "median of participants' medians, order-statistic 95% CI (after post-screening)",
        xlim=(0, 100))
