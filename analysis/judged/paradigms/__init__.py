"""Scoring of the perceptual tests other than the paper's detection test, one module per test type
(:mod:`conventions.paradigms` declares each type's parameters and records), each over a tidy
table of responses, one row per trial:

- :mod:`.ab`: paired comparisons: preference per pair (exact binomial CIs, Holm), the side
  (position) bias, the Bradley-Terry model, and a logistic mixed model of the choice with
  participant and item random intercepts (:mod:`analysis.models.glmm`);
- :mod:`.rating`: mean opinion scores with 95% CIs, paired contrasts with Holm, and a linear mixed
  model of the scores;
- :mod:`.mushra`: medians and means with CIs, after the post-screening rule;
- :mod:`.real_or_generated`: d' and c per condition (:mod:`analysis.scoring.sdt`).

:mod:`.simulate` draws responses of simulated participants with known preferences and ratings,
from which each analysis recovers them (``tests/test_analysis_paradigms.py``).

Each of the four is also the test type's **analysis plugin**, registered in :data:`PLUGINS` by
its ``NAME`` (the type's name in :mod:`conventions.paradigms`); :mod:`analysis.judged.analyse` loops over
the registry and names no type. A plugin holds

- ``NAME``, ``RECORD`` (its trial record's event, from the declaration), ``TITLE``, ``PLAN`` (its
  analysis as the analysis plan states it) and ``RESPONSE_COLUMNS`` (its responses table);
- ``rows(participant, data, key)``: a trial record's rows of the responses table, joined to the
  key's conditions;
- ``analyse(res, seed, n_boot)``: the results, into ``res.tables``, ``res.values`` and
  ``res.notes`` (nothing rendered);
- ``sentences(res)`` and ``figure(res)``: their rendering, APA sentences and an
  :class:`~analysis.judged.paradigms._plugin.IntervalFigure` (:func:`analysis.report.figures.judged` draws it);
- ``plan_section(params, systems)``: its section of the analysis plan (``analysis``, the PLAN in
  words, and ``models``, the models it fits, by the names its notes give them), against which
  :func:`analysis.report.analysis_plan.deviations` checks the report;
- ``simulated(step, params, q, rng, observers, u, v_item)``: a simulated judge's answers to one
  of its trials, by clip (:func:`.simulate.plan_answers` asks each type's plugin).
"""

from analysis.judged.paradigms import ab, ccr, mushra, rating, real_or_generated

#: every judged test type's analysis plugin by its NAME
PLUGINS = {m.NAME: m for m in (ab, rating, mushra, real_or_generated, ccr)}

#: each test type's analysis as a plan states it (analysis.report.analysis_plan)
PLANS = {
    "detection": "detection rate and ambiguity (eqs. 7-8) per viewing and condition: the planned tests, models "
                 "and families above",
    **{name: m.PLAN for name, m in PLUGINS.items()},
}


