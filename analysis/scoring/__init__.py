"""From logs to scores: loading the key and the logs with their checks (:mod:`.load`), interval
arithmetic (:mod:`.intervals`), the detection rate and ambiguity of each viewing (eqs. 7-8,
:mod:`.viewings`), segment signal detection (:mod:`.sdt`), the reaction lag (:mod:`.latency`) and
the tidy tables (:mod:`.table`). Imports nothing of ``analysis`` but its base (:mod:`analysis.stats`,
:mod:`analysis.apa`)."""
