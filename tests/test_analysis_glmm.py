"""The binomial GLMM (analysis.models.glmm) against lme4's glmer, its exact gradient against finite
differences, and its recovery of known parameters; the study's GLMM and the likelihood-ratio
tests (analysis.models.mixed, analysis.models.lrt), the LMM's maximum-likelihood fit against lme4."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

# lme4's cbpp data (contagious bovine pleuropneumonia; Lesnoff et al. 2004), as R's lme4 package
# ships it (Rdatasets: lme4/cbpp.csv): herd, incidence, size, period.
CBPP = """1,2,14,1 1,3,12,2 1,4,9,3 1,0,5,4 2,3,22,1 2,1,18,2 2,1,21,3 3,8,22,1 3,2,16,2 3,0,16,3 3,2,20,4 4,2,10,1
4,0,10,2 4,2,9,3 4,0,6,4 5,5,18,1 5,0,25,2 5,0,24,3 5,1,4,4 6,3,17,1 6,0,17,2 6,0,18,3 6,1,20,4 7,8,16,1 7,1,10,2
7,3,9,3 7,0,5,4 8,12,34,1 9,2,9,1 9,0,6,2 9,0,8,3 9,0,6,4 10,1,22,1 10,1,22,2 10,0,18,3 10,2,22,4 11,0,25,1 11,5,27,2
11,3,22,3 11,1,22,4 12,2,10,1 12,1,8,2 12,0,6,3 12,0,5,4 13,1,21,1 13,2,24,2 13,0,19,3 13,0,23,4 14,11,19,1 14,0,2,2
14,0,3,3 14,0,2,4 15,1,19,1 15,1,15,2 15,1,15,3 15,0,15,4"""


def _cbpp():
    d = np.array([r.split(",") for r in CBPP.split()], int)
    herd, k, n, period = d[:, 0] - 1, d[:, 1], d[:, 2], d[:, 3]
    X = np.column_stack([np.ones(len(d)), period == 2, period == 3, period == 4]).astype(float)
    return k, n, X, {"herd": (herd, None)}


@pytest.mark.parametrize("se", ["hessian", "schur"])
def test_cbpp_matches_lme4(se):
    """lme4's own test (tests/testthat/test-glmer.R) of
    glmer(cbind(incidence, size - incidence) ~ period + (1 | herd), cbpp, binomial): fixed effects
    -1.39854982537216, -0.992335519118859, -1.12867532780426, -1.58030423764517 (tolerance 5e-4),
    herd variance 0.41245527438386, theta 0.642226809144453, AIC 194.052674598026 (5 parameters),
    so -2 log L = 184.0527 and logLik = -92.026. Its documentation prints (an older fit, whose
    fixed effects differ from today's in the fourth digit) SEs 0.2312, 0.3032, 0.3228, 0.4220."""
    from analysis.models.glmm import fit_laplace

    k, n, X, terms = _cbpp()
    r = fit_laplace(k, n, X, ["(Intercept)", "period2", "period3", "period4"], terms, se=se)
    assert r.converged and r.n_obs == 56 and r.n_params == 5
    lme4 = [-1.39854982537216, -0.992335519118859, -1.12867532780426, -1.58030423764517]
    assert r.beta == pytest.approx(lme4, abs=5e-4)  # three significant digits and better
    assert [float(f"{b:.3g}") for b in r.beta] == [float(f"{b:.3g}") for b in lme4]
    assert r.variances["herd"] == pytest.approx(0.41245527438386, rel=6e-4)
    assert r.theta["herd"] == pytest.approx(0.642226809144453, rel=6e-4)
    assert r.loglik == pytest.approx(-92.026, abs=5e-3) and r.aic == pytest.approx(194.052674598026, abs=1e-3)
    assert r.se == pytest.approx([0.2312, 0.3032, 0.3228, 0.4220], rel=0.02)
    assert not r.singular


def test_cbpp_from_a_start_at_zero_reaches_lme4s_optimum():
    """Started with the herd sd at 0 (its bound, where the deviance's derivative is 0 by symmetry)
    the fit still reaches lme4's optimum (-2 log L = 184.0527), by the boundary probe; a plain
    gradient search from there (no probe, no polish: the optimizer before issue 36) stays at 0, at
    deviance 198.06."""
    from analysis.models.glmm import fit_laplace

    k, n, X, terms = _cbpp()
    names = ["(Intercept)", "period2", "period3", "period4"]
    r = fit_laplace(k, n, X, names, terms, start=0.0, starts=())
    assert r.converged and r.deviance == pytest.approx(184.0527, abs=1e-3)
    assert r.theta["herd"] == pytest.approx(0.642226809144453, rel=1e-3)
    assert r.starts[0].escapes >= 1  # the probe moved it off the bound
    from analysis.models import optimum

    real = optimum.PROBE
    try:
        optimum.PROBE = ()  # no probe: the search as the gradient alone would end
        stuck = fit_laplace(k, n, X, names, terms, start=0.0, starts=(), polish=False)
    finally:
        optimum.PROBE = real
    assert stuck.theta["herd"] == 0.0 and stuck.deviance == pytest.approx(198.06, abs=0.01)


def test_the_gradient_is_exact():
    """The analytic gradient of the Laplace deviance (intercept, slope and crossed intercept terms)
    against central differences, inside the bounds and with a variance on its bound 0."""
    from analysis.models.glmm import _Model

    rng = np.random.default_rng(3)
    N = 400
    part, item, x = rng.integers(0, 12, N), rng.integers(0, 7, N), rng.integers(0, 2, N).astype(float)
    X = np.column_stack([np.ones(N), x, rng.normal(size=N)])
    n = rng.integers(1, 15, N)
    eta = (X @ [-0.5, 1.0, 0.3] + rng.normal(0, 0.5, 12)[part] + x * rng.normal(0, 0.4, 12)[part]
           + rng.normal(0, 0.3, 7)[item])
    k = rng.binomial(n, 1 / (1 + np.exp(-eta)))
    m = _Model(k, n, X, {"p": (part, None), "slope": (part, x), "item": (item, None)})
    for theta in ([0.6, 0.3, 0.4], [0.6, 0.0, 0.4]):
        x0 = np.r_[theta, -0.4, 0.9, 0.2]
        _, g = m.gradient(x0[:3], x0[3:])
        num = []
        for i in range(len(x0)):
            h = 1e-5
            xp, xm = x0.copy(), x0.copy()
            xp[i] += h
            xm[i] -= h
            # on the bound too: the deviance is even in each sd, so its derivative at 0 is 0
            num.append((m.deviance(xp[:3], xp[3:]) - m.deviance(xm[:3], xm[3:])) / (2 * h))
        assert g == pytest.approx(num, abs=2e-3, rel=1e-5)


def test_known_parameters_are_recovered():
    """Data drawn from the model the study fits (participant intercepts and a slope, crossed item
    intercepts; 60 participants x 24 items x 2 types, 12 trials a cell): every fixed effect within
    2.5 standard errors of the truth, each sd within 35% of it."""
    from analysis.models.glmm import fit_laplace

    rng = np.random.default_rng(11)
    P, n_items = 60, 24
    part, item, typ = (a.ravel() for a in np.meshgrid(np.arange(P), np.arange(n_items), [0, 1], indexing="ij"))
    beta = np.array([-2.5, 2.0])
    sd = {"participant": 0.5, "slope": 0.6, "item": 0.4}
    eta = (beta[0] + beta[1] * typ + rng.normal(0, sd["participant"], P)[part]
           + typ * rng.normal(0, sd["slope"], P)[part] + rng.normal(0, sd["item"], n_items)[item])
    n = np.full(len(eta), 12)
    k = rng.binomial(n, 1 / (1 + np.exp(-eta)))
    X = np.column_stack([np.ones(len(eta)), typ]).astype(float)
    r = fit_laplace(k, n, X, ["Intercept", "type"], {"participant": (part, None), "slope": (part, typ.astype(float)),
                                                     "item": (item, None)})
    assert r.converged
    assert np.all(np.abs(r.beta - beta) < 2.5 * r.se), (r.beta, r.se)
    for name, true in sd.items():
        assert r.theta[name] == pytest.approx(true, rel=0.35), name


def test_study_glmm_tells_conditions_apart(three):
    """Simulated observers who notice the control's intervals far more often than the other two
    conditions': the GLMM's control coefficient is the largest, its likelihood-ratio test of the
    condition term rejects, and with equal hit probabilities it does not."""
    from dataclasses import replace

    from analysis.models.lrt import likelihood_ratio_tests
    from analysis.models.mixed import binomial_model, long_rates, mixed_model
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import score_tables
    from analysis.simulation.observers import ObserverModel, simulate

    m = ObserverModel()
    for hits, differs in (((("control", 0.9),), True), ((), False)):
        model = replace(m, first=replace(m.first, condition_hit_prob=hits),
                        repeated=replace(m.repeated, condition_hit_prob=hits))
        s, c = score_tables(Sessions(three, simulate(three, 16, model, seed=4)))
        glmm, fit = binomial_model(s, c)
        assert glmm.family == "binomial" and glmm.converged
        coef = glmm.fixed.set_index("term")["coef"]
        if differs:
            assert coef["control - captured (first viewing)"] > coef["lstm - captured (first viewing)"] + 0.5
        data = long_rates(s, c)
        lrt = likelihood_ratio_tests(data, mixed_model(s, c, data), glmm, fit).set_index(["model", "term"])
        p = lrt.loc[("GLMM", "condition"), "p"]
        assert (p < 0.001) if differs else (p > 0.01), (hits, p)
        assert lrt.loc[("GLMM", "type"), "p"] < 0.001  # predicted intervals are noticed at all
        assert lrt.loc[("GLMM", "condition"), "df"] == 4  # (3 conditions - 1) x 2 phases


def test_boundary_mixture_p():
    """The issue's hand fit: LR 4.81 for two slope variances is p = .09 on chi2(2) and .037 on the
    mixture 1/4 chi2(0) + 1/2 chi2(1) + 1/4 chi2(2) (Self & Liang 1987)."""
    from scipy.stats import chi2

    from analysis.models.lrt import chibar_p

    assert chi2.sf(4.81, 2) == pytest.approx(0.090, abs=5e-4)
    assert chibar_p(4.81, 2) == pytest.approx(0.0367, abs=5e-4)
    assert chibar_p(0.0, 3) == 1.0 and chibar_p(3.84, 1) == pytest.approx(0.025, abs=5e-4)


def test_lmm_maximum_likelihood_matches_lme4_sleepstudy():
    """lme4: anova() of lmer(Reaction ~ Days + (Days | Subject), sleepstudy, REML = FALSE) against the
    model without Days (Dale Barr's lme4 course, 2023; lme4's vignette): the full model's AIC
    1763.939, BIC 1783.097, logLik -875.970; without Days AIC 1785, logLik -888; chi2(1) = 23.5,
    p = 1.23e-06. And (Days || Subject) by ML: AIC 1762.0, BIC 1778.0, logLik -876.00."""
    from scipy.stats import chi2
    from test_analysis_stats import _sleepstudy

    from analysis.models.lmm import fit_reml

    d = _sleepstudy()
    s = pd.factorize(d["Subject"])[0]
    terms = {"Subject": (s, None), "Days": (s, d["Days"].to_numpy(float))}
    X = np.column_stack([np.ones(180), d["Days"]])
    full = fit_reml(d["Reaction"], X, ["(Intercept)", "Days"], terms, correlated=True, reml=False)
    reduced = fit_reml(d["Reaction"], X[:, :1], ["(Intercept)"], terms, correlated=True, reml=False)
    assert full.aic == pytest.approx(1763.939, abs=2e-3) and full.bic == pytest.approx(1783.097, abs=2e-3)
    assert full.loglik == pytest.approx(-875.970, abs=1e-3)
    assert reduced.aic == pytest.approx(1785.5, abs=0.5) and reduced.loglik == pytest.approx(-888, abs=0.5)
    lr = 2 * (full.loglik - reduced.loglik)
    assert lr == pytest.approx(23.5, abs=0.05) and chi2.sf(lr, 1) == pytest.approx(1.23e-6, rel=0.01)
    ind = fit_reml(d["Reaction"], X, ["(Intercept)", "Days"], terms, reml=False)
    assert (ind.aic, ind.bic, ind.loglik) == pytest.approx((1762.0, 1778.0, -876.0), abs=0.05)


def test_a_cell_nobody_marked_is_called_separation_and_its_odds_ratio_does_not_overflow():
    """Two participants who marked nothing in the captured time of one viewing: that cell's log
    odds run off to -infinity; the report says so and prints the odds ratio without an overflow."""
    from analysis.apa import odds
    from analysis.models.mixed import separation

    data = pd.DataFrame({"type": pd.Categorical(["captured", "captured", "lstm", "lstm"]),
                         "phase": ["first", "repeated", "first", "repeated"], "k": [0, 3, 5, 6],
                         "n": [40, 40, 10, 10]})
    (w,) = separation(data)
    assert "no segment of captured in the first viewing was marked" in w
    assert separation(data.assign(k=[1, 3, 5, 6])) == []
    assert "every segment of lstm" in separation(data.assign(k=[1, 3, 10, 6]))[0]
    assert odds(-2000.0) == "< 1e\u2212300" and odds(2000.0) == "> 1e300" and odds(0.0) == "1.00"


def test_cluster_robust_ses_follow_the_overdispersion():
    """The GLMM's CR1 cluster-robust standard errors (by participant): about the model's where the
    segments are binomial, and clearly larger where each viewing has its own extra logit noise (sd
    1, overdispersion the binomial model does not have), for the effects within participants."""
    from scipy.special import expit
    from test_analysis_fit_property import BETA, _design, _terms

    from analysis.models.glmm import fit_laplace

    ratios = {}
    for od in (0.0, 1.0):
        r = []
        for seed in range(8):
            rng = np.random.default_rng(seed)
            p, i, t, ph, X, Z, groups = _design()
            b = rng.normal(0, 1, Z.shape[1]) * np.array([0.4, 0.3, 0.2])[groups]
            n = np.where(t == 1, 10, 20)
            k = rng.binomial(n, expit(X @ BETA + Z @ b + rng.normal(0, od, len(p)))).astype(float)
            fit = fit_laplace(k, n.astype(float), X, list("abcd"), _terms(p, i, t), clusters=p)
            assert fit.n_clusters == 12
            r.append(fit.se_robust / fit.se)
        ratios[od] = np.mean(r, axis=0)
    assert np.all((ratios[0.0] > 0.75) & (ratios[0.0] < 1.35)), ratios[0.0]
    assert np.all(ratios[1.0][2:] > 1.25), ratios[1.0]  # phase and its interaction: within participants
