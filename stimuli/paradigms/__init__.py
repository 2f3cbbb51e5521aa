"""The judged test types on the build's side, one plugin per type, registered in :data:`PLUGINS`
by the type's name (:mod:`conventions.paradigms` declares each type). A plugin says what its
type needs rendered and what its bundle record holds:

- ``PAIRED``: each of its videos shows two slots, ``a`` then ``b``, composed into one video
  (:mod:`stimuli.rendering.pairs`), both orders of every pair of slots on every item; otherwise each video
  is one slot's whole-clip rendering, every slot on every item once;
- ``layout(params)``: a paired video's layout (``side_by_side`` or ``sequential``);
- ``with_captured(params)``: whether captured motion is among the systems it compares;
- ``REFERENCE``: whether its bundle record names, for each item, the clip shown as the labelled
  reference (captured motion), as MUSHRA's does;
- ``study_problems(params, conditions, place)``: what is wrong with its parameters given the
  study's conditions (each with its place in the study file).

:mod:`stimuli.composition.renderings` (the videos), :mod:`stimuli.assemble` (the records),
:mod:`stimuli.bundle.manifest` (their checks) and :mod:`stimuli.design.study` loop over the
registry; none of them names a type.
"""

from conventions.paradigms import CAPTURED
from stimuli.paradigms import ab, ccr, mushra, rating, real_or_generated

#: every judged test type's build plugin by its name
PLUGINS = {m.NAME: m for m in (ab, rating, mushra, real_or_generated, ccr)}


def compared(test_type: str, params, conditions: tuple[str, ...]) -> list[str]:
    """The systems a judged test compares, in the study's order, captured motion first: its
    ``conditions`` where the type has that parameter (default every condition), and captured
    motion where its plugin says so (``with_captured``)."""
    chosen = list(getattr(params, "conditions", ()) or conditions)
    return ([CAPTURED] if PLUGINS[test_type].with_captured(params) else []) + chosen
