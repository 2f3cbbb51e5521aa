"""Scoring and statistics: detection rate (eq. 7), ambiguity (eq. 8), detection theory, equivalence
tests and mixed models over session logs and the hidden key.

Built so far (the analysis issue is in progress): :mod:`analysis.intervals` (exact interval
arithmetic), :mod:`analysis.scoring` (eqs. 7-8 for one clip version, marks from session-log
records), :mod:`analysis.load` (key + logs with the stimulus-set, checksum, duplicate and
incomplete-session rules), :mod:`analysis.table` (the tidy participant x clip x phase table with
segment SDT columns, the lag sweep, catch-interval attention checks and an inclusion rule) and
:mod:`analysis.sdt` (segment hit/false-alarm counts, d', c, beta with the log-linear correction).
:mod:`analysis.scoring` also has the event view (hits within a tolerance, false alarms per
minute). Not built yet: statistics, simulated observers, the report; ``python -m analysis`` says
so. Must import without
torch, pyrender or the rig.
"""
