"""Scoring and statistics: detection rate (eq. 7), ambiguity (eq. 8), detection theory, equivalence
tests, mixed models and the judged tests, over session logs and the hidden key. Imports without
torch, pyrender or the rig (an analyst's machine needs only numpy, scipy, pandas, statsmodels and
matplotlib).

Wings, bottom first (each a sub-package whose docstring says what it holds); a module imports
from its own wing and lower ones only (``tests/test_project_imports.py``):

- base: :mod:`analysis.stats` (paired t, Wilcoxon, TOST, Holm) and :mod:`analysis.apa` (numbers
  as APA style writes them);
- :mod:`analysis.metrics`: the field's objective metrics of vertex sequences (LVE, MVE, FDD, the
  lip-sync offset);
- :mod:`analysis.scoring`: the key and logs, checked; eqs. 7-8; segment d' and c; the tidy tables;
- :mod:`analysis.models`: the mixed models, likelihood-ratio tests, bootstraps;
- :mod:`analysis.judged`: the judged tests, one plugin per type;
- :mod:`analysis.simulation`: simulated observers and judges, power;
- :mod:`analysis.results` (with :mod:`analysis.sensitivity`, :mod:`analysis.robustness`): the
  whole analysis of a study as one results object;
- :mod:`analysis.report`: report.html, tables/*.csv, stats.json and the analysis plan;
  ``python -m analysis report|plan|simulate|power``.
"""
