"""Observer parameters estimated from scored data (the parameters of :mod:`analysis.simulation.observers`'
model, whatever made the logs), with 95% percentile intervals from a bootstrap over participants.

Per phase (and, with several conditions, per condition for the hit rates):

- ``false_alarms_per_min``: pooled event-view false alarms per minute of exposure;
- ``hit_rate``: pooled event hit rate; ``hit_prob``: the hit rate corrected for spontaneous marks
  that begin inside an interval's window of W seconds by chance,
  ``1 - (1 - H) / mean(exp(-f W / 60))``;
- ``lag_median_s``: the median hit latency (s); ``hold_median_s``: the median mark duration (s;
  press to release in the first viewing, the confirmed intervals in the repeated one; holds closed
  by the clip's end left out).

Intervals: participants are drawn with replacement (``n_boot`` resamples, seeded) and every
estimate is recomputed from the drawn participants' sums, latencies and holds (pooled statistics
are ratios of sums, so a resample is a weighted sum; medians are weighted medians), giving
``<parameter>_ci_low`` and ``<parameter>_ci_high`` (2.5% and 97.5% percentiles).
"""

from __future__ import annotations

import math

import numpy as np

PARAMETERS = ("hit_rate", "hit_prob", "false_alarms_per_min", "lag_median_s", "hold_median_s")


def holds_by_participant(logs, key) -> dict[tuple[str, str], list[float]]:
    """(participant, phase) -> mark durations (s), as the module docstring counts them."""
    out: dict[tuple[str, str], list[float]] = {}
    for log in logs:
        press = {}
        for r in log.records:
            if r["event"] in ("mark_press", "mark_release") and not isinstance(r["media_time_us"], int):
                press.pop(r["clip"], None)  # a mark without a media time (its viewing is not scored): no hold
            elif r["event"] == "mark_press":
                press[r["clip"]] = r["media_time_us"]
            elif r["event"] == "mark_release" and r["clip"] in press:
                start = press.pop(r["clip"])
                if not r["data"].get("closed_at_clip_end") and r["media_time_us"] >= start:
                    out.setdefault((log.participant, "first"), []).append((r["media_time_us"] - start) / 1e6)
            elif r["event"] == "intervals_final" and not key.entries[r["clip"]].practice:
                out.setdefault((log.participant, "repeated"), []).extend(
                    (b - a) / 1e6 for a, b in r["data"]["intervals_us"] if b < key.entries[r["clip"]].duration_s * 1e6)
    return out


