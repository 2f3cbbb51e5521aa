"""Stimulus generation: switch schedules, composed face tracks, rendered clips and blinded bundles.

Not implemented yet (the stimulus-generation issue). It will read rigs, takes and predicted tracks
from ``model`` and write a bundle (``manifest.json`` and videos) for ``study_app`` and a hidden key
for ``analysis``.
"""
