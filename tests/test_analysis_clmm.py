"""The cumulative link mixed model (analysis.models.clmm) against R's ordinal package, and its recovery
of known parameters on ratings of the study's shape."""

from __future__ import annotations

import numpy as np
import pytest

# ordinal's wine data (Randall 1989; as the ordinal package ships it, Rdatasets ordinal/wine.csv):
# response, rating (1-5), temp, contact, bottle, judge
WINE = """36,2,cold,no,1,1 48,3,cold,no,2,1 47,3,cold,yes,3,1 67,4,cold,yes,4,1 77,4,warm,no,5,1 60,4,warm,no,6,1
83,5,warm,yes,7,1 90,5,warm,yes,8,1 17,1,cold,no,1,2 22,2,cold,no,2,2 14,1,cold,yes,3,2 50,3,cold,yes,4,2
30,2,warm,no,5,2 51,3,warm,no,6,2 90,5,warm,yes,7,2 70,4,warm,yes,8,2 36,2,cold,no,1,3 50,3,cold,no,2,3
42,3,cold,yes,3,3 23,2,cold,yes,4,3 80,5,warm,no,5,3 81,5,warm,no,6,3 73,4,warm,yes,7,3 62,4,warm,yes,8,3
46,3,cold,no,1,4 27,2,cold,no,2,4 48,3,cold,yes,3,4 32,2,cold,yes,4,4 57,3,warm,no,5,4 37,2,warm,no,6,4
84,5,warm,yes,7,4 58,3,warm,yes,8,4 26,2,cold,no,1,5 45,3,cold,no,2,5 61,4,cold,yes,3,5 41,3,cold,yes,4,5
48,3,warm,no,5,5 41,3,warm,no,6,5 58,3,warm,yes,7,5 55,3,warm,yes,8,5 46,3,cold,no,1,6 30,2,cold,no,2,6
54,3,cold,yes,3,6 37,2,cold,yes,4,6 32,2,warm,no,5,6 60,4,warm,no,6,6 88,5,warm,yes,7,6 73,4,warm,yes,8,6
13,1,cold,no,1,7 19,1,cold,no,2,7 31,2,cold,yes,3,7 29,2,cold,yes,4,7 22,2,warm,no,5,7 43,3,warm,no,6,7
32,2,warm,yes,7,7 49,3,warm,yes,8,7 25,2,cold,no,1,8 32,2,cold,no,2,8 39,2,cold,yes,3,8 40,3,cold,yes,4,8
51,3,warm,no,5,8 45,3,warm,no,6,8 42,3,warm,yes,7,8 67,4,warm,yes,8,8 12,1,cold,no,1,9 29,2,cold,no,2,9
47,3,cold,yes,3,9 28,2,cold,yes,4,9 47,3,warm,no,5,9 38,2,warm,no,6,9 72,4,warm,yes,7,9 65,4,warm,yes,8,9"""


def _wine():
    d = [r.split(",") for r in WINE.split()]
    y = np.array([int(r[1]) - 1 for r in d])
    X = np.array([[r[2] == "warm", r[3] == "yes"] for r in d], float)
    return y, X, np.array([int(r[5]) - 1 for r in d])


def test_wine_matches_ordinals_clmm():
    """ordinal's documented fit (its clmm tutorial vignette) of
    clmm(rating ~ temp + contact + (1 | judge), data = wine): tempwarm 3.0630 (SE 0.5954),
    contactyes 1.8349 (0.5125), thresholds -1.6237, 1.5134, 4.2285, 6.0888 (SE 0.6824, 0.6044,
    0.8090, 0.9725), judge sd 1.131 (variance 1.279), logLik -81.57, AIC 177.13."""
    from analysis.models.clmm import fit_clmm

    y, X, judge = _wine()
    f = fit_clmm(y, X, ["tempwarm", "contactyes"], {"judge": (judge, None)})
    assert f.converged and f.levels == 5 and f.n_obs == 72
    assert f.beta == pytest.approx([3.0630, 1.8349], abs=5e-4)
    assert f.se_beta == pytest.approx([0.5954, 0.5125], abs=2e-3)
    assert f.thresholds == pytest.approx([-1.6237, 1.5134, 4.2285, 6.0888], abs=5e-4)
    assert f.se_thresholds == pytest.approx([0.6824, 0.6044, 0.8090, 0.9725], abs=3e-3)
    assert f.sd["judge"] == pytest.approx(1.131, abs=1e-3) and f.sd["judge"] ** 2 == pytest.approx(1.279, abs=2e-3)
    assert f.loglik == pytest.approx(-81.57, abs=5e-3) and f.aic == pytest.approx(177.13, abs=1e-2)


def test_known_parameters_are_recovered():
    """Ratings 1-5 of 3 conditions by 24 participants on 6 items (a rating test's shape), drawn from
    the model with known effects (0.8 and -0.6 log odds) and sds (participants 0.9, items 0.4): over
    5 data sets, the mean estimates within 0.2 of the effects and 0.25 of the sds."""
    from scipy.special import expit

    from analysis.models.clmm import fit_clmm

    th, beta, sds = np.array([-2.0, -0.5, 0.8, 2.2]), np.array([0.8, -0.6]), (0.9, 0.4)
    est = []
    for seed in range(5):
        rng = np.random.default_rng(seed)
        p, i, c = (g.ravel() for g in np.meshgrid(np.arange(24), np.arange(6), np.arange(3), indexing="ij"))
        X = np.column_stack([c == 1, c == 2]).astype(float)
        eta = X @ beta + rng.normal(0, sds[0], 24)[p] + rng.normal(0, sds[1], 6)[i]
        cum = expit(th[None, :] - eta[:, None])  # P(Y <= j)
        y = (rng.random(len(eta))[:, None] > cum).sum(1)
        f = fit_clmm(y, X, ["b1", "b2"], {"participant": (p, None), "item": (i, None)})
        est.append([*f.beta, f.sd["participant"], f.sd["item"]])
    m = np.mean(est, axis=0)
    assert m[:2] == pytest.approx(beta, abs=0.2)
    assert m[2:] == pytest.approx(sds, abs=0.25)


def test_bad_ratings_are_refused():
    from analysis.models.clmm import fit_clmm

    with pytest.raises(ValueError, match="every category"):
        fit_clmm(np.array([0, 2, 2, 0]), np.zeros((4, 1)), ["x"], {"g": (np.array([0, 0, 1, 1]), None)})
