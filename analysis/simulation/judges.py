"""Simulated participants with known preferences and ratings, for checks and planning: one latent
quality per condition (``quality``, logit scale), a participant's offset (sd ``participant_sd``)
and an item's (sd ``item_sd``) on top.

- A/B: ``logit P(a chosen) = side_bias + q_a - q_b + u_participant + v_item`` (the model
  :func:`analysis.judged.paradigms.ab.choice_glmm` fits); "no preference" with probability ``tie_prob``
  when the study offers it.
- Ratings (ACR 1-5): cumulative logit with cut points ``cuts`` on ``q_condition +
  u_participant + v_item``.
- MUSHRA: ``score = clip(100 * logistic(q + u + v) + noise)``; a participant in ``careless``
  rates at random (uniform 0-100), so the post-screening rule has someone to find.
- Real-or-generated: ``P("captured") = logistic(q_condition - criterion + u)``.

Every draw comes from ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.judged.paradigms._plugin import acr_probabilities, logistic
from conventions.paradigms import ab as ab_plan


@dataclass(frozen=True)
class Observers:
    quality: dict[str, float]  # condition -> latent quality (logit scale)
    participant_sd: float = 0.5
    item_sd: float = 0.3
    side_bias: float = 0.0  # A/B: log odds of choosing the left/first rendering
    tie_prob: float = 0.0  # A/B: share of "no preference" answers
    cuts: tuple[float, ...] = (-2.0, -0.7, 0.7, 2.0)  # ratings: cumulative-logit cut points of ACR 1|2 ... 4|5
    noise: float = 8.0  # MUSHRA: sd of a score around its expectation (points)
    careless: tuple[int, ...] = ()  # MUSHRA: participant numbers who rate at random
    criterion: float = 0.0  # real-or-generated

    def offsets(self, rng, participants: int, items: list[str]):
        u = rng.normal(0, self.participant_sd, participants)
        return u, dict(zip(items, rng.normal(0, self.item_sd, len(items)), strict=True))


def ab_trials(obs: Observers, conditions: list[str], items: list[str], participants: int, seed: int):
    """A/B responses of ``participants`` (planned by :func:`conventions.paradigms.ab.trials`)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    u, v = obs.offsets(rng, participants, items)
    rows = []
    for p in range(participants):
        for t in ab_plan.trials(conditions, items, p, seed):
            if rng.random() < obs.tie_prob:
                choice = "none"
            else:
                eta = obs.side_bias + obs.quality[t.a] - obs.quality[t.b] + u[p] + v[t.item]
                choice = "a" if rng.random() < logistic(eta) else "b"
            rows.append({"participant": f"S{p + 1:03d}", "item": t.item, "trial": t.index, "a": t.a, "b": t.b,
                         "choice": choice, "rt_ms": float(rng.lognormal(np.log(2500), 0.4))})
    return pd.DataFrame(rows)


def _crossed(obs: Observers, conditions: list[str], items: list[str], participants: int, seed: int, respond):
    """Every participant x item x condition once, in that order: one row each, with the fields
    ``respond(rng, participant number, eta)`` gives (``eta = q_condition + u_participant +
    v_item``)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    u, v = obs.offsets(rng, participants, items)
    return pd.DataFrame([{"participant": f"S{p + 1:03d}", "item": item, "condition": c,
                          **respond(rng, p, obs.quality[c] + u[p] + v[item])}
                         for p in range(participants) for item in items for c in conditions])


def ratings(obs: Observers, conditions: list[str], items: list[str], participants: int, seed: int):
    """ACR 1-5 ratings: every participant rates every condition on every item."""
    return _crossed(obs, conditions, items, participants, seed,
                    lambda rng, p, eta: {"score": int(rng.choice(5, p=acr_probabilities(eta, obs.cuts))) + 1})


def mushra(obs: Observers, conditions: list[str], items: list[str], participants: int, seed: int):
    def respond(rng, p, eta):
        score = rng.uniform(0, 100) if p in obs.careless else 100 * logistic(eta) + rng.normal(0, obs.noise)
        return {"score": float(np.clip(score, 0, 100))}

    return _crossed(obs, conditions, items, participants, seed, respond)


def real_or_generated(obs: Observers, conditions: list[str], items: list[str], participants: int, seed: int):
    def respond(rng, p, eta):
        return {"answer": "captured" if rng.random() < logistic(eta - obs.criterion) else "generated"}

    return _crossed(obs, conditions, items, participants, seed, respond)


def plan_answers(key, code: str, obs: Observers, seed: int) -> dict[str, dict[str, object]]:
    """What participant ``code`` answers in every judged trial its session shows (the key's tests,
    planned as :func:`study_app.protocol.session.test_steps` plans them), drawn from the models above with
    the conditions the key gives each stimulus: ``{test: {clip: answer}}`` with ``"a" | "b" |
    "none"`` (A/B), a score (ratings: ACR 1-5 or the slider's 0-100; MUSHRA: one per sample, keyed
    by the sample's clip) or ``[answer, confidence or None]`` (real-or-generated; the confidence
    grows with the evidence, 1-5). The item offsets are
    drawn from ``seed`` alone (one per item for everybody), the participant's from ``seed`` and the
    code's number."""
    from analysis.judged.paradigms import PLUGINS
    from study_app.protocol.session import JUDGED_KINDS, participant_number, test_steps

    steps = [s for s in test_steps(tuple(t.spec for t in key.tests), code, key.stimulus_set)
             if s.kind in JUDGED_KINDS]
    items = sorted({r.item for r in key.renderings.values()})
    v = dict(zip(items, np.random.default_rng([seed, 0]).normal(0, obs.item_sd, len(items)), strict=True))
    rng = np.random.default_rng([seed, 1, participant_number(code)])
    u = rng.normal(0, obs.participant_sd)

    def q(stim):
        return obs.quality.get(key.renderings[stim].condition, 0.0)

    out: dict[str, dict[str, object]] = {}
    for s in steps:  # each type's plugin draws its answers (analysis.judged.paradigms: simulated)
        item = key.renderings[s.shown[0]].item
        answers = PLUGINS[s.type].simulated(s, key.tests[s.test].params, q, rng, obs, u, v[item])
        out.setdefault(str(s.test), {}).update(answers)
    return out
