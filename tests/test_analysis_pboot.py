"""The parametric bootstrap of the GLMM's likelihood-ratio tests (analysis.models.pboot, pbkrtest's
PBmodcomp scheme): the simulated counts follow the null model, the p-value is (1 + #{LR* >= LR}) /
(1 + nsim), it is near the chi-square p under a true null, and it does not depend on the number
of worker processes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest


def test_simulated_counts_follow_the_null_model():
    """With every sd 0 the counts are binomial(n, expit(X beta)): their mean per cell is within 4
    binomial standard errors of n * expit(X beta) over 4000 draws (computed here, not by the
    module); with a participant sd the per-participant means spread as that sd implies."""
    from scipy.special import expit

    from analysis.models.pboot import simulate_counts

    rows = pd.DataFrame({"participant": np.repeat(["a", "b", "c", "d"], 2), "item": ["i", "j"] * 4,
                         "type": pd.Categorical(["captured", "model"] * 4, ["captured", "model"]),
                         "phase": ["first"] * 8, "n": [20.0, 10.0] * 4})
    X = np.column_stack([np.ones(8), np.tile([0.0, 1.0], 4)])
    beta = np.array([-1.5, 1.0])
    rng = np.random.default_rng(1)
    draws = np.array([simulate_counts(rng, rows, (), X, beta, {}) for _ in range(4000)])
    p = expit(X @ beta)
    se = np.sqrt(rows["n"].to_numpy() * p * (1 - p) / 4000)
    assert np.all(np.abs(draws.mean(0) - rows["n"].to_numpy() * p) < 4 * se)
    assert np.all(draws <= rows["n"].to_numpy()) and np.all(draws >= 0) and np.all(draws == np.round(draws))

    # a participant sd of 1 on the logit scale: one participant's draws share a shift, so the
    # correlation of a participant's two cells is clearly positive (0 without it)
    shared = np.array([simulate_counts(rng, rows, (), X, beta, {"participant": 1.0}) for _ in range(2000)])
    r = np.corrcoef(shared[:, 0], shared[:, 1])[0, 1]
    r0 = np.corrcoef(draws[:, 0], draws[:, 1])[0, 1]
    assert r > 0.2 and abs(r0) < 0.1, (r, r0)


@pytest.fixture(scope="module")
def null_study(three):
    """Simulated observers who notice every condition alike: the condition term is truly null."""
    from analysis.models.mixed import binomial_model, long_rates
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import score_tables
    from analysis.simulation.observers import ObserverModel, simulate

    m = ObserverModel()
    model = replace(m, first=replace(m.first, condition_hit_prob=()),
                    repeated=replace(m.repeated, condition_hit_prob=()))
    s, c = score_tables(Sessions(three, simulate(three, 12, model, seed=8)))
    glmm, fit = binomial_model(s, c)
    data = long_rates(s, c)
    return data, glmm, fit


def _condition_test(data, glmm, fit, lr=None):
    from analysis.models.mixed import conditions_of, design, fit_binomial, reduced_design

    counted = data[data["n"] > 0].reset_index(drop=True)
    X = design(counted)
    Xr = reduced_design(X, conditions_of(counted), "condition")
    red = fit_binomial(counted, glmm.slopes, X=Xr)
    observed = 2 * (fit.loglik - red.loglik)
    return counted, X, {"term": "condition", "lr": observed if lr is None else lr, "X_red": Xr, "beta": red.beta,
                        "theta": red.theta}, observed


def test_the_p_value_counts_the_simulated_ratios_at_least_as_large(null_study, monkeypatch):
    """An observed ratio no simulation reaches gives 1 / (nsim + 1); a ratio of 0, which every
    simulation reaches, gives 1."""
    import analysis.models.parallel
    from analysis.models.pboot import pb_pvalues

    monkeypatch.setattr(analysis.models.parallel, "MAX_WORKERS", 1)
    data, glmm, fit = null_study
    counted, X, test, _ = _condition_test(data, glmm, fit, lr=1e6)
    huge = pb_pvalues([test], counted, glmm.slopes, X, 10, seed=5)["condition"]
    assert huge["pb_sims"] + huge["pb_failed"] == 10 and huge["pb_sims"] >= 8
    assert huge["p_pb"] == pytest.approx(1 / (huge["pb_sims"] + 1))
    zero = pb_pvalues([{**test, "lr": 0.0}], counted, glmm.slopes, X, 10, seed=5)["condition"]
    assert zero["p_pb"] == 1.0


def test_under_a_true_null_it_is_near_the_chi_square_p_and_independent_of_the_workers(null_study, monkeypatch):
    from scipy.stats import chi2

    import analysis.models.parallel
    from analysis.models.pboot import pb_pvalues

    data, glmm, fit = null_study
    counted, X, test, observed = _condition_test(data, glmm, fit)
    p_chi2 = chi2.sf(observed, X.shape[1] - test["X_red"].shape[1])
    runs = {}
    for workers in (1, 2):
        monkeypatch.setattr(analysis.models.parallel, "MAX_WORKERS", workers)
        runs[workers] = pb_pvalues([test], counted, glmm.slopes, X, 40, seed=11)["condition"]
    assert runs[1] == runs[2]  # chunks carry their own seeds
    got = runs[1]
    assert got["pb_sims"] >= 36 and got["p_pb"] > 0.01
    assert abs(got["p_pb"] - p_chi2) < 0.25, (got, p_chi2)
