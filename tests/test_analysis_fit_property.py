"""The mixed models' fits reach the maximum of their likelihood on data of the study's own shape
(issue 36): participants x items x type (captured, a condition) x phase, simulated with known
standard deviations that are large, small and 0. Each fit is checked against an independent fit
written here with plain dense matrices, its own optimizer and its own starts: the project's
log-likelihood is never lower by more than 1e-6. The known sds are recovered on average.

The independent fits: the GLMM's Laplace deviance (lme4's nAGQ = 1, the binomial coefficients
included) from a dense PIRLS, minimized by BFGS over (theta, beta) with theta unconstrained (the
deviance is even in each theta, so |theta| is the sd and no bound can hold the search), from two
starts, then Nelder-Mead; the LMM's maximum-likelihood deviance from the dense marginal covariance
(beta and sigma^2 profiled out by generalized least squares), the same way.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.special import expit, gammaln

PARTICIPANTS, ITEMS = 12, 4
BETA = np.array([-2.2, 1.4, 0.1, -0.4])  # intercept (captured, first), model, repeated, model x repeated
SEGMENTS = {"captured": 20, "model": 10}
#: (participant sd, slope sd, item sd) on the logit scale, cycled over the data sets
SDS = [(0.8, 0.6, 0.5), (0.3, 0.0, 0.0), (0.0, 0.8, 0.3), (0.15, 0.15, 0.0), (0.0, 0.0, 0.0), (0.6, 0.2, 0.0),
       (0.05, 0.5, 0.6), (0.4, 0.4, 0.05)]
N_GLMM, N_LMM = 104, 48


def _design():
    """Rows of the study's shape: participant, item, type (0 captured, 1 model), phase (0, 1)."""
    grid = np.array(np.meshgrid(np.arange(PARTICIPANTS), np.arange(ITEMS), [0, 1], [0, 1], indexing="ij"))
    p, i, t, ph = (g.ravel() for g in grid)
    X = np.column_stack([np.ones(len(p)), t, ph, t * ph]).astype(float)
    Z = np.zeros((len(p), 2 * PARTICIPANTS + ITEMS))
    Z[np.arange(len(p)), p] = 1.0  # participant intercepts
    Z[np.arange(len(p)), PARTICIPANTS + p] = t  # by-participant slope of the model against captured
    Z[np.arange(len(p)), 2 * PARTICIPANTS + i] = 1.0  # item intercepts
    groups = np.repeat([0, 1, 2], [PARTICIPANTS, PARTICIPANTS, ITEMS])  # column -> its sd
    return p, i, t, ph, X, Z, groups


def _simulate(seed: int, sds):
    rng = np.random.default_rng(seed)
    p, i, t, ph, X, Z, groups = _design()
    b = rng.normal(0.0, 1.0, Z.shape[1]) * np.asarray(sds)[groups]
    n = np.where(t == 1, SEGMENTS["model"], SEGMENTS["captured"]).astype(float)
    k = rng.binomial(n.astype(int), expit(X @ BETA + Z @ b)).astype(float)
    return p, i, t, ph, X, Z, groups, k, n


def _independent_glmm(k, n, X, Z, groups) -> float:
    """The largest Laplace log-likelihood found by the dense fit (module docstring)."""
    q, nt, nb = Z.shape[1], int(groups.max()) + 1, X.shape[1]
    logc = float((gammaln(n + 1) - gammaln(k + 1) - gammaln(n - k + 1)).sum())
    warm = {"u": np.zeros(q)}

    def deviance(par):
        lam = np.abs(par[:nt])[groups]
        ZL, eta0 = Z * lam, X @ par[nt:]
        u = warm["u"]

        def f(u):
            eta = eta0 + ZL @ u
            return -(k @ eta - n @ np.logaddexp(0.0, eta) + logc) + 0.5 * u @ u

        fu = f(u)
        for _ in range(100):
            mu = expit(eta0 + ZL @ u)
            A = ZL.T @ ((n * mu * (1 - mu))[:, None] * ZL) + np.eye(q)
            step = np.linalg.solve(A, ZL.T @ (k - n * mu) - u)
            s = 1.0
            while True:
                new = u + s * step
                fn = f(new)
                if fn <= fu + 1e-13 * abs(fu) or s < 1e-12:
                    break
                s /= 2
            moved = np.abs(new - u).max()
            u, fu = new, fn
            if moved < 1e-10:
                break
        mu = expit(eta0 + ZL @ u)
        A = ZL.T @ ((n * mu * (1 - mu))[:, None] * ZL) + np.eye(q)
        warm["u"] = u
        return 2.0 * fu + np.linalg.slogdet(A)[1]

    beta0 = np.zeros(nb)  # the logistic regression without random effects, by Newton's method
    for _ in range(50):
        mu = expit(X @ beta0)
        beta0 = beta0 + np.linalg.solve(X.T @ ((n * mu * (1 - mu))[:, None] * X), X.T @ (k - n * mu))
    ends = []
    for s0 in (0.4, 1.2):
        warm["u"] = np.zeros(q)
        ends.append(minimize(deviance, np.concatenate([np.full(nt, s0), beta0]), method="BFGS",
                             options={"gtol": 1e-6}))
    best = min(ends, key=lambda r: r.fun)
    polished = minimize(deviance, best.x, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-9, "maxfev": 1500})
    return -0.5 * min(best.fun, polished.fun)


