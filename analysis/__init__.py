"""Scoring and statistics: detection rate (eq. 7), ambiguity (eq. 8), detection theory, equivalence
tests and mixed models over session logs and the hidden key. Imports without torch, pyrender or
the rig (an analyst's machine needs only numpy, scipy, pandas, statsmodels and matplotlib).

Data flow, one module per step:

- :mod:`analysis.load`: the key (``stimuli.bundle``) and session logs (``study_app.log``), checked;
- :mod:`analysis.intervals`, :mod:`analysis.scoring`, :mod:`analysis.sdt`: exact interval
  arithmetic, eqs. 7-8, the event view, segment d' and c;
- :mod:`analysis.table`: tidy participant x clip x phase scores, participant aggregates, lag sweep,
  catch-interval checks;
- :mod:`analysis.stats` (paired t, Wilcoxon, TOST, Holm), :mod:`analysis.mixed` (crossed random
  intercepts), :mod:`analysis.bootstrap` (cluster bootstrap), :mod:`analysis.power`;
- :mod:`analysis.observers`: simulated observers writing app-format logs;
- :mod:`analysis.report` (with :mod:`analysis.figures`, :mod:`analysis.apa`): report.html,
  tables/*.csv, stats.json; ``python -m analysis report|simulate|power``.
"""
