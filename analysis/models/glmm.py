"""Binomial generalized linear mixed models (logit link) by Laplace approximation, as lme4's
``glmer`` fits them with its default ``nAGQ = 1`` (Bates, Mächler, Bolker & Walker 2015, J. Stat.
Softw. 67(1), section 3.6), with the random-effect terms of :mod:`analysis.models.lmm`: independent
variance components (intercepts of crossed factors, uncorrelated slopes):

    k_i ~ Binomial(n_i, mu_i),   logit(mu) = X beta + Z Lambda u,   u ~ N(0, I)

with Lambda diagonal (each term's standard deviation on the logit scale, theta, for all its
levels). For given (theta, beta) the conditional mode u* of the random effects is found by
penalized iteratively reweighted least squares (Newton's method on
``f(u) = -log p(k | u) + |u|^2 / 2``, with step halving), and the Laplace approximation of the
deviance is

    D(theta, beta) = 2 f(u*) + log |A|,   A = Lambda Z' W Z Lambda + I,   W = diag(n mu (1 - mu)) at u*

(the binomial coefficients included, as in lme4's ``logLik``). D is minimized over (theta >= 0,
beta) by :func:`analysis.models.optimum.search`: bounded L-BFGS-B with its exact gradient from several
starts, a probe of every sd at 0 (D is even in each theta, so its derivative there is 0 and a
gradient method cannot leave the bound; the probe evaluates D off it), and a derivative-free
polish (NLopt's Nelder-Mead, then BOBYQA, as lme4 runs them). At the mode u* the gradient of f in
u is zero, so the first part's derivative is that at fixed u, and ``d log|A| = tr(A^-1 dA)`` needs
only the diagonal of ``Z Lambda A^-1 Lambda Z'`` (one leverage per row) and the derivative of u* by
implicit differentiation (:meth:`_Model.gradient`). lme4 runs Nelder-Mead and BOBYQA without
derivatives alone; on a report's data (64 000 rows, 13 parameters) that takes minutes where the
gradient method takes seconds. Checked against lme4's ``cbpp`` fit, the gradient against finite
differences, and on 100 simulated studies against an independent dense Laplace fit
(tests/test_analysis_fit_property.py).

The fixed effects' covariance is, as lme4's default ``use.hessian = TRUE``, from the Hessian of D
over (theta, beta) (forward differences of the exact gradient; the variances on their bound 0 are
held there), ``cov(beta) = 2 H^-1``; with ``se="schur"`` it is the inverse of the Schur complement
``X' W X - X' W Z Lambda A^-1 Lambda Z' W X`` at the optimum (lme4's ``use.hessian = FALSE``).
Convergence is judged as lme4's ``checkConv`` does: the largest component of ``H^-1 g`` (the
gradient scaled by the Hessian) below 0.002; and, beyond lme4's check, no sd at 0 may lower D by
leaving its bound (the probe).

Random-effect terms that share one grouping factor (a participant's intercept and slopes) are
factored block by block, the others (the items) by a dense Cholesky of their Schur complement, so
each Newton step costs little more than forming Z' W Z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import expit, gammaln

from analysis.models.lmm import SINGULAR_TOL, _blocked, as_float_array

#: lme4's ``check.conv.grad`` tolerance on the Hessian-scaled gradient.
CONVERGENCE_TOL = 2e-3


@dataclass
class GLMMFit:
    names: list[str]  # fixed-effect columns
    beta: np.ndarray  # logit scale
    cov_beta: np.ndarray
    theta: dict[str, float]  # term -> its sd on the logit scale
    deviance: float  # -2 x the Laplace log-likelihood
    converged: bool
    message: str
    n_obs: int
    scaled_gradient: float = math.nan  # max |H^-1 g| at the optimum (lme4's convergence check)
    se_method: str = "hessian"
    warnings: list[str] = field(default_factory=list)
    pearson_dispersion: float = math.nan  # sum of squared Pearson residuals / (rows - parameters)
    starts: list = field(default_factory=list)  # analysis.models.optimum.StartResult: what each start reached
    disagreement: str | None = None  # why the starts disagree, or None
    cov_robust: np.ndarray | None = None  # cluster-robust (CR1) covariance of beta, with ``clusters``
    n_clusters: int = 0

    @property
    def se_robust(self) -> np.ndarray | None:
        return None if self.cov_robust is None else np.sqrt(np.diag(self.cov_robust))

    @property
    def se(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov_beta))

    @property
    def variances(self) -> dict[str, float]:
        return {k: t * t for k, t in self.theta.items()}

    @property
    def loglik(self) -> float:
        return -0.5 * self.deviance

    @property
    def n_params(self) -> int:
        return len(self.beta) + len(self.theta)

    @property
    def aic(self) -> float:
        return self.deviance + 2 * self.n_params

    @property
    def bic(self) -> float:
        return self.deviance + math.log(self.n_obs) * self.n_params

    @property
    def singular(self) -> list[str]:
        """Terms whose sd is on its bound (lme4's isSingular tolerance)."""
        return [k for k, t in self.theta.items() if t < SINGULAR_TOL]


class _Design:
    """The random effects of each row: its level of the blocked factor with the ``m`` values of its
    terms there (1 for an intercept, the covariate for a slope), and its level of each dense term.
    Vectors over the random effects are kept as a pair: (levels, m[, k]) for the blocked factor and
    (qd[, k]) for the dense terms' columns."""

    def __init__(self, terms: dict, n: int):
        self.names = list(terms)
        self.blocked = _blocked(terms)
        self.dense = [t for t in self.names if t not in self.blocked]
        self.n = n
        if self.blocked:
            self.level = np.asarray(terms[self.blocked[0]][0], np.int64)
            self.levels = int(self.level.max()) + 1
            self.v = np.stack([np.ones(n) if terms[t][1] is None else np.asarray(terms[t][1], float)
                               for t in self.blocked], axis=1)  # (n, m)
        else:
            self.level, self.levels, self.v = np.zeros(n, np.int64), 0, np.zeros((n, 0))
        self.m = len(self.blocked)
        codes, mults, dterm = [], [], []
        q = 0
        for k, t in enumerate(self.dense):
            c = np.asarray(terms[t][0], np.int64)
            codes.append(c + q)
            mults.append(np.ones(n) if terms[t][1] is None else np.asarray(terms[t][1], float))
            dterm += [k] * (int(c.max()) + 1)
            q += int(c.max()) + 1
        self.qd = q
        self.dcode = np.stack(codes, axis=1) if codes else np.zeros((n, 0), np.int64)  # (n, dense terms)
        self.dmult = np.stack(mults, axis=1) if mults else np.zeros((n, 0))
        self.dterm = np.asarray(dterm, np.int64)  # dense column -> its term (index in self.dense)
        from scipy import sparse

        # Z (unscaled) with the blocked factor's columns level by level (level * m + term), then the dense ones
        cols = [self.level[:, None] * self.m + np.arange(self.m)[None, :], self.levels * self.m + self.dcode]
        vals = [self.v, self.dmult]
        rows = np.repeat(np.arange(n), self.m + self.dcode.shape[1])
        self.Z = sparse.csr_matrix((np.concatenate(vals, axis=1).ravel(), (rows, np.concatenate(cols, axis=1).ravel())),
                                   shape=(n, self.levels * self.m + self.qd))
        self.Zt = self.Z.T.tocsr()
        # gram's constant parts: the products of the blocked terms' values, of those with the dense ones
        self._pairs = [(a, b, self.v[:, a] * self.v[:, b]) for a in range(self.m) for b in range(a, self.m)
                       if np.any(self.v[:, a] * self.v[:, b])]
        self._pd_index = [self.level * self.qd + self.dcode[:, j] for j in range(self.dcode.shape[1])]

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the blocked terms' sds (m,), the dense columns' sds (qd,))."""
        tb = np.array([theta[self.names.index(t)] for t in self.blocked])
        td = np.array([theta[self.names.index(t)] for t in self.dense])
        return tb, (td[self.dterm] if len(td) else np.zeros(0))

    def rows(self, up: np.ndarray, ud: np.ndarray, tb, td) -> np.ndarray:
        """Z Lambda u per row, for u as (levels, m[, k]) and (qd[, k]): (n[, k])."""
        vec = ud.ndim == 1
        up, ud = (up[..., None], ud[:, None]) if vec else (up, ud)
        u = np.concatenate([(up * tb[None, :, None]).reshape(self.levels * self.m, ud.shape[1]), ud * td[:, None]])
        out = self.Z @ u
        return out[:, 0] if vec else out

    def cross(self, r: np.ndarray, tb, td) -> tuple[np.ndarray, np.ndarray]:
        """Lambda Z' r for r (n[, k]): (levels, m[, k]) and (qd[, k])."""
        vec = r.ndim == 1
        out = self.Zt @ (r[:, None] if vec else r)
        q = self.levels * self.m
        up = out[:q].reshape(self.levels, self.m, out.shape[1]) * tb[None, :, None]
        ud = out[q:] * td[:, None]
        return (up[..., 0], ud[:, 0]) if vec else (up, ud)

    def gram(self, w: np.ndarray, tb, td):
        """Lambda Z' W Z Lambda as its blocks: (levels, m, m), (levels, m, qd), (qd, qd)."""
        m, L, qd = self.m, self.levels, self.qd
        Bpp = np.zeros((L, m, m))
        for a, b, vv in self._pairs:
            Bpp[:, a, b] = Bpp[:, b, a] = np.bincount(self.level, weights=w * vv, minlength=L) * (tb[a] * tb[b])
        Bpd = np.zeros((L, m, qd))
        Bdd = np.zeros((qd, qd))
        for k in range(self.dcode.shape[1]):
            col = self.dcode[:, k]
            wk = w * self.dmult[:, k]
            for a in range(m):
                Bpd[:, a, :] += np.bincount(self._pd_index[k], weights=wk * self.v[:, a],
                                            minlength=L * qd).reshape(L, qd)
            for j in range(k, self.dcode.shape[1]):
                block = np.bincount(col * qd + self.dcode[:, j], weights=wk * self.dmult[:, j],
                                    minlength=qd * qd).reshape(qd, qd)
                Bdd += block if j == k else block + block.T
        Bpd *= tb[None, :, None] * td[None, None, :]
        Bdd *= td[:, None] * td[None, :]
        return Bpp, Bpd, Bdd

    def term_rows(self, up: np.ndarray, ud: np.ndarray, t: str) -> np.ndarray:
        """Z E_t u per row: term t's columns of Z times u's entries there (E_t = d Lambda / d theta_t)."""
        if t in self.blocked:
            a = self.blocked.index(t)
            return self.v[:, a] * up[self.level, a]
        k = self.dense.index(t)
        return self.dmult[:, k] * ud[self.dcode[:, k]]

    def mask(self, up: np.ndarray, ud: np.ndarray, t: str) -> tuple[np.ndarray, np.ndarray]:
        """(up, ud) with every entry outside term t's columns set to 0 (E_t applied)."""
        op, od = np.zeros_like(up), np.zeros_like(ud)
        if t in self.blocked:
            a = self.blocked.index(t)
            op[:, a] = up[:, a]
        else:
            cols = self.dterm == self.dense.index(t)
            od[cols] = ud[cols]
        return op, od

    def leverages(self, inv, tb, td) -> np.ndarray:
        """diag(Z Lambda A^-1 Lambda Z') per row, from :meth:`_Factor.inverse`'s blocks."""
        pp, pd_, dd = inv
        lv = self.level
        h = np.zeros(self.n)
        for a, b, vv in self._pairs:  # the blocked part: only the pairs of terms that share a row
            h += (1.0 if a == b else 2.0) * tb[a] * tb[b] * vv * pp[lv, a, b]
        for k in range(self.dcode.shape[1]):
            ck = self.dcode[:, k]
            ak = self.dmult[:, k] * td[ck]
            for a in range(self.m):
                h += 2.0 * tb[a] * ak * self.v[:, a] * pd_[lv, a, ck]
            for j in range(self.dcode.shape[1]):
                cj = self.dcode[:, j]
                h += ak * self.dmult[:, j] * td[cj] * dd[ck, cj]
        return h