def independent_lmm(y, X, Z, groups, reml: bool = False) -> float:
    """The largest ML (or REML) log-likelihood found by the dense fit (module docstring): for
    V = I + Z L L' Z' (the marginal covariance / sigma^2, L = diag(theta)), log|V| = log|M| and
    V^-1 = I - Z L M^-1 L Z' with M = I + L Z' Z L (the matrix determinant lemma and Woodbury's
    identity, in q dimensions); REML adds log|X' V^-1 X| and has n - p for n."""
    nt, nobs, q = int(groups.max()) + 1, len(y), Z.shape[1]
    df = nobs - X.shape[1] if reml else nobs
    ZtZ, ZtX, Zty, XtX, Xty, yty = Z.T @ Z, Z.T @ X, Z.T @ y, X.T @ X, X.T @ y, y @ y

    def deviance(theta):
        lam = np.abs(theta)[groups]
        M = np.eye(q) + lam[:, None] * ZtZ * lam[None, :]
        C = np.linalg.cholesky(M)
        a, b = np.linalg.solve(C, lam[:, None] * ZtX), np.linalg.solve(C, lam * Zty)
        XVX, XVy, yVy = XtX - a.T @ a, Xty - a.T @ b, yty - b @ b
        beta = np.linalg.solve(XVX, XVy)
        s2 = (yVy - XVy @ beta) / df
        extra = np.linalg.slogdet(XVX)[1] if reml else 0.0
        return 2.0 * np.log(np.diag(C)).sum() + extra + df * (1.0 + np.log(2.0 * np.pi * s2))

    best = np.inf
    for s0 in (0.3, 1.0):
        r = minimize(deviance, np.full(nt, s0), method="BFGS", options={"gtol": 1e-8})
        r2 = minimize(deviance, r.x, method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-10, "maxfev": 3000})
        best = min(best, r.fun, r2.fun)
    return -0.5 * best


def _terms(p, i, t):
    return {"participant": (p, None), "slope: model - captured": (p, t.astype(float)), "item": (i, None)}


@pytest.fixture(scope="module")
def glmm_fits():
    from analysis.models.glmm import fit_laplace

    out = []
    for seed in range(N_GLMM):
        sds = SDS[seed % len(SDS)]
        p, i, t, ph, X, Z, groups, k, n = _simulate(seed, sds)
        fit = fit_laplace(k, n, X, ["b0", "b1", "b2", "b3"], _terms(p, i, t), se="schur")
        out.append((seed, sds, fit, _independent_glmm(k, n, X, Z, groups)))
    return out


def test_every_reduced_model_of_a_likelihood_ratio_test_reaches_its_maximum():
    """The type x phase test's reduced model (no interaction), fitted from its own starts as
    analysis.models.lrt fits it, on every 8th data set: never below the independent fit by 1e-6."""
    from analysis.models.glmm import fit_laplace

    short = []
    for seed in range(0, N_GLMM, 8):
        sds = SDS[seed % len(SDS)]
        p, i, t, ph, X, Z, groups, k, n = _simulate(seed, sds)
        reduced = X[:, :3]
        fit = fit_laplace(k, n, reduced, ["b0", "b1", "b2"], _terms(p, i, t), se="schur")
        indep = _independent_glmm(k, n, reduced, Z, groups)
        if fit.loglik < indep - 1e-6:
            short.append((seed, sds, indep - fit.loglik, fit.theta))
    assert short == []


def test_every_glmm_fit_reaches_the_maximum(glmm_fits):
    short = [(seed, sds, round(indep - fit.loglik, 6), fit.theta) for seed, sds, fit, indep in glmm_fits
             if fit.loglik < indep - 1e-6]
    assert len(glmm_fits) >= 100 and short == []


def test_the_known_sds_are_recovered_on_average(glmm_fits):
    """Per true sd, the mean estimate over the data sets that have it lies within 0.1 + 25% of the
    truth (maximum-likelihood sds are biased low, by about sqrt(1 - p / G) with G = 12 participants
    and p = 4 fixed effects; the item's from 4 items within 0.25 + 25%); a true 0 averages below 0.1
    (the participants') or 0.15 (the item's)."""
    names = ["participant", "slope: model - captured", "item"]
    for j, name in enumerate(names):
        item = name == "item"
        for true in sorted({sds[j] for sds in SDS}):
            est = float(np.mean([fit.theta[name] for _, sds, fit, _ in glmm_fits if sds[j] == true]))
            if true == 0.0:
                assert est < (0.15 if item else 0.1), (name, est)
            else:
                assert abs(est - true) < (0.25 if item else 0.1) + 0.25 * true, (name, true, est)


def test_every_lmm_fit_reaches_the_maximum():
    """The LMM (maximum likelihood, the fit its likelihood-ratio tests compare) on rates of the
    same shape: never below the independent dense fit by more than 1e-6."""
    from analysis.models.lmm import fit_reml

    short = []
    for seed in range(N_LMM):
        sds = SDS[seed % len(SDS)]
        rng = np.random.default_rng(1000 + seed)
        p, i, t, ph, X, Z, groups = _design()
        b = rng.normal(0.0, 1.0, Z.shape[1]) * (0.1 * np.asarray(sds))[groups]
        y = X @ np.array([0.03, 0.25, 0.0, -0.05]) + Z @ b + rng.normal(0.0, 0.08, len(p))
        fit = fit_reml(y, X, ["b0", "b1", "b2", "b3"], _terms(p, i, t), reml=False)
        indep = independent_lmm(y, X, Z, groups)
        if fit.loglik < indep - 1e-6:
            short.append((seed, sds, indep - fit.loglik, fit.theta))
    assert short == []
