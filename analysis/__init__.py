"""Scoring and statistics: detection rate (eq. 7), ambiguity (eq. 8), detection theory, equivalence
tests and mixed models over session logs and the hidden key.

Not implemented yet (the analysis issue). Must import without torch, pyrender or the rig.
"""
