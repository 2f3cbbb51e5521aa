"""The judged tests of a study (every type with an analysis plugin, :data:`analysis.judged.paradigms.PLUGINS`):
their responses read from the session logs into tidy tables, joined to the key (which condition
each stimulus shows), and each test's analyses by its plugin. Results apart from their rendering
(the plugin's sentences and figure; :mod:`analysis.report.page` draws them, :mod:`analysis.report.write` writes
them).

Responses come from the logs :mod:`analysis.scoring.load` keeps (each replayed through the session plan,
which checked every record against its trial: the stimuli shown, the plays, the scale); a
participant's first session counts, as for the detection test. Tables (in ``tables/``):
``<type>-<k>.csv``, the responses with the plugin's ``RESPONSE_COLUMNS`` (one row per trial, or
per sample rated); ``<k>``: the test's place in the session (1, 2, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from analysis.judged.paradigms import PLUGINS
from analysis.judged.paradigms._plugin import participants
from stimuli.bundle.manifest import CAPTURED


@dataclass
class JudgedResult:
    """One judged test's responses and analyses (its plugin's results; nothing rendered)."""

    index: int  # its place among the session's tests (0-based)
    type: str
    params: object
    conditions: list[str]  # the systems compared, captured motion first
    responses: object  # pandas DataFrame, one row per trial
    tables: dict = field(default_factory=dict)  # name -> DataFrame
    values: dict = field(default_factory=dict)  # name -> scalars (side bias, model fit)
    notes: list[str] = field(default_factory=list)  # what could not be estimated, and why

    @property
    def title(self) -> str:
        return f"Test {self.index + 1}: {PLUGINS[self.type].TITLE}"

    @property
    def name(self) -> str:
        return f"{self.type}-{self.index + 1}"

    @property
    def text(self) -> list[str]:
        """The APA sentences of its results (the plugin's ``sentences``)."""
        return PLUGINS[self.type].sentences(self) if len(self.responses) else []


def responses(sessions, index: int, test_type: str):
    """The trials of test ``index`` (of type ``test_type``) in the scored logs, joined to the key."""
    import pandas as pd

    plugin = PLUGINS[test_type]
    rows = []
    for log in sessions.logs:
        for r in log.records:
            if r["event"] == plugin.RECORD and r["data"].get("test") == index:
                rows += plugin.rows(log.participant, r["data"], sessions.key)
    return pd.DataFrame(rows, columns=plugin.RESPONSE_COLUMNS).sort_values(["participant", "trial"],
                                                                          ignore_index=True)


def analyse_judged(sessions, *, seed: int = 0, n_boot: int = 2000) -> list[JudgedResult]:
    """Every judged test of the key, analysed by its plugin (module docstring); [] for a key
    without them."""
    out = []
    for k, t in enumerate(sessions.key.tests):
        if t.spec.type not in PLUGINS:
            continue
        order = [c for c in (CAPTURED, *sessions.key.conditions) if c in set(t.conditions.values())]
        res = JudgedResult(k, t.spec.type, t.params, order, responses(sessions, k, t.spec.type))
        if res.responses.empty:
            res.notes.append("no answers in these logs")
        else:
            PLUGINS[res.type].analyse(res, seed, n_boot)
        out.append(res)
    return out


def stats_records(results: list[JudgedResult]) -> list[dict]:
    """What stats.json holds of the judged tests (``perceptual_tests``)."""
    from dataclasses import asdict

    out = []
    for r in results:
        out.append({"test": r.index + 1, "type": r.type, "params": asdict(r.params), "conditions": r.conditions,
                    "participants": participants(r.responses) if len(r.responses) else 0,
                    "trials": len(r.responses), "notes": r.notes, "text": r.text, "values": r.values,
                    **{name: t.to_dict(orient="records") for name, t in r.tables.items()}})
    return out
