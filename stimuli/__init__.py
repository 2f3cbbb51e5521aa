"""Stimulus generation: switch schedules, composed face tracks, rendered clips and blinded bundles.

Wings, bottom first (each a sub-package whose docstring says what it holds); a module imports
from its own wing and lower ones only (``tests/test_project_imports.py``):

- base: :mod:`stimuli.paradigms` (what each judged type needs built) and :mod:`stimuli.cache`;
- :mod:`stimuli.bundle`: the manifest and key formats and their readers (standard library only);
- :mod:`stimuli.rendering`: offscreen rendering, looks, kernels, framing, MP4 encoding, pairs;
- :mod:`stimuli.design`: the study file, its schedules and speech balance;
- :mod:`stimuli.composition`: sources, conditions, composed tracks, the idle layer, the judged
  tests' renderings;
- the build, at the top: :mod:`stimuli.build_plan` (every stimulus planned), :mod:`stimuli.build`
  (validation, caching, rendering), :mod:`stimuli.assemble` (bundle and key written),
  :mod:`stimuli.preview` (experimenter previews) and :mod:`stimuli.synthetic` (keys without
  rendering, for tests and planning).

Importing this package loads nothing heavy; ``study_app`` and ``analysis`` use only
:mod:`stimuli.bundle` (and ``analysis.report.analysis_plan`` the design wing's
:mod:`stimuli.design.overview`).
"""
