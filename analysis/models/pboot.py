"""The parametric bootstrap of a GLMM likelihood-ratio test, as pbkrtest's ``PBmodcomp`` does it
(Halekoh & Højsgaard 2014, J. Stat. Softw. 59(9)): the reduced model, as fitted, is the null;
studies of the same design are simulated from it (random effects drawn with its sds, segment
counts binomial); each is fitted with the full and the reduced model, and the p-value is the share
of simulated likelihood ratios at least as large as the observed one, ``(1 + #{LR* >= LR}) /
(1 + nsim)``. It needs no chi-square approximation, which the study's few participants and items
make doubtful.

Each simulated study's two fits start from the null's own estimates, with one start and no
polish (the boundary probe stays: a simulated variance at 0 is common); a fit that fails drops its
simulation, and the number used is reported. Simulations run in chunks of :data:`CHUNK`, each with
its own seed from the report's, so that the p-value does not depend on the number of cores.
"""

from __future__ import annotations

import numpy as np

#: Simulations per chunk (one task of the worker pool).
CHUNK = 10


def simulate_counts(rng, data, slopes, X, beta, theta: dict) -> np.ndarray:
    """Segment counts k drawn from the GLMM with fixed effects ``beta`` (design ``X``) and random
    effects of sds ``theta`` (term -> sd; :func:`analysis.models.mixed.random_terms` on ``data``)."""
    from scipy.special import expit

    from analysis.models.mixed import random_terms

    eta = np.asarray(X, float) @ np.asarray(beta, float)
    for name, (codes, mult) in random_terms(data, slopes).items():
        sd = float(theta.get(name, 0.0))
        if sd > 0:
            b = rng.normal(0.0, sd, int(np.max(codes)) + 1)[codes]
            eta = eta + (b if mult is None else b * mult)
    n = data["n"].to_numpy(int)
    return rng.binomial(n, expit(eta)).astype(float)


def _chunk(job) -> list[float]:
    """Likelihood ratios of one chunk of simulated studies (NaN where a fit failed)."""
    from analysis.models.lrt import FIT_ERRORS
    from analysis.models.mixed import fit_binomial

    seed, count, data, slopes, X_full, X_red, beta, theta = job
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    out = []
    for _ in range(count):
        sim = data.assign(k=simulate_counts(rng, data, slopes, X_red, beta, theta))
        try:
            kw = {"start": theta, "se": "schur", "starts": (), "polish": False}
            full = fit_binomial(sim, slopes, X=X_full, **kw)
            red = fit_binomial(sim, slopes, X=X_red, **kw)
        except FIT_ERRORS:
            out.append(float("nan"))
            continue
        out.append(max(2.0 * (full.loglik - red.loglik), 0.0))
    return out


def pb_pvalues(tests: list[dict], data, slopes, X_full, nsim: int, seed: int) -> dict[str, dict]:
    """term -> {p_pb, pb_sims (used), pb_failed} for each of ``tests`` ({term, lr, X_red, beta,
    theta}: the observed likelihood ratio and the reduced model's design and estimates), ``nsim``
    simulations each, on the machine's cores (:func:`analysis.models.parallel.pool_map`)."""
    from analysis.models.parallel import pool_map

    if nsim <= 0 or not tests:
        return {}
    jobs, owner = [], []
    for k, t in enumerate(tests):
        for c, start in enumerate(range(0, nsim, CHUNK)):
            jobs.append(([seed, k, c], min(CHUNK, nsim - start), data, slopes, X_full, t["X_red"], t["beta"],
                         t["theta"]))
            owner.append(t["term"])
    results = pool_map(_chunk, jobs)
    out = {}
    for t in tests:  # in the order of ``tests``
        lrs = np.array([v for o, r in zip(owner, results, strict=True) if o == t["term"] for v in r], float)
        ok = lrs[np.isfinite(lrs)]
        p = (1 + int((ok >= t["lr"] - 1e-9).sum())) / (1 + len(ok)) if len(ok) else float("nan")
        out[t["term"]] = {"p_pb": p, "pb_sims": int(len(ok)), "pb_failed": int(len(lrs) - len(ok))}
    return out
