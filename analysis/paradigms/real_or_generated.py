"""Real-or-generated judgments. Responses: one row per trial with ``participant``, ``item``,
``condition`` (``captured`` for captured motion) and ``answer`` (``"captured"`` or
``"generated"``). Detection theory with generated motion as the signal: per condition, its
clips answered "generated" are hits and the captured clips answered "generated" false alarms;
d' and c with the log-linear correction (:mod:`analysis.sdt`), pooled and per participant.
"""

from __future__ import annotations

import numpy as np

CAPTURED = "captured"


def sdt(judgments, conditions: list[str]):
    """Per generated condition: pooled ``hits``, ``signals``, ``false_alarms``, ``noises``,
    ``d``, ``c``, and over participants the mean d' with its t CI (``d_mean``, ``d_ci_low``,
    ``d_ci_high``) and ``share_captured`` (the condition's clips taken for captured)."""
    import pandas as pd
    from scipy.stats import t as t_dist

    from ..sdt import dprime, dprimes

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
