"""Real-or-generated judgments. Responses: one row per trial with ``participant``, ``item``,
``condition`` (``captured`` for captured motion) and ``answer`` (``"captured"`` or
``"generated"``). Detection theory with generated motion as the signal: per condition, its
clips answered "generated" are hits and the captured clips answered "generated" false alarms;
d' and c with the log-linear correction (:mod:`analysis.scoring.sdt`), pooled and per participant.
"""

from __future__ import annotations

import numpy as np

from analysis.judged.paradigms import _plugin
from conventions.paradigms import real_or_generated as _spec

CAPTURED = "captured"


def sdt(judgments, conditions: list[str]):
    """Per generated condition: pooled ``hits``, ``signals``, ``false_alarms``, ``noises``,
    ``d``, ``c``, and over participants the mean d' with its t CI (``d_mean``, ``d_ci_low``,
    ``d_ci_high``) and ``share_captured`` (the condition's clips taken for captured)."""
    import pandas as pd
    from scipy.stats import t as t_dist

    from analysis.scoring.sdt import dprime, dprimes

    if CAPTURED not in set(judgments["condition"]):
        raise ValueError("no captured clip was judged: false alarms (and d') need them")
    gen = judgments["answer"] == "generated"
    rows = []
    for c in conditions:
        if c == CAPTURED:
            continue
        per = []
        for _, g in judgments.groupby("participant", observed=True):
            s, n = g[g["condition"] == c], g[g["condition"] == CAPTURED]
            per.append((int((s["answer"] == "generated").sum()), len(s), int((n["answer"] == "generated").sum()),
                        len(n)))
        per = np.array(per, float)
        keep = (per[:, 1] > 0) & (per[:, 3] > 0)
        d, _ = dprimes(*per[keep].T)
        hits = int(((judgments["condition"] == c) & gen).sum())
        signals = int((judgments["condition"] == c).sum())
        fas = int(((judgments["condition"] == CAPTURED) & gen).sum())
        noises = int((judgments["condition"] == CAPTURED).sum())
        pooled = dprime(hits, signals, fas, noises)
        n = len(d)
        half = float(t_dist.ppf(0.975, n - 1) * np.std(d, ddof=1) / np.sqrt(n)) if n > 1 else np.nan
        rows.append({"condition": c, "hits": hits, "signals": signals, "false_alarms": fas, "noises": noises,
                     "d": pooled.d, "c": pooled.c, "share_captured": 1 - hits / signals if signals else np.nan,
                     "participants": n, "d_mean": float(d.mean()) if n else np.nan,
                     "d_ci_low": float(d.mean()) - half if n else np.nan,
                     "d_ci_high": float(d.mean()) + half if n else np.nan})
    return pd.DataFrame(rows)


# The plugin (analysis.judged.analyse runs it; conventions.paradigms.real_or_generated declares the test).

NAME, RECORD = _spec.NAME, _spec.RECORD
TITLE = "Real or generated"
#: the figure's caption (analysis.report.figures.judged draws the figure)
CAPTION = ("d' of each generated condition against captured motion, mean over participants with t 95% CIs "
           "(dashed: 0, indistinguishable)")
PLAN = ("per generated condition d' and c against captured motion (log-linear correction), pooled "
        "and per participant (mean d' with its t 95% CI), and the share taken for captured")
#: the responses table (tables/real_or_generated-<k>.csv)
RESPONSE_COLUMNS = ["participant", "trial", "item", "condition", "answer", "confidence", "rt_ms", "plays"]


def plan_section(params: dict, systems: list[str]) -> dict:
    """Its section of the analysis plan: the analysis in words (no model is fitted)."""
    return {"analysis": PLAN, "models": []}


def rows(participant: str, d: dict, key) -> list[dict]:
    """A trial record's row of the responses table (its stimulus joined to the key's condition)."""
    s = key.renderings[d["stimulus"]]
    return [{"participant": participant, "trial": d["trial"], "item": s.item, "condition": s.condition,
             "answer": d["answer"], "confidence": d.get("confidence"), "rt_ms": d["rt_ms"], "plays": d["plays"]}]


def analyse(res, seed: int, n_boot: int) -> None:
    """d' and c per generated condition into ``res.tables["sdt"]``."""
    try:
        res.tables["sdt"] = sdt(res.responses, res.conditions)
    except ValueError as exc:
        res.notes.append(str(exc))


def sentences(res) -> list[str]:
    from analysis import apa

    return [f"{r['condition']}: d' = {apa.num(r['d'])}, c = {apa.num(r['c'])} (pooled, log-linear correction); "
            f"taken for captured in {apa.num(100 * r['share_captured'], 1)}% of its clips."
            for r in _plugin.records(res, "sdt")]


def simulated(step, params, q, rng, obs, u: float, v_item: float) -> dict:
    """A simulated judge's answer (:mod:`.simulate`: ``P("captured") = logistic(q - criterion +
    u)``; the confidence, where asked, grows with the evidence, 1-5), by clip."""
    from analysis.judged.paradigms._plugin import logistic

    eta = q(step.shown[0]) - obs.criterion + u
    said = "captured" if rng.random() < logistic(eta) else "generated"
    return {step.clip: [said, int(min(5, 1 + abs(eta) * 2)) if params.confidence else None]}


def figure(res) -> _plugin.IntervalFigure | None:
    t = res.tables.get("sdt")
    if t is None:
        return None
    return _plugin.IntervalFigure(
        list(t["condition"]), t["d_mean"], t["d_ci_low"], t["d_ci_high"],
        "d' (generated vs captured), mean over participants, t 95% CI",
        ref=0, clip=False)
