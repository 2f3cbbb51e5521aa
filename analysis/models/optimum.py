"""The search for a mixed model's optimum when some parameters are variances bounded below by 0
(the standard deviations theta of :mod:`analysis.models.lmm` and :mod:`analysis.models.glmm`).

A gradient method alone can stop at a false optimum there: the deviance of a mixed model is even
in each theta (a random effect of sd -s is one of sd s), so its derivative along theta_k is exactly
0 at theta_k = 0, and L-BFGS-B, once it has reached the bound, has no reason to leave it. lme4
meets this with derivative-free optimizers (Nelder-Mead, then BOBYQA) and ``allFit``'s restarts.
:func:`search` does all three around a fast gradient method:

1. from each start (several: the caller's, and generic ones), L-BFGS-B to a local optimum;
2. a **boundary probe** of every bounded parameter at 0: the deviance at theta_k = h for
   h in :data:`PROBE` (the others held); where one is lower (beyond :data:`PROBE_TOL`), the local
   search restarts from there (so a variance at 0 is kept only if no move off the bound lowers
   the deviance: the second-order condition the gradient cannot test);
3. the best point of all starts **polished** without derivatives: Nelder-Mead, then BOBYQA
   (Powell 2009), both NLopt's (lme4's default ``nloptwrap`` is NLopt's BOBYQA), each kept only if
   it lowers the deviance; then every small variance (below :data:`SMALL`) is tried at 0, and the
   probe is run once more. The polish is skipped when the starts confirm
   each other: their optima agree within :data:`CONFIRM_TOL`, the gradient method converged, and no
   variance is at 0 (the case a gradient method handles well; on a report's 64 000 rows the polish
   costs as much as a start);
4. the starts compared: when their optima differ by more than :data:`AGREE_TOL` in deviance the
   result says so (:attr:`Search.disagreement`), as ``allFit``'s summary would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Values of a bounded parameter at which the probe evaluates the deviance (sds on the model's
#: scale: relative to the residual sd for the LMM, logits for the GLMM).
PROBE = (1e-3, 1e-2, 0.05, 0.2, 0.5, 1.0)
#: A probe counts as lower when it beats the optimum by this much, relative to max(1, |deviance|).
PROBE_TOL = 1e-9
#: Deviance difference beyond which two starts' optima disagree (a log-likelihood difference of 5e-4).
AGREE_TOL = 1e-3
#: After the polish, bounded parameters below this are tried at 0 (:func:`_to_bound`).
SMALL = 0.05
#: At most this many restarts from the probe per start.
MAX_ESCAPES = 4
#: Starts whose optima agree within this (relative to max(1, |deviance|)), with the gradient method
#: converged and no variance at 0, confirm each other: the polish is then skipped.
CONFIRM_TOL = 1e-10


@dataclass
class StartResult:
    """One start's local optimum."""

    start: list[float]  # the start (all parameters)
    deviance: float
    x: list[float]
    escapes: int  # restarts from the boundary probe


@dataclass
class Search:
    """The best point found, with what each start reached."""

    x: np.ndarray
    deviance: float
    starts: list[StartResult] = field(default_factory=list)
    polished: list[str] = field(default_factory=list)  # "Nelder-Mead", "BOBYQA": each polish that lowered it
    confirmed: bool = False  # the starts confirmed each other, and the polish was skipped
    off_bound: list[int] = field(default_factory=list)  # bounded parameters at 0 whose probe still lowers D
    evaluations: int = 0
    local_converged: bool = True  # the best start's gradient method stopped by its own convergence test
    polish_gain: float = 0.0  # how much the polish lowered the deviance

    @property
    def converged(self) -> bool:
        """The gradient method converged (or the polish moved the deviance by less than 1e-6), and
        no variance at 0 can leave its bound and lower the deviance."""
        return (self.local_converged or self.polish_gain < 1e-6) and not self.off_bound

    @property
    def disagreement(self) -> str | None:
        """Why the starts disagree (their optima more than :data:`AGREE_TOL` apart), or None."""
        devs = [s.deviance for s in self.starts]
        if len(devs) < 2 or max(devs) - min(devs) <= AGREE_TOL:
            return None
        parts = ", ".join(f"{s.deviance:.4f} from start {k + 1}" for k, s in enumerate(self.starts))
        return f"the starts reached different optima (deviance {parts}); the lowest, {min(devs):.4f}, is kept"


