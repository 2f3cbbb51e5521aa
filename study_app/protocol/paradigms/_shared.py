"""What the app plugins share: a participant's seeded shuffle of a test's clips, the clips of a
paired type in its balanced plan, and the opening text of a test of one-clip trials."""

from __future__ import annotations

import random


def shuffled_clips(test, k: int, participant: str, stimulus_set: str) -> list[tuple[str, tuple[str, ...], int]]:
    """Every clip of ``test`` (the ``k``-th of the session) once, in the participant's order."""
    from study_app.protocol.session import order_seed

    clips = list(test.clips)
    random.Random(order_seed(stimulus_set, f"{participant}:test{k}")).shuffle(clips)
    return [(c.clip, (c.stimulus_a,), test.params.max_plays) for c in clips]


def paired_clips(plan):
    """The ``trials`` of a paired type whose declaration plans its pairs with ``plan``
    (``conventions.paradigms.ab.trials``: conditions, items, participant number, seed)."""

    def trials(test, k: int, participant: str, stimulus_set: str) -> list[tuple[str, tuple[str, ...], int]]:
        from study_app.protocol.session import order_seed, participant_number

        by_pair = {(c.item, c.a, c.b): c for c in test.clips}
        items = sorted({c.item for c in test.clips})
        planned = plan(list(test.slots), items, participant_number(participant), order_seed(stimulus_set, f"test{k}"))
        clips = [by_pair[(tr.item, tr.a, tr.b)] for tr in planned]
        return [(c.clip, (c.stimulus_a, c.stimulus_b), test.params.max_plays) for c in clips]

    return trials


def clip_intro(how: str, keys: list, params) -> str:
    """The opening screen of a test of one-clip trials: what a clip shows (``how``), the question
    and the answers (``keys``: (label, key, value); none: the slider)."""
    answers = ", ".join(label for label, _, _ in keys) or "move the slider with Left/Right or the mouse, then S or " \
        "the Submit button"
    return (f"{how} After each clip, answer:\n\n{params.question}\n\n{answers}.\nR plays the clip again "
            f"(up to {params.max_plays} plays).")