def _weighted_medians(values_by_person: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """The median of the pooled values of each resample: ``weights`` (resamples x persons) counts
    how often each person was drawn. The lower median of the weighted values (numpy's median of
    the pooled values for weights of 1 differs only by averaging the middle two)."""
    lengths = np.array([len(v) for v in values_by_person])
    if lengths.sum() == 0:
        return np.full(len(weights), math.nan)
    vals = np.concatenate(values_by_person)
    owner = np.repeat(np.arange(len(values_by_person)), lengths)
    order = np.argsort(vals, kind="stable")
    vals, owner = vals[order], owner[order]
    out = np.empty(len(weights))
    for start in range(0, len(weights), 100):  # chunks keep the (resamples x values) matrix small
        w = weights[start:start + 100][:, owner]
        c = np.cumsum(w, axis=1)
        total = c[:, -1:]
        idx = np.argmax(c >= total / 2, axis=1)
        out[start:start + 100] = np.where(total[:, 0] > 0, vals[idx], math.nan)
    return out


def estimate_parameters(scores, logs, key, *, tolerance_s: float = 1.5, cond_scores=None, n_boot: int = 0,
                        seed: int = 0):
    """The parameters of the module docstring, a DataFrame with a row per phase (condition "") and,
    with more than one condition and ``cond_scores`` (:func:`analysis.scoring.table.condition_scores`), a
    row per phase x condition with its ``hit_rate`` and ``hit_prob``; with ``n_boot`` > 0 each
    parameter's 95% bootstrap interval beside it."""
    import pandas as pd

    t = scores[scores["excluded"] == ""]
    holds = holds_by_participant(logs, key)
    rng = np.random.default_rng(seed)
    people = sorted(t["participant"].unique())
    draws = None
    if n_boot > 0 and people:
        picks = rng.integers(0, len(people), size=(n_boot, len(people)))
        draws = np.stack([np.bincount(row, minlength=len(people)) for row in picks]).astype(float)
    several = cond_scores is not None and len(key.conditions) > 1
    rows = []
    for phase, g in t.groupby("phase"):
        per = g.groupby("participant")[["event_hits", "event_predicted", "event_false_alarms", "exposure_min"]].sum()
        per = per.reindex(people, fill_value=0)
        lat = [np.array([x for row in g.loc[g["participant"] == pid, "latencies_s"] for x in row]) for pid in people]
        hold = [np.asarray(holds.get((pid, phase), []), float) for pid in people]
        # the window widths of each participant's predicted intervals, as counts of each distinct width
        widths = np.array([min(e.duration_s, i.end_s + tolerance_s) - i.start_s
                           for sid in g["stimulus"] for e in (key.entries[sid],) for i in e.predicted])
        owners = np.array([pid for pid, sid in zip(g["participant"], g["stimulus"], strict=True)
                           for _ in key.entries[sid].predicted])
        uniq, inv = np.unique(widths, return_inverse=True) if len(widths) else (np.zeros(0), np.zeros(0, int))
        counts = np.zeros((len(people), len(uniq)))
        if len(widths):
            np.add.at(counts, (np.searchsorted(people, owners), inv), 1.0)

        data = (per, counts, uniq, lat, hold)
        point, q = _phase_estimates(data, np.ones((1, len(people))))
        row = {"phase": phase, "condition": "", **{k: float(v[0]) for k, v in point.items()}}
        # the medians of the data themselves (numpy's, averaging the middle two)
        all_lat, all_hold = np.concatenate(lat) if lat else np.zeros(0), np.concatenate(hold) if hold else np.zeros(0)
        row["lag_median_s"] = float(np.median(all_lat)) if len(all_lat) else math.nan
        row["hold_median_s"] = float(np.median(all_hold)) if len(all_hold) else math.nan
        boot, boot_q = _phase_estimates(data, draws) if draws is not None else (None, None)
        if boot is not None:
            row |= _intervals(boot)
        rows.append(row)
        if several:
            cs = cond_scores[cond_scores["phase"] == phase]
            for cond in key.conditions:
                c = cs[cs["condition"] == cond]
                if c.empty:
                    continue
                pc = c.groupby("participant")[["event_hits", "event_predicted"]].sum().reindex(people, fill_value=0)
                hk, nk = pc["event_hits"].to_numpy(float), pc["event_predicted"].to_numpy(float)
                hc = float(hk.sum() / max(nk.sum(), 1))
                crow = {"phase": phase, "condition": cond, "hit_rate": hc, "hit_prob": 1 - (1 - hc) / float(q[0])}
                if draws is not None:
                    hb = (draws @ hk) / np.maximum(draws @ nk, 1)
                    crow |= _intervals({"hit_rate": hb, "hit_prob": 1 - (1 - hb) / boot_q})
                rows.append(crow)
    cols = ["phase", "condition"] + [c for p in PARAMETERS for c in
                                     ((p, f"{p}_ci_low", f"{p}_ci_high") if draws is not None else (p,))]
    return pd.DataFrame(rows).reindex(columns=cols)


def _phase_estimates(data, w):
    """Every estimate of one phase for participant weights ``w`` (resamples x participants):
    (estimates, the chance-hit correction q per resample). ``data``: the participants' event sums,
    their counts of each distinct window width, those widths, their latencies and their holds."""
    per, counts, uniq, lat, hold = data
    hits, pred = w @ per["event_hits"].to_numpy(float), w @ per["event_predicted"].to_numpy(float)
    fa, expo = w @ per["event_false_alarms"].to_numpy(float), w @ per["exposure_min"].to_numpy(float)
    f = fa / np.where(expo > 0, expo, np.nan)
    h = hits / np.maximum(pred, 1)
    wc = w @ counts
    total = wc.sum(1)
    q = (wc * np.exp(-f[:, None] * uniq[None, :] / 60.0)).sum(1) / np.where(total > 0, total, np.nan)
    return {"hit_rate": h, "hit_prob": 1 - (1 - h) / q, "false_alarms_per_min": f,
            "lag_median_s": _weighted_medians(lat, w), "hold_median_s": _weighted_medians(hold, w)}, q


def _intervals(boot: dict) -> dict:
    out = {}
    for k, v in boot.items():
        v = np.asarray(v, float)
        v = v[np.isfinite(v)]
        lo, hi = (np.quantile(v, [0.025, 0.975]) if len(v) else (math.nan, math.nan))
        out[f"{k}_ci_low"], out[f"{k}_ci_high"] = float(lo), float(hi)
    return out
