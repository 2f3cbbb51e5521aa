"""Power of the equivalence test (TOST of detection - ambiguity over participants): how many
participants show equivalence within a margin.

- Analytic (statsmodels ``TTestPower``): TOST power >= power(lower test) + power(upper test) - 1,
  each one-sided t test's power from the noncentral t distribution with effect size
  (margin -+ true difference) / sd, sd being the sd of participants' differences (the usual
  bound; it is tight when the power is high).
- By simulation: a pool of simulated observers (:mod:`analysis.simulation.observers`) is scored with the same
  code as real sessions (:func:`analysis.scoring.table.score_table`, :func:`analysis.scoring.table.participant_table`);
  samples of n participants are drawn from the pool with replacement and each is tested with TOST
  at the same alpha; power is the fraction that shows equivalence. The pool's spread of
  differences also feeds the analytic formula, so the two can be compared.
"""

from __future__ import annotations

import numpy as np


def tost_power_analytic(n: int, sd: float, margin: float, *, true_diff: float = 0.0, alpha: float = 0.05) -> float:
    """Power of the paired TOST with n participants (the bound in the module docstring), [0, 1]."""
    from statsmodels.stats.power import TTestPower

    if n < 2 or not sd > 0 or abs(true_diff) >= margin:
        return 0.0
    tp = TTestPower()
    lower = tp.power(effect_size=(margin + true_diff) / sd, nobs=n, alpha=alpha, alternative="larger")
    upper = tp.power(effect_size=(margin - true_diff) / sd, nobs=n, alpha=alpha, alternative="larger")
    return float(max(0.0, lower + upper - 1.0))


def participants_needed(sd: float, margin: float, *, true_diff: float = 0.0, alpha: float = 0.05,
                        power: float = 0.8, max_n: int = 10_000) -> int | None:
    """Smallest n whose analytic TOST power reaches ``power`` (None if not up to ``max_n``)."""
    lo, hi = 2, max_n
    if tost_power_analytic(hi, sd, margin, true_diff=true_diff, alpha=alpha) < power:
        return None
    while lo < hi:  # power grows with n
        mid = (lo + hi) // 2
        if tost_power_analytic(mid, sd, margin, true_diff=true_diff, alpha=alpha) >= power:
            hi = mid
        else:
            lo = mid + 1
    return lo


def tost_reject(samples: np.ndarray, margin: float, alpha: float = 0.05) -> np.ndarray:
    """Row-wise paired TOST on differences (rows = samples): True where equivalence is shown.
    The same test as :func:`analysis.stats.tost_paired`, vectorised."""
    from scipy.stats import t as t_dist

    n = samples.shape[1]
    mean, se = samples.mean(1), samples.std(1, ddof=1) / np.sqrt(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        p_lower = t_dist.sf((mean + margin) / se, n - 1)
        p_upper = t_dist.cdf((mean - margin) / se, n - 1)
    return np.maximum(p_lower, p_upper) < alpha


def tost_power_simulated(differences, ns, margin: float, *, alpha: float = 0.05, n_sim: int = 2000,
                         seed: int = 0):
    """A DataFrame n, power, n_sim, seed: samples of n drawn with replacement from ``differences``
    (one per participant of a simulated pool, or of a pilot study)."""
    import pandas as pd

    d = np.asarray(differences, float)
    d = d[np.isfinite(d)]
    rng = np.random.default_rng(seed)
    rows = []
    for n in ns:
        samples = d[rng.integers(0, len(d), size=(n_sim, int(n)))]
        rows.append({"n": int(n), "power": float(tost_reject(samples, margin, alpha).mean()), "n_sim": n_sim,
                     "seed": seed})
    return pd.DataFrame(rows)


def power_analysis(key, model, *, margin: float, phase: str = "first", ns=(6, 8, 12, 16, 24, 32, 48, 64),
                   pool: int = 400, alpha: float = 0.05, n_sim: int = 2000, seed: int = 0, target: float = 0.8):
    """Power of the TOST in ``phase`` for a study with this key and an observer model: a dict with
    the pool's mean and sd of differences, the analytic curve and n needed, and the simulated curve."""
    import pandas as pd

    from analysis.scoring.load import Sessions
    from analysis.scoring.table import participant_table, score_table
    from analysis.simulation.observers import simulate

    logs = simulate(key, pool, model, seed=seed)
    parts = participant_table(score_table(Sessions(key, logs)))
    d = parts.loc[parts["phase"] == phase, "difference"].to_numpy()
    mean, sd = float(np.nanmean(d)), float(np.nanstd(d, ddof=1))
    sim = tost_power_simulated(d, ns, margin, alpha=alpha, n_sim=n_sim, seed=seed)
    sim["analytic"] = [tost_power_analytic(n, sd, margin, true_diff=mean, alpha=alpha) for n in sim["n"]]
    reached = sim.loc[sim["power"] >= target, "n"]
    return {"phase": phase, "margin": margin, "alpha": alpha, "target_power": target, "pool": pool, "seed": seed,
            "pool_mean_difference": mean, "pool_sd_difference": sd,
            "n_needed_analytic": participants_needed(sd, margin, true_diff=mean, alpha=alpha, power=target),
            "n_needed_simulated": int(reached.min()) if len(reached) else None,
            "curve": pd.DataFrame(sim)}
