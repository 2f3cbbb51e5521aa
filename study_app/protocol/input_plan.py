"""The simulated participant's input plan: what a simulated participant marks and answers, read
by the app's simulated participant (:mod:`study_app.desktop.simulated`) and the browser's
(:mod:`study_app.online.browser`), written by ``python -m analysis simulate --plans``. The
format is owned here.

**Input plan** (``format = "facestudy.input-plan"``, ``schema_version = 1``; JSON)::

    participant: "P001"
    marks: {<stimulus id>: {"first": [[start_s, end_s], ...], "repeated": [[start_s, end_s], ...]}}
    live: {<stimulus id>: [true | false, ...]}   optional: per repeated stretch, whether it is set
          while the clip plays (its ``[`` and ``]`` pressed on the frames at its start and end) or
          while paused (entered on the timeline); absent: every stretch while paused
    answers: {<test>: {<stimulus id>: answer}}   optional: a judged test's answers (test: its place
          in the session's tests, "0", "1", ...), the value of the type's answer
          (``study_app.protocol.paradigms``: "a" | "b" | "none" for A/B, a score for ratings and CCR, one per
          sample for MUSHRA, [answer, confidence or null] for real-or-generated)
    source: {...}   free-form: what produced the plan (model, parameters, seed)

Stimuli or phases the plan leaves out are watched without marking; a judged trial the plan does
not answer gets a seeded random answer.
"""

from __future__ import annotations

import json
from pathlib import Path

from conventions.errors import InputError
from conventions.files import write_json_atomic
from conventions.formats import check_header, header

PLAN_FORMAT = "facestudy.input-plan"
PLAN_VERSION = 1


def write_input_plan(path, participant: str, marks: dict, source: dict, live: dict | None = None,
               answers: dict | None = None) -> Path:
    """Write an input plan (module docstring; atomically); ``marks[stimulus][phase]`` lists (start,
    end) in s; ``live[stimulus]``: per repeated stretch, whether it is set while the clip plays."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {**header(PLAN_FORMAT, PLAN_VERSION), "participant": participant,
           "marks": {sid: {ph: [[round(float(a), 6), round(float(b), 6)] for a, b in ivs] for ph, ivs in phases.items()}
                     for sid, phases in marks.items()}, "source": source}
    if live:
        doc["live"] = {sid: [bool(x) for x in flags] for sid, flags in live.items()}
    if answers:
        doc["answers"] = answers
    return write_json_atomic(path, doc, indent=1)


def read_input_plan(path) -> dict:
    """An input plan, checked: a dict with participant, marks and source."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable input plan ({exc})") from None
    check_header(doc, PLAN_FORMAT, PLAN_VERSION, str(path), "input plan")
    for sid, phases in doc.get("marks", {}).items():
        for ph, ivs in phases.items():
            if ph not in ("first", "repeated") or any(len(iv) != 2 or not iv[0] < iv[1] for iv in ivs):
                raise InputError(f"{path}: marks[{sid!r}][{ph!r}] must be a phase's [[start, end], ...] with "
                                 "start < end")
    live = doc.get("live", {})
    if not isinstance(live, dict):
        raise InputError(f"{path}: live must be an object of stimulus -> [true | false, ...]")
    for sid, flags in live.items():
        stretches = doc.get("marks", {}).get(sid, {}).get("repeated", [])
        if not isinstance(flags, list) or len(flags) != len(stretches) or not all(isinstance(x, bool) for x in flags):
            raise InputError(f"{path}: live[{sid!r}] must hold one true or false per repeated stretch "
                             f"({len(stretches)})")
    return doc


def completed_session(log_dir, participant: str, session: int, stimulus_set: str) -> Path | None:
    """A log under ``log_dir`` that completed this participant's session on this stimulus set, if any."""
    from study_app.protocol.log import read_log

    for path in sorted((Path(log_dir) / participant).glob(f"{participant}-s{session:02d}-*.jsonl")):
        recs = read_log(path).records
        if recs and recs[0]["stimulus_set"] == stimulus_set and any(
                r["event"] == "session_end" and r["data"].get("reason") == "completed" for r in recs):
            return path
    return None
