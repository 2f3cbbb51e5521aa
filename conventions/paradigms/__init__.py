"""The perceptual test types a study can run, each declared once, in the manner of a jsPsych
plugin: one module per type with

- ``NAME``: its ``type`` in the study file;
- ``Params``: its parameters, a settings dataclass (:mod:`conventions.settings`), checked with the
  rest of the study file (each bad value listed with its place: ``tests[2].question``);
- ``RECORD`` and ``record_problems(data, params)``: the log record a trial ends with (one event
  per trial: ``test``, its place among the session's tests, ``trial``, what was shown, the response,
  its response time and the plays) and the check every such record gets on its own when a log is
  read (a page may send anything);
- ``SHOWN``: the parameters a bundle carries to the participant's screen (never a condition);
  ``STIMULI`` and ``RESPONSE``: the record's fields the app or server fills from the plan, and the
  ones the participant's answer sets;
- where trials are planned from the key, the planning (``ab.trials``: pairs, sides and orders
  counterbalanced over participants).

A study's ``[[tests]]`` list (:func:`parse_tests`) names the tests in the order they run; without
one, the study runs the paper's detection test alone (:mod:`.detection`). The steps each type runs
in the app and on the page, and its scoring (``analysis.judged.paradigms``), are keyed by ``NAME``.

Every type runs in the app and on the page (:data:`RUNNABLE`).

Standard library only, like the rest of :mod:`conventions`.
"""

from __future__ import annotations

from collections.abc import Mapping

from ..settings import from_table, show
from . import ab, ccr, detection, mushra, rating, real_or_generated

#: every test type by its NAME, in the order the docs present them
TYPES = {m.NAME: m for m in (detection, ab, rating, mushra, real_or_generated, ccr)}
#: the types the app and the page can run today (see the module docstring)
RUNNABLE = tuple(TYPES)
#: the types whose trials judge videos of the build's whole-clip renderings (an A/B pair composed
#: into one video; MUSHRA: every system's rendering of one item on one screen): all but detection
JUDGED = tuple(name for name in TYPES if name != detection.NAME)
#: each judged type's trial record (the event a trial ends with), and each such event's type
RECORDS = {name: TYPES[name].RECORD for name in JUDGED}
TYPE_OF_RECORD = {event: name for name, event in RECORDS.items()}
#: each judged trial record's fields that the participant's answer sets (what a page may send)
RESPONSE_FIELDS = {TYPES[name].RECORD: TYPES[name].RESPONSE for name in JUDGED}
#: each judged type's trial step in a session: "trial" (one clip, then the answer) or "screen"
#: (one screen of several clips, as MUSHRA's)
STEPS = {name: TYPES[name].STEP for name in JUDGED}
MAX_TESTS = 16
#: the name of captured motion among the systems a judged test compares (never a condition's name)
CAPTURED = "captured"


def parse_tests(entries, where: str = "tests") -> tuple[list[tuple[str, object]], list[str]]:
    """([(type name, its Params), ...], problems) from a study file's ``[[tests]]`` array of
    tables; each entry needs ``type`` and may set its type's parameters. ``None`` (no
    ``[[tests]]``): the detection test alone."""
    if entries is None:
        return [(detection.NAME, detection.Params())], []
    if not isinstance(entries, list) or not entries:
        return [], [f"{where}: must be a non-empty array of tables ([[tests]]), not {show(entries)}"]
    if len(entries) > MAX_TESTS:
        return [], [f"{where}: {len(entries)} tests; at most {MAX_TESTS}"]
    out, problems = [], []
    for i, entry in enumerate(entries, 1):
        place = f"{where}[{i}]"
        if not isinstance(entry, Mapping):
            problems.append(f"{place}: must be a table with a type, not {show(entry)}")
            continue
        test_type = entry.get("type")
        if test_type not in TYPES:
            problems.append(f"{place}.type = {show(test_type)}: must be one of {', '.join(map(repr, TYPES))}")
            continue
        params, found = from_table(TYPES[test_type].Params, {k: v for k, v in entry.items() if k != "type"}, place)
        problems += found
        problems += [f"{place}: {p}" for p in TYPES[test_type].params_problems(params)]
        out.append((test_type, params))
    test_types = [k for k, _ in out]
    if test_types.count(detection.NAME) > 1:
        problems.append(f"{where}: the detection test can run once per session")
    return out, problems


def record_problems(test_type: str, data, params=None) -> list[str]:
    """What is wrong with one trial record's ``data`` of the test type ``test_type`` (each field on its
    own, whatever the log's checksum says); ``params``: the test's parameters (its scale, whether
    it offers no preference or asks for a confidence, its replay limit), None to accept any."""
    if test_type not in TYPES:
        return [f"unknown test type {show(test_type)}"]
    if not isinstance(data, Mapping):
        return [f"data must be an object, not {show(data)}"]
    return TYPES[test_type].record_problems(data, params)
