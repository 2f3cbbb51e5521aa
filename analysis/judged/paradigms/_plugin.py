"""What the judged tests' analysis plugins share: the figure a plugin asks for (an interval per
row), a model fit that notes why it was not made, the tables of coefficients, and the link
functions their simulated judges draw with (:mod:`analysis.simulation.judges`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class IntervalFigure:
    """A plugin's main result as points with intervals, one row each (analysis.report.figures.judged
    draws it): ``labels``, ``mid``, ``lo``, ``hi`` (values in the figure's unit), ``xlabel``,
    ``xlim`` (None: automatic), ``ref`` (a dashed reference line, or None), ``clip`` (draw an
    interval beyond ``xlim`` to its end)."""

    labels: list
    mid: object
    lo: object
    hi: object
    xlabel: str
    xlim: tuple[float, float] | None = None
    ref: float | None = None
    clip: bool = True


def records(res, name: str) -> list[dict]:
    """The rows of ``res.tables[name]`` as dicts ([] where the analysis made no such table)."""
    t = res.tables.get(name)
    return [] if t is None else t.to_dict(orient="records")


def participants(df) -> int:
    return int(df["participant"].nunique())


def fit(res, what: str, fn):
    """A model fit, or None with the reason noted in ``res.notes`` (too few participants, items or
    answers)."""
    if participants(res.responses) < 2:
        res.notes.append(f"{what} not fitted: it needs at least two participants")
        return None
    try:
        return fn()
    except (ValueError, ArithmeticError, IndexError, KeyError) as exc:
        res.notes.append(f"{what} not fitted: {exc}")
        return None


def coefficients(names, beta, se):
    """A fit's coefficients as a table: term, estimate, se."""
    import pandas as pd

    return pd.DataFrame({"term": list(names), "estimate": list(beta), "se": list(se)})


def logistic(x):
    import numpy as np

    return 1 / (1 + np.exp(-x))


def acr_probabilities(eta: float, cuts):
    """P(score = 1..5) under the cumulative logit ``P(score <= k) = logistic(cut_k - eta)``."""
    import numpy as np

    cum = np.concatenate([logistic(np.asarray(cuts, float) - eta), [1.0]])
    return np.diff(np.concatenate([[0.0], cum]))