class _Counted:
    """``fun`` (and ``value``, its value alone) with a count of evaluations; +inf where it fails."""

    def __init__(self, fun, jac: bool, value=None):
        self.fun, self.jac, self.n = fun, jac, 0
        self._value = value

    def value(self, x) -> float:
        self.n += 1
        try:
            if self._value is not None:
                out = self._value(np.asarray(x, float))
            else:
                out = self.fun(np.asarray(x, float))
                out = out[0] if self.jac else out
        except (np.linalg.LinAlgError, ValueError, OverflowError, FloatingPointError):
            return math.inf
        v = float(out)
        return v if math.isfinite(v) else math.inf

    def both(self, x):
        self.n += 1
        try:
            v, g = self.fun(np.asarray(x, float))
        except (np.linalg.LinAlgError, ValueError, OverflowError, FloatingPointError):
            return math.inf, np.zeros(len(x))
        return (float(v), np.asarray(g, float)) if math.isfinite(v) else (math.inf, np.zeros(len(x)))


def search(fun, starts, bounded, *, jac: bool = False, max_iter: int = 1000, polish: bool = True,
           polish_budget: int | None = None, ftol: float = 1e-12, gtol: float = 1e-7, scale: float = 1.0,
           value=None) -> Search:
    """Minimize ``fun`` (module docstring). ``starts``: start points (arrays of all parameters);
    ``bounded``: a boolean mask of the parameters bounded below by 0 (the others are free);
    ``jac``: ``fun`` returns (value, gradient); ``polish_budget``: evaluations the derivative-free
    polish may use (default 4 per parameter, and BOBYQA's first model); ``scale``: L-BFGS-B sees
    ``fun / scale`` (its gradient tolerance is absolute: a deviance summed over many rows is divided
    down to it); ``value``: the value alone, cheaper than ``fun`` with its gradient (the probes and
    the polish use it)."""
    from scipy.optimize import minimize

    bounded = np.asarray(bounded, bool)
    f = _Counted(fun, jac, value)
    bounds = [(0.0, None) if b else (None, None) for b in bounded]
    opts = {"maxiter": max_iter, "ftol": ftol, "gtol": gtol, "maxcor": 20}

    def scaled(x):
        if jac:
            v, g = f.both(x)
            return v / scale, g / scale
        return f.value(x) / scale

    def local(x0):
        with np.errstate(invalid="ignore", over="ignore"):  # inf - inf in a difference next to a failing point
            r = minimize(scaled, x0, jac=jac, method="L-BFGS-B", bounds=bounds, options=opts)
        x = _snap(r.x, bounded)
        return x, f.value(x), bool(r.success)

    results, best = [], None
    for x0 in starts:
        x0 = np.where(bounded, np.maximum(np.asarray(x0, float), 0.0), np.asarray(x0, float))
        x, d, ok = local(x0)
        escapes = 0
        while escapes < MAX_ESCAPES:
            moved = _probe(f, x, d, bounded)
            if moved is None:
                break
            escapes += 1
            x, d, ok = local(moved)
        results.append(StartResult([float(v) for v in x0], d, [float(v) for v in x], escapes))
        if best is None or d < best[1]:
            best = (x, d, ok)
    x, d, ok = best
    out = Search(x, d, results, local_converged=ok)
    devs = [r.deviance for r in results]
    confirmed = (len(devs) > 1 and max(devs) - min(devs) <= CONFIRM_TOL * max(1.0, abs(d)) and ok
                 and not np.any(bounded & (x == 0.0)))
    out.confirmed = polish and confirmed
    if polish and not confirmed:
        before = d
        x, d = _polish(f, x, d, bounded, polish_budget or 4 * len(x), out)
        out.polish_gain = before - d
        while True:  # after the polish: a small sd set to 0, or one at 0 moved off it, that lowers D is taken
            moved = _to_bound(f, x, d, bounded)
            if moved is not None:
                nx, nd, _ = local(moved)
                if nd < d:
                    x, d = nx, nd
                    continue
            moved = _probe(f, x, d, bounded)
            if moved is None:
                break
            nx, nd, _ = local(moved)
            if nd >= d:
                out.off_bound = [k for k in np.flatnonzero(bounded & (x == 0.0))]
                break
            x, d = nx, nd
    out.x, out.deviance, out.evaluations = x, d, f.n
    return out


