"""REML fits of linear mixed models whose random effects are independent variance components
(random intercepts of crossed factors, uncorrelated random slopes): lme4's penalized least squares
(Bates, Mächler, Bolker & Walker 2015, "Fitting Linear Mixed-Effects Models Using lme4", J. Stat.
Softw. 67(1), section 3), on sufficient statistics.

    y = X beta + Z b + e,   b ~ N(0, sigma^2 Lambda Lambda'),   e ~ N(0, sigma^2 I)

with Lambda diagonal: each random-effect term ``k`` has one relative standard deviation
``theta_k`` (its sd / the residual sd) for all its levels. For a given theta, the Cholesky factor L
of ``Lambda Z'Z Lambda + I`` and the fixed-effects block R_X give the profiled REML criterion

    d(theta) = log|L|^2 + log|R_X|^2 + (n - p) (1 + log(2 pi r^2 / (n - p)))

(r^2 the penalized residual sum of squares), minimized over theta >= 0 by
:func:`analysis.models.optimum.search`: bounded L-BFGS-B from several starts, a probe of every theta at 0
(the criterion is even in theta, so a gradient method cannot leave 0 once there) and a
derivative-free polish (NLopt's Nelder-Mead and BOBYQA; lme4 uses BOBYQA). A variance can end at
exactly 0 on the boundary, which is what lme4's ``isSingular`` tests.
Z'Z, Z'X, Z'y, X'X, X'y and y'y are formed once, so an evaluation costs one
dense Cholesky of q x q (q = random-effect levels, a few hundred here) whatever n is. Checked against
lme4 on its Penicillin (crossed intercepts) and sleepstudy (uncorrelated slopes) fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Generic starts of every fit (relative sds, all terms alike), beside the caller's.
STARTS = (1.0, 0.25)
#: A relative parameter (a random effect's sd / the residual sd, or a diagonal element of the
#: block's covariance factor) below this is on its bound: the fit is singular (lme4's isSingular).
SINGULAR_TOL = 1e-4


@dataclass
class LMMFit:
    names: list[str]  # fixed-effect columns
    beta: np.ndarray
    cov_beta: np.ndarray  # sigma^2 (R_X' R_X)^-1
    sigma2: float  # residual variance
    theta: dict[str, float]  # term -> its sd / the residual sd
    reml_criterion: float  # -2 x the REML log-likelihood at the optimum (the ML deviance when not reml)
    converged: bool
    message: str
    n_obs: int
    block: list[str] = field(default_factory=list)  # the terms sharing the largest grouping factor
    block_factor: np.ndarray | None = None  # their relative covariance factor T (correlated fits only)
    reml: bool = True  # False: a maximum-likelihood fit
    starts: list = field(default_factory=list)  # analysis.models.optimum.StartResult: what each start reached
    disagreement: str | None = None  # why the starts disagree, or None

    @property
    def n_params(self) -> int:
        """Fixed effects, variance parameters and the residual variance."""
        k = len(self.theta) + (len(self.block) * (len(self.block) - 1) // 2 if self.block_factor is not None else 0)
        return len(self.beta) + k + 1

    @property
    def loglik(self) -> float:
        return -0.5 * self.reml_criterion

    @property
    def aic(self) -> float:
        return self.reml_criterion + 2 * self.n_params

    @property
    def bic(self) -> float:
        return self.reml_criterion + math.log(self.n_obs) * self.n_params

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov_beta))

    @property
    def variances(self) -> dict[str, float]:
        """term -> its variance (sigma^2 theta^2)."""
        return {k: self.sigma2 * t * t for k, t in self.theta.items()}

    @property
    def singular(self) -> list[str]:
        """The block's terms whose part of the factor's diagonal is 0 (lme4's isSingular: a
        relative parameter on its lower bound, within :data:`SINGULAR_TOL`), or the independent
        terms at 0."""
        if self.block_factor is None:
            return [k for k, t in self.theta.items() if t < SINGULAR_TOL]
        diag = np.abs(np.diag(self.block_factor))
        dense = [k for k, t in self.theta.items() if k not in self.block and t < SINGULAR_TOL]
        return [k for k, d in zip(self.block, diag, strict=True) if d < SINGULAR_TOL] + dense

    @property
    def correlations(self) -> dict[tuple[str, str], float]:
        """(term, term) -> correlation of their effects (correlated fits; {} otherwise)."""
        if self.block_factor is None:
            return {}
        c = self.block_factor @ self.block_factor.T
        sd = np.sqrt(np.diag(c))
        out = {}
        for i in range(len(self.block)):
            for j in range(i):
                out[(self.block[i], self.block[j])] = float(c[i, j] / (sd[i] * sd[j])) if sd[i] * sd[j] > 0 else 0.0
        return out


def as_float_array(a) -> np.ndarray:
    """``a`` as a C-ordered float64 array: the fits' sums then run in one order whatever made the
    array (pandas 3's ``DataFrame.to_numpy`` returns Fortran order where pandas 2 returned C order,
    and a different order of summation moves the last bits, and with them an optimizer's path)."""
    return np.ascontiguousarray(a, dtype=np.float64)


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
    Cholesky of their Schur complement, so an evaluation costs little more than that small one.
    The block's relative covariance factor is an m x m lower-triangular T, the same for every
    level: diagonal for independent terms, full for correlated ones (lme4's ``(1 + x | g)``)."""

    def __init__(self, y, X, Z, owner: list[str], terms: list[str], blocked: list[str]):
        self.n, self.p = X.shape
        self.terms, self.blocked = terms, blocked
        self.dense_terms = [t for t in terms if t not in blocked]
        owner = np.array(owner)
        Zt = Z.T.tocsr()
        ZtZ = np.asarray((Zt @ Z).todense())
        ZtX = np.asarray(Zt @ X)
        Zty = np.asarray(Zt @ y).ravel()
        self.XtX, self.Xty, self.yty = X.T @ X, X.T @ y, float(y @ y)
        if blocked:
            starts = [int(np.flatnonzero(owner == t)[0]) for t in blocked]
            levels = int((owner == blocked[0]).sum())
            idx = np.array(starts)[None, :] + np.arange(levels)[:, None]  # (levels, m): a level's columns
        else:
            idx = np.zeros((0, 0), int)
        dense = np.setdiff1d(np.arange(len(owner)), idx.ravel())
        self.m = idx.shape[1]
        self.td = np.array([self.dense_terms.index(o) for o in owner[dense]], int)
        self.Bpp = ZtZ[idx[:, :, None], idx[:, None, :]]  # (levels, m, m)
        self.Bpd = ZtZ[idx][:, :, dense]  # (levels, m, qd)
        self.Bdd = ZtZ[np.ix_(dense, dense)]
        self.Xp, self.Xd = ZtX[idx], ZtX[dense]  # (levels, m, p), (qd, p)
        self.yp, self.yd = Zty[idx], Zty[dense]

    def _factor(self, T, theta_d):
        """The blocks of L (module docstring): Lp^-1 per level of the blocked factor (the inverse of
        each small triangular factor, so that every solve with it is one batched product), W, and
        the dense part's Cholesky factor Ld."""
        ld = theta_d[self.td] if len(self.td) else np.zeros(0)
        m = self.m
        if m:
            if np.any(np.tril(T, -1)):  # correlated terms: T full lower-triangular
                A = np.einsum("ba,jbc,cd->jad", T, self.Bpp, T) + np.eye(m)
                TB = np.einsum("ba,jbd->jad", T, self.Bpd)
            else:  # independent terms: T diagonal, a scaling
                t = np.diag(T)
                A = self.Bpp * (t[:, None] * t[None, :]) + np.eye(m)
                TB = self.Bpd * t[None, :, None]
            Lp = np.linalg.cholesky(A)
            Li = np.linalg.inv(Lp)
            W = Li @ (TB * ld[None, None, :])
        else:
            Lp, Li, W = np.zeros((0, 0, 0)), np.zeros((0, 0, 0)), np.zeros((0, 0, len(ld)))
        Wf = W.reshape(W.shape[0] * W.shape[1], W.shape[2])
        S = ld[:, None] * self.Bdd * ld[None, :] + np.eye(len(ld)) - Wf.T @ Wf
        Ld = np.linalg.cholesky(S)
        logdet = 2.0 * (np.log(np.diagonal(Lp, axis1=1, axis2=2)).sum() + np.log(np.diag(Ld)).sum())
        return Li, W, Ld, ld, logdet

    @staticmethod
    def _forward(Li, W, Ld, bp, bd):
        """L^-1 b for b split into its blocked part (levels, m[, k]) and dense part (qd[, k])."""
        from scipy.linalg import solve_triangular

        vec = bd.ndim == 1
        bp = bp[..., None] if vec else bp
        bd = bd[:, None] if vec else bd
        xp = Li @ bp if Li.shape[1] else bp
        rd = bd - W.reshape(W.shape[0] * W.shape[1], W.shape[2]).T @ xp.reshape(xp.shape[0] * xp.shape[1], xp.shape[2])
        xd = solve_triangular(Ld, rd, lower=True) if len(rd) else rd  # scipy < 1.12 refuses an empty one
        return (xp[..., 0], xd[:, 0]) if vec else (xp, xd)

    def solve(self, T, theta_d):
        from scipy.linalg import cho_factor, cho_solve

        Li, W, Ld, ld, logdet_L = self._factor(T, theta_d)
        Tt = T.T
        cup, cud = self._forward(Li, W, Ld, np.einsum("ab,jb->ja", Tt, self.yp), ld * self.yd)
        Rp, Rd = self._forward(Li, W, Ld, np.einsum("ab,jbk->jak", Tt, self.Xp), ld[:, None] * self.Xd)
        cu2 = float((cup * cup).sum() + cud @ cud)
        Rf = Rp.reshape(Rp.shape[0] * Rp.shape[1], Rp.shape[2])
        RtR = Rf.T @ Rf + Rd.T @ Rd
        RtC = Rf.T @ cup.reshape(-1) + Rd.T @ cud
        RX = cho_factor(self.XtX - RtR, lower=True)
        rhs = self.Xty - RtC
        beta = cho_solve(RX, rhs)
        r2 = max(self.yty - cu2 - rhs @ beta, 1e-300)
        logdet_RX = 2.0 * np.log(np.abs(np.diag(RX[0]))).sum()
        return beta, r2, logdet_L, logdet_RX, RX

    def criterion_at(self, T, theta_d, reml: bool = True) -> float:
        """-2 x the profiled REML log-likelihood, or with ``reml=False`` the ML deviance
        ``log|L|^2 + n (1 + log(2 pi r^2 / n))``."""
        _, r2, ld_l, ld_x, _ = self.solve(T, theta_d)
        if not reml:
            return float(ld_l + self.n * (1.0 + math.log(2.0 * math.pi * r2 / self.n)))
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
             start: float | dict[str, float] = 1.0, correlated: bool = False, max_iter: int = 400,
             reml: bool = True, starts=STARTS, polish: bool = True) -> LMMFit:
    """REML fit of ``y = X beta + Z b + e`` (module docstring); ``terms``: see :func:`random_design`.
    ``correlated``: the terms that share the largest grouping factor get a full covariance matrix
    (lme4's ``(1 + x | g)``) instead of independent variances (``(1 + x || g)``). ``max_iter``:
    L-BFGS-B's iterations (the simplex gets half as many per parameter); a fit that needs more
    says it did not converge. ``start``: the relative sds to start from (one for all, or per term).
    ``reml=False``: maximum likelihood instead (lme4's ``REML = FALSE``;
    the fit to compare models that differ in their fixed effects by likelihood ratio)."""
    from scipy.linalg import cho_solve

    from analysis.models.optimum import search

    y, X = as_float_array(y), as_float_array(X)
    Z, owner = random_design(terms, len(y))
    blocked = _blocked(terms)
    prof = _Profiled(y, X, Z, owner, list(terms), blocked)
    m = len(blocked)
    correlated = correlated and m > 1
    rows, cols = np.tril_indices(m)
    n_block = len(rows) if correlated else m
    d_index = [list(terms).index(t) for t in prof.dense_terms]
    b_index = [list(terms).index(t) for t in blocked]

    def unpack(x):
        T = np.zeros((m, m))
        if correlated:
            T[rows, cols] = x[:n_block]
        else:
            T[np.arange(m), np.arange(m)] = x[:n_block]
        return T, np.asarray(x[n_block:], float)

    def criterion(x):
        # far from the optimum (a relative sd of 1e8, where a line search can step) the factor loses
        # its precision and is no longer positive definite: +inf makes the search step back
        try:
            value = prof.criterion_at(*unpack(x), reml)
        except (np.linalg.LinAlgError, ValueError, OverflowError):
            return math.inf
        return value if math.isfinite(value) else math.inf

    def first(name):  # a term's relative sd to start from (``start``: one for all, or per term)
        return float(start.get(name, 1.0)) if isinstance(start, dict) else float(start)

    def point(values):  # the parameter vector of relative sds (term -> sd), off-diagonals 0
        b = np.array([values(t) for t in blocked])
        return np.concatenate([(np.diag(b)[rows, cols] if correlated else b), [values(t) for t in prof.dense_terms]])

    # the caller's start, and the first generic one that differs from it
    points = [point(first)] + [point(lambda _t, g=g: g) for g in starts if not np.all(point(first) == g)][:1]
    bounded = np.array([(not correlated or rows[i] == cols[i]) for i in range(n_block)] + [True] * len(d_index))
    found = search(criterion, points, bounded, max_iter=max_iter, ftol=1e-12, gtol=1e-7, polish=polish)
    x, converged = found.x, found.converged
    message = f"L-BFGS-B with boundary probes ({len(found.starts)} start(s), {found.evaluations} evaluations" + (
        f", polished by {' and '.join(found.polished)})" if found.polished else
        ", the starts agree: no polish needed)" if found.confirmed else ")")
    if found.disagreement:
        message += f"; {found.disagreement}"
    T, theta_d = unpack(x)
    beta, r2, ld_l, ld_x, RX = prof.solve(T, theta_d)
    df = len(y) - X.shape[1] if reml else len(y)
    sigma2 = r2 / df
    cov = sigma2 * cho_solve(RX, np.eye(X.shape[1]))
    theta = dict.fromkeys(terms, 0.0)
    for k, t in zip(b_index, np.sqrt(np.diag(T @ T.T)), strict=True):
        theta[list(terms)[k]] = float(t)
    for k, t in zip(d_index, theta_d, strict=True):
        theta[list(terms)[k]] = float(t)
    return LMMFit(list(names), beta, cov, float(sigma2), theta, prof.criterion_at(T, theta_d, reml), converged, message,
                  len(y), block=list(blocked), block_factor=T if correlated else None, reml=reml, starts=found.starts,
                  disagreement=found.disagreement)