class _Factor:
    """The Cholesky factor of ``A = Lambda Z' W Z Lambda + I`` in its blocks, with solves, its log
    determinant and the blocks of A^-1 that the gradient needs."""

    def __init__(self, Bpp, Bpd, Bdd):
        from scipy.linalg import cholesky

        m = Bpp.shape[1]
        self.m = m
        self.Lp = np.linalg.cholesky(Bpp + np.eye(m)) if m else np.zeros((Bpp.shape[0], 0, 0))
        self.W = np.linalg.solve(self.Lp, Bpd) if m else np.zeros((Bpp.shape[0], 0, Bdd.shape[0]))
        S = Bdd + np.eye(len(Bdd)) - np.einsum("jmd,jme->de", self.W, self.W)
        self.Ld = cholesky(S, lower=True) if len(S) else np.zeros((0, 0))
        self.logdet = 2.0 * (np.log(np.diagonal(self.Lp, axis1=1, axis2=2)).sum() + np.log(np.diag(self.Ld)).sum())

    def solve(self, bp, bd):
        """(A^-1 b) for b split as (levels, m[, k]) and (qd[, k])."""
        from scipy.linalg import solve_triangular

        vec = bd.ndim == 1
        bp = bp[..., None] if vec else bp
        bd = bd[:, None] if vec else bd
        yp = np.linalg.solve(self.Lp, bp) if self.m else bp
        yd = solve_triangular(self.Ld, bd - np.einsum("jmd,jmk->dk", self.W, yp), lower=True) if len(bd) else bd
        xd = solve_triangular(self.Ld, yd, lower=True, trans="T") if len(bd) else yd
        xp = np.linalg.solve(np.swapaxes(self.Lp, 1, 2), yp - np.einsum("jmd,dk->jmk", self.W, xd)) if self.m else yp
        return (xp[..., 0], xd[:, 0]) if vec else (xp, xd)

    def inverse(self):
        """A^-1's diagonal blocks of the blocked factor (levels, m, m), its blocked x dense part
        (levels, m, qd) and its dense part (qd, qd), by the block inverse through the Schur
        complement S = L_d L_d'."""
        from scipy.linalg import cho_solve

        qd = self.Ld.shape[0]
        Sinv = cho_solve((self.Ld, True), np.eye(qd)) if qd else np.zeros((0, 0))
        if not self.m:
            return np.zeros((0, 0, 0)), np.zeros((0, 0, qd)), Sinv
        Linv = np.linalg.inv(self.Lp)
        Pinv = np.einsum("jam,jan->jmn", Linv, Linv)  # L^-T L^-1
        PB = np.einsum("jam,jad->jmd", Linv, self.W)  # P^-1 B = L^-T (L^-1 B)
        PBS = PB @ Sinv
        return Pinv + np.einsum("jmd,jnd->jmn", PBS, PB), -PBS, Sinv


