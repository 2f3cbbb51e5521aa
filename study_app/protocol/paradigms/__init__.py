"""The judged test types in the participant app and on the page, one plugin per type, registered
in :data:`PLUGINS` by the type's name (:mod:`conventions.paradigms` declares each type; this is its
protocol side, without Qt). A plugin holds

- ``answer_keys(params)``: (button label, key name, value) of its answers; ``ANSWER``: the record
  field the answer sets, ``CONFIDENCE_FIELD``: whether the record has a ``confidence`` (null when
  not asked), ``asks_confidence(params)``: whether a confidence follows the answer,
  ``slider(params)``: whether the answer is given on a slider;
- ``random_answer(rng, params)`` and ``keys_for(answer, slider)``: a simulated participant's
  answer when its plan gives none, and the keys that give an answer; ``DEFAULT_BUTTON``: the
  answer button a test driver presses when told none;
- ``intro(params)``: the opening screen's text (the question and how to answer; a type of one-clip
  trials words it with :func:`._shared.clip_intro` from ``how(params)``, what a clip shows), and
  ``UNIT`` (what a trial is called on that screen: "clips", "screens");
- ``anchors(params)``: the labels of its slider on the page ([] without one);
- ``trials(test, k, participant, stimulus_set)``: its trials for one participant, in order, as
  (clip, shown stimulus ids, plays allowed): the session plan (:func:`study_app.protocol.session.test_steps`)
  makes them steps of the type's ``STEP`` kind.

:mod:`study_app.protocol.screens` (the screens' texts) and :mod:`study_app.protocol.session` loop over the registry.
"""

from study_app.protocol.paradigms import ab, ccr, mushra, rating, real_or_generated

#: every judged test type's app plugin by its name
PLUGINS = {m.NAME: m for m in (ab, rating, mushra, real_or_generated, ccr)}
