"""What the paired types' plans share (A/B, CCR): every pair of conditions on every item, each
condition shown equally often first (left) and second (right) over participants."""

from __future__ import annotations

import itertools
import random
from dataclasses import dataclass


@dataclass(frozen=True)
class Trial:
    """One trial of a pair of one participant: ``item`` (a clip's content), shown as ``a`` (left /
    first) and ``b`` (right / second)."""
    index: int
    item: str
    a: str  # condition
    b: str


def balanced(conditions: list[str], items: list[str], participant: int, seed: int, tag: str) -> list[Trial]:
    """The trials of participant number ``participant`` (0, 1, ...): every pair of ``conditions``
    on every item, its orientation alternating with the participant's index (so any two
    consecutive participants see every trial both ways), in an order shuffled from ``seed``, the
    type's ``tag`` and the participant number."""
    if len(conditions) < 2 or len(set(conditions)) != len(conditions):
        raise ValueError(f"a paired comparison needs two or more distinct conditions, got {conditions}")
    if not items:
        raise ValueError("a paired comparison needs at least one item")
    out = []
    for i, item in enumerate(items):
        for j, (x, y) in enumerate(itertools.combinations(conditions, 2)):
            flip = (participant + i + j) % 2 == 1
            out.append((item, y, x) if flip else (item, x, y))
    random.Random(f"{seed}:{tag}:{participant}").shuffle(out)
    return [Trial(k, item, a, b) for k, (item, a, b) in enumerate(out)]
