"""Cumulative link mixed models of ordinal ratings (logit link), by Laplace approximation, as R's
``ordinal::clmm`` fits them with its default ``nAGQ = 1`` (Christensen 2019, "Cumulative link
models for ordinal regression with the R package ordinal"):

    P(Y_i <= j | u) = expit(theta_j - x_i' beta - z_i' Lambda u),   j = 1 .. K - 1,   u ~ N(0, I)

with thresholds theta_1 < ... < theta_(K-1) and independent random intercepts of crossed factors
(a participant's and an item's), Lambda their standard deviations. A rating on a 1-5 scale is
ordinal: the distances between its labels are not known to be equal, which the linear mixed model
of the scores (:mod:`analysis.judged.paradigms.rating`) assumes; this model assumes only their order.

For given parameters the conditional mode of u is found by Newton's method on
``f(u) = -sum_i log p_i(u) + |u|^2 / 2`` (p_i the probability of row i's rating; the logit
cumulative model is log-concave in the linear predictor, so f is convex), and the Laplace deviance
is ``D = 2 f(u*) + log|A|``, ``A = Lambda Z' W Z Lambda + I`` with ``W = -d^2 log p / d eta^2``.
D is minimized over (the first threshold and the log spacings of the others, beta, the sds) by
:func:`analysis.models.optimum.search` (L-BFGS-B from two starts on finite-difference gradients, the
boundary probe of each sd at 0, the derivative-free polish). Standard errors are from the Hessian
of D in (theta, beta, the sds off 0) (central differences), ``cov = 2 H^-1``.
The matrices are dense: a rating test has tens of participants and items.

Checked against ordinal's documented fit of its ``wine`` data (tests/test_analysis_clmm.py):
``clmm(rating ~ temp + contact + (1 | judge), data = wine)``: tempwarm 3.063, contactyes 1.835,
judge sd 1.131, logLik -81.57.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit


@dataclass
class ClmmFit:
    names: list[str]  # fixed effects (no intercept: the thresholds are it)
    beta: np.ndarray
    thresholds: np.ndarray  # theta_1 .. theta_(K-1)
    se_beta: np.ndarray
    se_thresholds: np.ndarray
    sd: dict[str, float]  # term -> random-intercept sd
    deviance: float  # -2 x the Laplace log-likelihood
    converged: bool
    n_obs: int
    levels: int  # K, the rating's categories
    warnings: list[str] = field(default_factory=list)

    @property
    def loglik(self) -> float:
        return -0.5 * self.deviance

    @property
    def n_params(self) -> int:
        return len(self.beta) + len(self.thresholds) + len(self.sd)

    @property
    def aic(self) -> float:
        return self.deviance + 2 * self.n_params


def _row_terms(a, b):
    """log p and its first two derivatives in eta, for p = F(a - eta) - F(b - eta) (a above b;
    a = +inf or b = -inf at the scale's ends), F the logistic distribution function."""
    Fa, Fb = expit(a), expit(b)
    fa, fb = Fa * (1 - Fa), Fb * (1 - Fb)
    p = np.maximum(Fa - Fb, 1e-300)
    d1 = -(fa - fb)  # dp / d eta
    d2 = fa * (1 - 2 * Fa) - fb * (1 - 2 * Fb)  # d2p / d eta2
    g = d1 / p
    return np.log(p), g, d2 / p - g * g


class _Model:
    def __init__(self, y, X, terms):
        self.y = np.asarray(y, int)  # categories 0 .. K-1
        self.X = np.ascontiguousarray(X, dtype=float)
        self.K = int(self.y.max()) + 1
        cols, groups = [], []
        for k, (codes, _) in enumerate(terms.values()):
            codes = np.asarray(codes, int)
            Zk = np.zeros((len(codes), int(codes.max()) + 1))
            Zk[np.arange(len(codes)), codes] = 1.0
            cols.append(Zk)
            groups += [k] * Zk.shape[1]
        self.Z = np.hstack(cols) if cols else np.zeros((len(self.y), 0))
        self.groups = np.asarray(groups, int)
        self.u = np.zeros(self.Z.shape[1])

    def unpack(self, x):
        K, p = self.K, self.X.shape[1]
        th = np.cumsum(np.concatenate([[x[0]], np.exp(x[1:K - 1])]))
        return th, x[K - 1:K - 1 + p], np.asarray(x[K - 1 + p:])

    def bounds_of(self, th):
        upper = np.concatenate([th, [np.inf]])[self.y]
        lower = np.concatenate([[-np.inf], th])[self.y]
        return upper, lower

    def deviance_at(self, th, beta, sd) -> float:
        upper, lower = self.bounds_of(th)
        lam = sd[self.groups] if len(sd) else np.zeros(0)
        ZL = self.Z * lam[None, :]
        eta0 = self.X @ beta
        u = self.u.copy()

        def f(u):
            lp, _, _ = _row_terms(upper - (eta0 + ZL @ u), lower - (eta0 + ZL @ u))
            return -lp.sum() + 0.5 * float(u @ u)

        fu = f(u)
        for _ in range(100):
            eta = eta0 + ZL @ u
            _, g, h = _row_terms(upper - eta, lower - eta)
            A = ZL.T @ ((-h)[:, None] * ZL) + np.eye(len(u))
            step = np.linalg.solve(A, ZL.T @ g - u)
            s = 1.0
            while True:
                new = u + s * step
                fn = f(new)
                if fn <= fu + 1e-12 * max(1.0, abs(fu)) or s < 1e-10:
                    break
                s /= 2
            moved = float(np.abs(new - u).max(initial=0.0))
            u, fu = new, fn
            if moved < 1e-10:
                break
        eta = eta0 + ZL @ u
        _, _, h = _row_terms(upper - eta, lower - eta)
        A = ZL.T @ ((-h)[:, None] * ZL) + np.eye(len(u))
        self.u = u
        return 2.0 * fu + float(np.linalg.slogdet(A)[1])

    def deviance(self, x) -> float:
        return self.deviance_at(*self.unpack(x))


def fit_clmm(y, X, names: list[str], terms: dict, *, starts=(1.0, 0.3)) -> ClmmFit:
    """The CLMM (module docstring) of ratings ``y`` (categories 0 .. K-1, every one observed),
    fixed-effects design ``X`` (no intercept column), random intercepts ``terms`` (name -> (level
    codes per row, None), as :func:`analysis.models.lmm.fit_reml` takes them)."""
    from analysis.models.optimum import search

    y = np.asarray(y, int)
    K = int(y.max()) + 1
    if y.min() < 0 or len(np.unique(y)) != K or K < 3:
        raise ValueError(f"ratings must use every category 0 .. K-1 of a scale of at least 3 (got {sorted(set(y))})")
    m = _Model(y, X, terms)
    p, t = m.X.shape[1], len(terms)
    cum = np.cumsum(np.bincount(y, minlength=K))[:-1] / len(y)
    th0 = np.log(cum / (1 - cum))  # the thresholds of the marginal proportions
    x_th = np.concatenate([[th0[0]], np.log(np.maximum(np.diff(th0), 1e-3))])
    points = [np.concatenate([x_th, np.zeros(p), np.full(t, s)]) for s in starts]
    bounded = np.arange(len(points[0])) >= K - 1 + p
    found = search(m.deviance, points, bounded, ftol=1e-12, gtol=1e-6)
    th, beta, sd = m.unpack(found.x)
    warnings = [found.disagreement] if found.disagreement else []
    free = sd > 0  # the sds off their bound enter the Hessian (their uncertainty widens beta's)

    def dev(v):
        full = sd.copy()
        full[free] = v[K - 1 + p:]
        return m.deviance_at(np.sort(v[:K - 1]), v[K - 1:K - 1 + p], full)

    H = _hessian(dev, np.concatenate([th, beta, sd[free]]))
    try:
        cov = 2.0 * np.linalg.inv(H)
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))[:K - 1 + p]
    except np.linalg.LinAlgError:
        se = np.full(K - 1 + p, math.nan)
        warnings.append("the Hessian is singular: no standard errors")
    m.deviance(found.x)  # the mode at the optimum again
    return ClmmFit(list(names), beta, th, se[K - 1:], se[:K - 1], dict(zip(terms, map(float, sd), strict=True)),
                   float(found.deviance), found.converged, len(y), K, warnings)


def _hessian(fun, x, h: float = 1e-4) -> np.ndarray:
    """The Hessian of ``fun`` at ``x`` by central differences."""
    n = len(x)
    H = np.zeros((n, n))
    f0 = fun(x)
    for i in range(n):
        for j in range(i, n):
            ei, ej = np.zeros(n), np.zeros(n)
            ei[i], ej[j] = h, h
            if i == j:
                H[i, i] = (fun(x + ei) - 2 * f0 + fun(x - ei)) / (h * h)
            else:
                H[i, j] = H[j, i] = (fun(x + ei + ej) - fun(x + ei - ej) - fun(x - ei + ej) + fun(x - ei - ej)) / (
                    4 * h * h)
    return H
