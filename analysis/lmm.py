"""REML fits of linear mixed models whose random effects are independent variance components
(random intercepts of crossed factors, uncorrelated random slopes): lme4's penalized least squares
(Bates, Mächler, Bolker & Walker 2015, "Fitting Linear Mixed-Effects Models Using lme4", J. Stat.
Softw. 67(1), section 3), on sufficient statistics.

    y = X beta + Z b + e,   b ~ N(0, sigma^2 Lambda Lambda'),   e ~ N(0, sigma^2 I)

with Lambda diagonal: each random-effect term ``k`` has one relative standard deviation
``theta_k`` (its sd / the residual sd) for all its levels. For a given theta, the Cholesky factor L
of ``Lambda Z'Z Lambda + I`` and the fixed-effects block R_X give the profiled REML criterion

    d(theta) = log|L|^2 + log|R_X|^2 + (n - p) (1 + log(2 pi r^2 / (n - p)))

(r^2 the penalized residual sum of squares), minimized over theta >= 0 by bounded L-BFGS-B (lme4
uses BOBYQA; both reach a variance of exactly 0 on the boundary, which is what lme4's
``isSingular`` tests). Z'Z, Z'X, Z'y, X'X, X'y and y'y are formed once, so an evaluation costs one
dense Cholesky of q x q (q = random-effect levels, a few hundred here) whatever n is. Checked against
lme4 on its Penicillin (crossed intercepts) and sleepstudy (uncorrelated slopes) fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class LMMFit:
    names: list[str]  # fixed-effect columns
    beta: np.ndarray
    cov_beta: np.ndarray  # sigma^2 (R_X' R_X)^-1
    sigma2: float  # residual variance
    theta: dict[str, float]  # term -> its sd / the residual sd
    reml_criterion: float  # -2 x the REML log-likelihood at the optimum
    converged: bool
    message: str
    n_obs: int

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov_beta))

    @property
    def variances(self) -> dict[str, float]:
        """term -> its variance (sigma^2 theta^2)."""
        return {k: self.sigma2 * t * t for k, t in self.theta.items()}


def random_design(terms: dict[str, tuple[np.ndarray, np.ndarray | None]], n: int):
    """The sparse Z (n x q) and the term of each column, from term -> (level codes 0..L-1 per
    row, multiplier per row or None for 1: a slope's covariate)."""
    from scipy import sparse

    blocks, owner = [], []
    for name, (codes, mult) in terms.items():
        codes = np.asarray(codes)
        levels = int(codes.max()) + 1 if len(codes) else 0
        vals = np.ones(n) if mult is None else np.asarray(mult, float)
        blocks.append(sparse.csc_matrix((vals, (np.arange(n), codes)), shape=(n, levels)))
        owner += [name] * levels
    return sparse.hstack(blocks, format="csc"), owner


class _Profiled:
    """The profiled REML criterion of one model (module docstring) on its sufficient statistics.

    When several terms share one grouping factor (a participant's intercept and slopes), their
    columns form one small block per level with nothing between levels: ``Lambda Z'Z Lambda + I``
    is then factored block by block, and only the other terms' columns (the clips) by a dense
    Cholesky of their Schur complement, so an evaluation costs little more than that small one."""

    def __init__(self, y, X, Z, owner: list[str], terms: list[str], blocked: list[str]):
        self.n, self.p = X.shape
        self.terms = terms
        owner = np.array(owner)
        Zt = Z.T.tocsr()
        ZtZ = np.asarray((Zt @ Z).todense())
        ZtX = np.asarray(Zt @ X)
        Zty = np.asarray(Zt @ y).ravel()
        self.XtX, self.Xty, self.yty = X.T @ X, X.T @ y, float(y @ y)
        term_index = np.array([terms.index(o) for o in owner])
        if blocked:
            starts = [int(np.flatnonzero(owner == t)[0]) for t in blocked]
            levels = int((owner == blocked[0]).sum())
            idx = np.array(starts)[None, :] + np.arange(levels)[:, None]  # (levels, m): a level's columns
        else:
            idx = np.zeros((0, 0), int)
        dense = np.setdiff1d(np.arange(len(owner)), idx.ravel())
        self.idx, self.dense = idx, dense
        self.tp, self.td = term_index[idx], term_index[dense]
        self.Bpp = ZtZ[idx[:, :, None], idx[:, None, :]]  # (levels, m, m)
        self.Bpd = ZtZ[idx][:, :, dense]  # (levels, m, qd)
        self.Bdd = ZtZ[np.ix_(dense, dense)]
        self.Xp, self.Xd = ZtX[idx], ZtX[dense]  # (levels, m, p), (qd, p)
        self.yp, self.yd = Zty[idx], Zty[dense]

    def _factor(self, theta):
        lp, ld = theta[self.tp], theta[self.td]
        m = self.idx.shape[1]
        A = lp[:, :, None] * self.Bpp * lp[:, None, :] + np.eye(m)
        Lp = np.linalg.cholesky(A) if m else A
        W = np.linalg.solve(Lp, lp[:, :, None] * self.Bpd * ld[None, None, :]) if m else self.Bpd
        S = ld[:, None] * self.Bdd * ld[None, :] + np.eye(len(ld)) - np.einsum("jmd,jme->de", W, W)
        Ld = np.linalg.cholesky(S)
        logdet = 2.0 * (np.log(np.diagonal(Lp, axis1=1, axis2=2)).sum() + np.log(np.diag(Ld)).sum())
        return Lp, W, Ld, lp, ld, logdet

    @staticmethod
    def _forward(Lp, W, Ld, bp, bd):
        """L^-1 b for b split into its blocked part (levels, m[, k]) and dense part (qd[, k])."""
        from scipy.linalg import solve_triangular

        vec = bd.ndim == 1
        bp = bp[..., None] if vec else bp
        bd = bd[:, None] if vec else bd
        xp = np.linalg.solve(Lp, bp) if Lp.shape[1] else bp
        xd = solve_triangular(Ld, bd - np.einsum("jmd,jmk->dk", W, xp), lower=True)
        return (xp[..., 0], xd[:, 0]) if vec else (xp, xd)

    def solve(self, theta: np.ndarray):
        from scipy.linalg import cho_factor, cho_solve

        theta = np.asarray(theta, float)
        Lp, W, Ld, lp, ld, logdet_L = self._factor(theta)
        cup, cud = self._forward(Lp, W, Ld, lp * self.yp, ld * self.yd)
        Rp, Rd = self._forward(Lp, W, Ld, lp[:, :, None] * self.Xp, ld[:, None] * self.Xd)
        cu2 = float((cup * cup).sum() + cud @ cud)
        RtR = np.einsum("jmk,jml->kl", Rp, Rp) + Rd.T @ Rd
        RtC = np.einsum("jmk,jm->k", Rp, cup) + Rd.T @ cud
        RX = cho_factor(self.XtX - RtR, lower=True)
        rhs = self.Xty - RtC
        beta = cho_solve(RX, rhs)
        r2 = max(self.yty - cu2 - rhs @ beta, 1e-300)
        logdet_RX = 2.0 * np.log(np.abs(np.diag(RX[0]))).sum()
        return beta, r2, logdet_L, logdet_RX, RX

    def criterion(self, theta: np.ndarray) -> float:
        _, r2, ld_l, ld_x, _ = self.solve(theta)
        df = self.n - self.p
        return float(ld_l + ld_x + df * (1.0 + math.log(2.0 * math.pi * r2 / df)))


def _blocked(terms: dict) -> list[str]:
    """The terms of the grouping factor with the most levels that more than one term shares (a
    participant's intercept and slopes), or of the largest factor; [] when there is one term."""
    groups: dict[bytes, list[str]] = {}
    for name, (codes, _) in terms.items():
        groups.setdefault(np.asarray(codes).tobytes(), []).append(name)
    if len(terms) < 2:
        return []
    best = max(groups.values(), key=lambda g: (int(np.asarray(terms[g[0]][0]).max()) + 1, len(g)))
    return best


def fit_reml(y, X, names: list[str], terms: dict[str, tuple[np.ndarray, np.ndarray | None]],
             start: float = 1.0) -> LMMFit:
    """REML fit of ``y = X beta + Z b + e`` (module docstring); ``terms``: see :func:`random_design`."""
    from scipy.linalg import cho_solve
    from scipy.optimize import minimize

    y, X = np.asarray(y, float), np.asarray(X, float)
    Z, owner = random_design(terms, len(y))
    prof = _Profiled(y, X, Z, owner, list(terms), _blocked(terms))
    k = len(terms)
    bounds = [(0.0, None)] * k
    res = minimize(prof.criterion, np.full(k, start), method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": 500, "ftol": 1e-14, "gtol": 1e-9})
    # polished by a bounded simplex from there: the criterion is flat along a factor with few levels
    polish = minimize(prof.criterion, res.x, method="Nelder-Mead", bounds=bounds,
                      options={"xatol": 1e-7, "fatol": 1e-10, "maxiter": 200 * k, "initial_simplex": _simplex(res.x)})
    # converged: the simplex found no lower point within its tolerance around the optimum kept
    x, converged = (polish.x, bool(polish.success)) if polish.fun <= res.fun else (res.x, res.success or polish.success)
    message = f"L-BFGS-B: {res.message}; Nelder-Mead: {polish.message}"
    theta = np.where(x < 1e-8, 0.0, x)  # the boundary, where the optimizer stopped within its step
    beta, r2, ld_l, ld_x, RX = prof.solve(theta)
    df = len(y) - X.shape[1]
    sigma2 = r2 / df
    cov = sigma2 * cho_solve(RX, np.eye(X.shape[1]))
    return LMMFit(list(names), beta, cov, float(sigma2), dict(zip(terms, map(float, theta), strict=True)),
                  prof.criterion(theta), converged, message, len(y))


def _simplex(x: np.ndarray) -> np.ndarray:
    """A small simplex around ``x`` (1% of each coordinate, at least 1e-3), inside theta >= 0."""
    steps = np.maximum(np.abs(x) * 0.01, 1e-3)
    return np.vstack([x, x + np.diag(steps)])
