"""What the plugins' trial plans share: a participant's seeded shuffle of a test's clips."""

from __future__ import annotations

import random


def shuffled_clips(test, k: int, participant: str, stimulus_set: str) -> list[tuple[str, tuple[str, ...], int]]:
    """Every clip of ``test`` (the ``k``-th of the session) once, in the participant's order."""
    from ..session import order_seed

    clips = list(test.clips)
    random.Random(order_seed(stimulus_set, f"{participant}:test{k}")).shuffle(clips)
    return [(c.clip, (c.stimulus_a,), test.params.max_plays) for c in clips]
