"""The report: stats.json, the tables and the page (:mod:`.write`), its HTML (:mod:`.page`,
:mod:`.sections`, :mod:`.html`), its figures (:mod:`.figures`) and the preregistered analysis
plan it states its deviations from (:mod:`.analysis_plan`). Renders the results of
:mod:`analysis.results`; nothing below imports it."""
