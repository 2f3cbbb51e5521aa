"""What the judged tests' analysis plugins share: the figure a plugin asks for (an interval per
row), a model fit that notes why it was not made, and the tables of coefficients."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class IntervalFigure:
    """A plugin's main result as points with intervals, one row each (analysis.figures.judged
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
