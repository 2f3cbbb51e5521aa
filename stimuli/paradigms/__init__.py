"""The judged test types on the build's side, one plugin per type, registered in :data:`PLUGINS`
by the type's name (:mod:`conventions.paradigms` declares each type). A plugin says what its
type needs rendered and what its bundle record holds:

- ``PAIRED``: each of its videos shows two slots, ``a`` then ``b``, composed into one video
  (:mod:`stimuli.pairs`), both orders of every pair of slots on every item; otherwise each video
  is one slot's whole-clip rendering, every slot on every item once;
- ``layout(params)``: a paired video's layout (``side_by_side`` or ``sequential``);
- ``with_captured(params)``: whether captured motion is among the systems it compares;
- ``REFERENCE``: whether its bundle record names, for each item, the clip shown as the labelled
  reference (captured motion), as MUSHRA's does;
- ``study_problems(params, conditions, place)``: what is wrong with its parameters given the
  study's conditions (each with its place in the study file).

:mod:`stimuli.renderings` (the videos), :mod:`stimuli.assemble` (the records), :mod:`stimuli.bundle`
(their checks) and :mod:`stimuli.study` loop over the registry; none of them names a type.
"""

from . import ab, ccr, mushra, rating, real_or_generated

#: every judged test type's build plugin by its name
PLUGINS = {m.NAME: m for m in (ab, rating, mushra, real_or_generated, ccr)}