@dataclass
class _Mode:
    """PIRLS at one (theta, beta): the conditional mode and what is evaluated there."""

    tb: np.ndarray
    td: np.ndarray
    up: np.ndarray
    ud: np.ndarray
    eta: np.ndarray
    mu: np.ndarray
    w: np.ndarray
    fac: _Factor
    f: float  # -log p(k | u*) + |u*|^2 / 2

    @property
    def deviance(self) -> float:
        return 2.0 * self.f + self.fac.logdet


class _Model:
    def __init__(self, k, n, X, terms):
        self.k, self.n, self.X = as_float_array(k), as_float_array(n), as_float_array(X)
        self.terms = list(terms)
        self.d = _Design(terms, len(self.k))
        self.u_p = np.zeros((self.d.levels, self.d.m))
        self.u_d = np.zeros(self.d.qd)
        self.last = None  # the sds of the last mode found
        self.log_choose = float((gammaln(self.n + 1) - gammaln(self.k + 1) - gammaln(self.n - self.k + 1)).sum())

    def _f(self, eta, up, ud) -> float:
        """-log p(k | u) + |u|^2 / 2 at the linear predictor ``eta``."""
        loglik = float(self.k @ eta - self.n @ np.logaddexp(0.0, eta)) + self.log_choose
        return -loglik + 0.5 * (float((up * up).sum()) + float(ud @ ud))

    def mode(self, theta, beta, *, max_iter: int = 100) -> _Mode:
        """PIRLS for u* given (theta, beta), from the last mode found (module docstring)."""
        d = self.d
        tb, td = d.split(np.asarray(theta, float))
        eta_fixed = self.X @ beta
        up, ud = self._start(tb, td)
        eta = eta_fixed + d.rows(up, ud, tb, td)
        f = self._f(eta, up, ud)
        for _ in range(max_iter):
            mu = expit(eta)
            fac = _Factor(*d.gram(self.n * mu * (1 - mu), tb, td))
            gp, gd = d.cross(self.k - self.n * mu, tb, td)
            dp, dd = fac.solve(gp - up, gd - ud)  # the Newton step of f in u
            step = 1.0
            for _ in range(40):
                nup, nud = up + step * dp, ud + step * dd
                neta = eta_fixed + d.rows(nup, nud, tb, td)
                nf = self._f(neta, nup, nud)
                if nf <= f + 1e-13 * max(1.0, abs(f)):
                    break
                step /= 2
            else:
                break  # no step lowers f: u is the mode to machine precision
            size = max(float(np.abs(step * dp).max(initial=0.0)), float(np.abs(step * dd).max(initial=0.0)))
            up, ud, eta, f = nup, nud, neta, nf
            if size < 1e-9:
                break  # W and the factor at u* differ from those at the step's start by O(size): kept
        else:
            mu = expit(eta)
            fac = _Factor(*d.gram(self.n * mu * (1 - mu), tb, td))
        mu = expit(eta)
        w = self.n * mu * (1 - mu)
        self.u_p, self.u_d, self.last = up, ud, (tb, td)  # the next evaluation starts here
        return _Mode(tb, td, up, ud, eta, mu, w, fac, f)

    def _start(self, tb, td):
        """The last mode's random effects b = Lambda u, kept as they were, in the units of the new
        theta (u = b / theta; 0 where theta is 0): b moves little between evaluations, u with theta."""
        if self.last is None:
            return self.u_p.copy(), self.u_d.copy()
        ob, od = self.last
        with np.errstate(divide="ignore", invalid="ignore"):
            sp = np.where(tb > 0, ob / tb, 0.0)
            sd = np.where(td > 0, od / td, 0.0)
        return self.u_p * sp[None, :], self.u_d * sd

    def deviance(self, theta, beta) -> float:
        return self.mode(theta, beta).deviance

    def gradient(self, theta, beta, s: _Mode | None = None) -> tuple[float, np.ndarray]:
        """(D, dD/d(theta, beta)) at (theta, beta) (module docstring). With r = k - n mu,
        c_i = h_i dw_i/deta_i (h the leverages), y = A^-1 Lambda Z' c and zeta = Z Lambda y:

            dD/dbeta    = X' (c - 2 r - W zeta)
            dD/dtheta_t = z_t' (c - 2 r - W zeta) + y' E_t Z' r + 2 sum_(j in t) (1 - A^-1_jj) / theta_t

        with z_t = Z E_t u* (the implicit derivative of u* folded into y and zeta)."""
        d = self.d
        theta = np.asarray(theta, float)
        s = self.mode(theta, beta) if s is None else s
        r = self.k - self.n * s.mu
        inv = s.fac.inverse()
        c = d.leverages(inv, s.tb, s.td) * s.w * (1 - 2 * s.mu)  # h_i dw_i/deta_i
        yp, yd = s.fac.solve(*d.cross(c, s.tb, s.td))
        common = c - 2.0 * r - s.w * d.rows(yp, yd, s.tb, s.td)
        self.last_common = common  # each row's share of dD/dbeta (X_i common_i): the robust covariance's scores
        g_beta = self.X.T @ common
        zr_p, zr_d = d.cross(r, np.ones(d.m), np.ones(d.qd))  # Z' r
        g_theta = np.zeros(len(self.terms))
        diag_p, diag_d = np.diagonal(inv[0], axis1=1, axis2=2), np.diag(inv[2])
        for i, t in enumerate(self.terms):
            mp, md = d.mask(zr_p, zr_d, t)
            g_theta[i] = float(d.term_rows(s.up, s.ud, t) @ common) + float((yp * mp).sum() + yd @ md)
            if theta[i] > 0:
                diag = diag_p[:, d.blocked.index(t)] if t in d.blocked else diag_d[d.dterm == d.dense.index(t)]
                g_theta[i] += 2.0 * float((1.0 - diag).sum()) / theta[i]
        return s.deviance, np.concatenate([g_theta, g_beta])

    def schur_cov(self, s: _Mode) -> np.ndarray:
        """(X' W X - X' W Z Lambda A^-1 Lambda Z' W X)^-1 at the mode ``s``."""
        d = self.d
        gp, gd = d.cross(s.w[:, None] * self.X, s.tb, s.td)
        sp, sd = s.fac.solve(gp, gd)
        S = self.X.T @ (s.w[:, None] * self.X) - np.einsum("jmk,jml->kl", gp, sp) - gd.T @ sd
        return np.linalg.inv(S)

    def pearson_dispersion(self, s: _Mode, n_params: int) -> float:
        ok = self.n > 0
        resid = (self.k - self.n * s.mu)[ok] / np.sqrt(s.w[ok])
        return float(resid @ resid) / max(int(ok.sum()) - n_params, 1)