def _snap(x, bounded) -> np.ndarray:
    """Bounded parameters within 1e-6 of 0 set to 0 (where the optimizer stopped within its step)."""
    x = np.asarray(x, float).copy()
    x[bounded & (x < 1e-6)] = 0.0
    return x


def _probe(f: _Counted, x: np.ndarray, d: float, bounded: np.ndarray) -> np.ndarray | None:
    """The lowest point with one bounded parameter at 0 moved to a :data:`PROBE` value, if it is
    lower than ``d`` (module docstring); else None."""
    tol = PROBE_TOL * max(1.0, abs(d))
    best, where = d - tol, None
    for k in np.flatnonzero(bounded & (x == 0.0)):
        for h in PROBE:
            y = x.copy()
            y[k] = h
            v = f.value(y)
            if v < best:
                best, where = v, y
    return where


def _to_bound(f: _Counted, x: np.ndarray, d: float, bounded: np.ndarray) -> np.ndarray | None:
    """The point with every bounded parameter below :data:`SMALL` (but not 0) set to 0, if that is
    lower than ``d``; else None. A derivative-free polish that approaches an optimum on the bound
    stops short of it (an sd of 0.003 where the optimum has 0), and the deviance is flat there."""
    small = bounded & (x > 0.0) & (x < SMALL)
    if not small.any():
        return None
    y = x.copy()
    y[small] = 0.0
    return y if f.value(y) < d - PROBE_TOL * max(1.0, abs(d)) else None


def _nlopt(algorithm, f: _Counted, x, bounded, maxeval: int, step) -> tuple[np.ndarray, float] | None:
    """One NLopt local run from ``x`` (``bounded`` parameters >= 0); None where it fails."""
    import nlopt

    opt = nlopt.opt(algorithm, len(x))
    opt.set_min_objective(lambda v, _grad: f.value(v))
    opt.set_lower_bounds(np.where(bounded, 0.0, -np.inf))
    opt.set_initial_step(step)
    opt.set_xtol_rel(1e-8)
    opt.set_ftol_abs(1e-10)
    opt.set_maxeval(maxeval)
    try:
        y = opt.optimize(np.asarray(x, float).copy())
    except (RuntimeError, ValueError, nlopt.RoundoffLimited):
        return None
    y = _snap(y, bounded)
    return y, f.value(y)


def _polish(f: _Counted, x, d, bounded, budget: int, out: Search):
    """Nelder-Mead, then BOBYQA (NLopt's, which lme4's default ``nloptwrap`` runs), from ``x``
    (module docstring); each kept where it lowers ``d``. Steps: 5% of each parameter, at least
    0.01 (the simplex's), half that (BOBYQA's trust region)."""
    import nlopt

    step = np.maximum(np.abs(x) * 0.05, 1e-2)
    for name, algorithm, maxeval, st in (("Nelder-Mead", nlopt.LN_NELDERMEAD, budget // 3, step),
                                         ("BOBYQA", nlopt.LN_BOBYQA, 2 * len(x) + 1 + budget - budget // 3,
                                          step / 2)):
        with np.errstate(invalid="ignore", over="ignore"):
            res = _nlopt(algorithm, f, x, bounded, maxeval, st)
        if res is not None and res[1] < d:
            x, d = res
            out.polished.append(name)
    return x, d