def _glm_start(model_fixed: _Model, p: int, max_iter: int = 50) -> np.ndarray:
    """The fixed-effects logistic regression (Newton), the start for beta."""
    beta = np.zeros(p)
    X, k, n = model_fixed.X, model_fixed.k, model_fixed.n
    for _ in range(max_iter):
        mu = expit(X @ beta)
        w = n * mu * (1 - mu)
        delta = np.linalg.lstsq(X.T @ (w[:, None] * X), X.T @ (k - n * mu), rcond=None)[0]
        beta = beta + delta
        if np.abs(delta).max() < 1e-10:
            break
    return beta


#: Generic starts of every fit (sds on the logit scale, all terms alike), beside the caller's.
STARTS = (1.0, 0.25)


def start_points(terms, start, generic=STARTS) -> list[np.ndarray]:
    """The sds to start from: the caller's ``start`` (one for all, or per term, 1.0 where a term is
    not named), then the first of ``generic`` (for all terms) that differs from it: two starts."""
    first = np.array([start.get(name, 1.0) if isinstance(start, dict) else start for name in terms], float)
    out = [first]
    for g in generic:
        cand = np.full(len(terms), float(g))
        if not np.array_equal(cand, first):
            out.append(cand)
            break
    return out


def fit_laplace(k, n, X, names: list[str], terms: dict[str, tuple[np.ndarray, np.ndarray | None]], *,
                start: float | dict[str, float] = 1.0, beta_start=None, max_iter: int = 1000,
                se: str = "hessian", starts=STARTS, polish: bool = True, clusters=None) -> GLMMFit:
    """Laplace fit of the binomial GLMM (module docstring); ``k`` successes of ``n`` trials per row,
    ``terms`` as for :func:`analysis.models.lmm.fit_reml`. The optimum is searched for by
    :func:`analysis.models.optimum.search`: L-BFGS-B on the exact gradient from ``start`` (the sds, one for
    all or per term) and from each generic start in ``starts``, a probe of every sd at 0 (the
    gradient is 0 there by symmetry), and a derivative-free polish (Nelder-Mead, then BOBYQA; off
    with ``polish=False``). ``beta_start``: the fixed effects to start from (default: the logistic
    regression without random effects). ``se``: ``"hessian"`` (lme4's default; the Hessian also
    judges convergence) or ``"schur"`` (module docstring; no Hessian is formed: for fits whose
    likelihood alone is wanted). Either way the fit has converged only if no sd at 0 can leave
    its bound and lower the deviance. ``clusters``: a cluster code per row (the participants):
    the fixed effects' cluster-robust covariance is computed too (:func:`cluster_robust_cov`)."""
    from analysis.models.optimum import search

    if se not in ("hessian", "schur"):
        raise ValueError(f"se must be 'hessian' or 'schur', got {se!r}")
    X = as_float_array(X)
    model = _Model(k, n, X, terms)
    t, p = len(terms), X.shape[1]
    beta0 = _glm_start(model, p) if beta_start is None else np.asarray(beta_start, float)
    scale = max(1.0, float(model.n.sum()) / 1e3)  # keeps L-BFGS-B's tolerances relative to the data's size

    def fun(x):
        return model.gradient(x[:t], x[t:])

    points = [np.concatenate([theta0, beta0]) for theta0 in start_points(terms, start, starts)]
    found = search(fun, points, np.arange(t + p) < t, jac=True, max_iter=max_iter, ftol=1e-12, gtol=1e-6,
                   scale=scale, polish=polish, value=lambda x: model.deviance(x[:t], x[t:]))
    x = found.x
    s = model.mode(x[:t], x[t:])
    dev, g = model.gradient(x[:t], x[t:], s)
    warnings = []
    if found.disagreement:
        warnings.append(found.disagreement)
    stuck = [list(terms)[k] for k in found.off_bound]
    if stuck:
        warnings.append(f"not converged: moving {', '.join(stuck)} off 0 lowers the deviance")
    if se == "hessian":
        free = np.concatenate([x[:t] > 0, np.ones(p, bool)])  # parameters off their bound
        H = _hessian(model, x, free, t, g)
        try:
            Hinv = np.linalg.inv(H)
            scaled = float(np.abs(Hinv @ g[free]).max())
            pd_ok = bool(np.all(np.linalg.eigvalsh(H) > 0))
        except np.linalg.LinAlgError:
            Hinv, scaled, pd_ok = None, math.inf, False
        if not pd_ok:
            warnings.append("the Hessian of the deviance is not positive definite at the optimum: standard errors "
                            "from the Schur complement instead")
        converged = bool(scaled < CONVERGENCE_TOL) and not stuck
        if scaled >= CONVERGENCE_TOL:
            warnings.append(f"not converged: the Hessian-scaled gradient's largest component is {scaled:.3g} "
                            f"(tolerance {CONVERGENCE_TOL:g})")
        cov, se_method = (2.0 * Hinv[-p:, -p:], "hessian") if pd_ok else (model.schur_cov(s), "schur")
    else:  # no Hessian: the projected gradient, and the Schur complement's standard errors
        free = np.concatenate([x[:t] > 0, np.ones(p, bool)])
        scaled = math.nan
        gmax = float(np.abs(g[free]).max(initial=0.0)) / scale
        converged = gmax < 1e-3 and not stuck
        if gmax >= 1e-3:
            warnings.append(f"not converged: the gradient's largest free component is {gmax:.3g} (per 1000 trials)")
        cov, se_method = model.schur_cov(s), "schur"
    robust, n_clusters = None, 0
    if clusters is not None:
        H_bb = H[-p:, -p:] if se == "hessian" else _hessian_beta(model, x, t, g)
        robust, n_clusters = cluster_robust_cov(model, x, H_bb, clusters)
    theta = dict(zip(terms, map(float, x[:t]), strict=True))
    how = f"{len(found.starts)} start(s), {found.evaluations} evaluations"
    if found.polished:
        how += f", polished by {' and '.join(found.polished)}"
    elif found.confirmed:
        how += ", the starts agree (no polish needed)"
    return GLMMFit(list(names), x[t:], cov, theta, float(dev), converged, f"L-BFGS-B with boundary probes ({how})",
                   len(model.k), scaled, se_method, warnings, model.pearson_dispersion(s, t + p),
                   starts=found.starts, disagreement=found.disagreement, cov_robust=robust, n_clusters=n_clusters)


def cluster_robust_cov(model: _Model, x: np.ndarray, H_bb: np.ndarray, clusters) -> tuple[np.ndarray, int]:
    """(the CR1 cluster-robust covariance of beta, the number of clusters) at the optimum ``x``:
    ``A^-1 M A^-1 G / (G - 1)`` with A = H_bb / 2 (the information in beta, from the deviance's
    Hessian) and M the sum over clusters of s_j s_j', s_j = -X_j' common_j / 2 the cluster's share
    of the score (each row's share of the exact gradient, the implicit derivative of u* included).
    It holds up where the segments of one participant's viewings are dependent beyond the binomial
    variance (overdispersion): the clusters are the participants, and their scores are summed."""
    t = len(model.terms)
    model.gradient(x[:t], x[t:])
    scores = -0.5 * model.X * model.last_common[:, None]
    codes, idx = np.unique(np.asarray(clusters), return_inverse=True)
    G = len(codes)
    S = np.zeros((G, model.X.shape[1]))
    np.add.at(S, idx, scores)
    A_inv = np.linalg.inv(0.5 * H_bb)
    return A_inv @ (S.T @ S) @ A_inv * (G / max(G - 1, 1)), G


def _hessian_beta(model: _Model, x: np.ndarray, t: int, g0: np.ndarray) -> np.ndarray:
    """The Hessian of D in beta alone (forward differences of the exact gradient)."""
    return _hessian(model, x, np.arange(len(x)) >= t, t, g0)


def _hessian(model: _Model, x: np.ndarray, free: np.ndarray, t: int, g0: np.ndarray) -> np.ndarray:
    """The Hessian of D over the free parameters by forward differences of the exact gradient
    (``g0``: the gradient at ``x``), symmetrized."""
    idx = np.flatnonzero(free)
    H = np.zeros((len(idx), len(idx)))
    for col, i in enumerate(idx):
        h = 1e-4 * max(1.0, abs(x[i]))
        xp = x.copy()
        xp[i] += h
        H[:, col] = (model.gradient(xp[:t], xp[t:])[1] - g0)[idx] / h
    model.mode(x[:t], x[t:])  # the next evaluation starts from the optimum's mode again
    return (H + H.T) / 2
