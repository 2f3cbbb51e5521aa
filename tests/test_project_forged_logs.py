"""No log content of any kind gives a traceback, in ``analysis`` or in ``study_app``: a forger who
knows the format edits any field of any record to any JSON value, or drops, repeats or swaps
records, and recomputes the hash chain (hypothesis draws the edits). The analysis then excludes
the log with its reason or scores it; the session plan built on it (what the app and the server
do with a participant's earlier logs) is a plan or a refusal. Only the project's own errors may
come out, never another exception."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conventions.errors import FacestudyError
from study_app.protocol.log import line_sha256

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=8)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from analysis.simulation.observers import ObserverModel, write_logs
    from stimuli.synthetic import write_key

    root = tmp_path_factory.mktemp("forged")
    key = write_key(root / "key" / "key.json", n_items=3)
    write_logs(key, root / "logs", 3, ObserverModel(), seed=1)
    victim = next((root / "logs" / "S002").glob("*.jsonl"))
    return root, key, victim, [json.loads(x) for x in victim.read_text().splitlines()]


def forge(records, edit, path):
    """The records after ``edit``, written under ``path`` with the chain recomputed."""
    recs = edit([json.loads(json.dumps(r)) for r in records])
    prev, lines = line_sha256(path.name), []
    for k, r in enumerate(recs):
        if isinstance(r, dict):
            r["seq"] = r["seq"] if "seq" in r and not isinstance(r.get("seq"), int) else k
            r["prev_sha256"] = prev
        lines.append(json.dumps(r, separators=(",", ":")))
        prev = line_sha256(lines[-1])
    path.write_text("\n".join(lines) + "\n")


@st.composite
def edits(draw, n_records):
    kind = draw(st.sampled_from(["field", "data", "delete-field", "drop", "repeat", "swap", "whole"]))
    k = draw(st.integers(0, n_records - 1))
    j = draw(st.integers(0, n_records - 1))
    value = draw(json_values)
    name = draw(st.sampled_from(["event", "clip", "phase", "media_time_us", "monotonic_ns", "data", "participant",
                                 "session", "stimulus_set", "clip_sha256", "wall_time", "seq", "app_version"]))
    data_name = draw(st.sampled_from(["group", "order", "order_seed", "phases", "resumes", "completed", "audio",
                                      "accepted", "intervals_us", "edges_live", "reason", "closed_at_clip_end",
                                      "simulated_observer", "simulated_input", "break_every", "address", "watch"]))

    def edit(recs):
        r = recs[k]
        if kind == "field":
            r[name] = value
        elif kind == "data":
            r.setdefault("data", {})[data_name] = value
        elif kind == "delete-field":
            r.pop(name, None)
        elif kind == "drop":
            recs.pop(k)
        elif kind == "repeat":
            recs.insert(j, json.loads(json.dumps(r)))
        elif kind == "swap":
            recs[k], recs[j] = recs[j], recs[k]
        else:
            recs[k] = value
        return recs
    return kind, k, edit


def check(root, key, folder, path):
    """What a report and a resumed session do with the forged log at ``path``: no exception but
    the project's own (the analysis excludes or scores it; the plan is a plan or a refusal)."""
    from analysis.models.estimates import estimate_parameters
    from analysis.results import simulated_models
    from analysis.scoring.load import load_sessions
    from analysis.scoring.table import catch_table, lag_sweep, marks_table, score_tables
    from study_app.protocol.log import read_log
    from study_app.protocol.machine import PlanError, SessionMachine, replay
    from study_app.protocol.session import session_steps

    s = load_sessions(root / "key", folder)  # never raises for one log
    assert {"S001", "S003"} <= {lg.participant for lg in s.logs}
    scored = "S002" in {lg.participant for lg in s.logs}
    assert scored or any(path in x.files for x in s.excluded)
    if scored:  # excluded, the forged log reaches nothing below (they read only the logs kept)
        scores, _ = score_tables(s, lag=0.5, segment_s=1.0, tolerance_s=1.5, lag_repeated=0.5)
        catch_table(s, tolerance_s=1.5)
        marks_table(s)
        lag_sweep(s, lags=(0.0, 0.5))
        estimate_parameters(scores[scores["excluded"] == ""], s.logs, key)
        simulated_models(s.logs)
    try:  # what the app and the server do with a participant's earlier log
        log = read_log(path)
    except FacestudyError:
        return
    order = next((r["data"].get("order") for r in log.records if r["event"] == "session_start"), None)
    order = order if isinstance(order, list) else []
    steps, plan = session_steps(order, ("first", "repeated"), 2, practice="p01v0x0007", earlier=[log])
    machine = SessionMachine(steps, frozenset(plan.not_yet_recorded_interrupted([log])))
    try:
        replay(machine, log.records)
    except PlanError:
        pass


def folder_with(root, victim, tmp, records, edit):
    """A copy of the study's logs (hard links) with the victim's log forged."""
    import os

    folder = tmp / "logs"
    for src in (root / "logs").rglob("*.jsonl"):
        (folder / src.parent.name).mkdir(parents=True, exist_ok=True)
        if src != victim:
            os.link(src, folder / src.parent.name / src.name)
    path = folder / victim.parent.name / victim.name
    forge(records, edit, path)
    return folder, path


NASTY = [None, "", "x" * 300, -1, 0, 2**70, 1.5, True, [], {}, [[1, "a"]], [[5, 1]], [None], {"a": {"b": []}}]
FIELDS = ["event", "clip", "phase", "media_time_us", "monotonic_ns", "participant", "session", "stimulus_set",
          "clip_sha256", "wall_time", "app_version", "data"]


def test_every_field_of_every_kind_of_record_forged_to_any_wrong_value(study, tmp_path):
    """Systematically: one record of each event, each field (and each data field the readers
    use), each of a list of wrong values."""
    from study_app.protocol.log import DATA_RULES

    root, key, victim, records = study
    firsts = {}
    for k, r in enumerate(records):
        firsts.setdefault(r["event"], k)
    cases = 0
    for event, k in sorted(firsts.items()):
        targets = [(f, None) for f in FIELDS] + [("data", name) for name, *_ in DATA_RULES.get(event, ())]
        for field, sub in targets:
            for value in NASTY:
                def edit(recs, k=k, field=field, sub=sub, value=value):
                    if sub is None:
                        recs[k][field] = value
                    else:
                        recs[k]["data"][sub] = value
                    return recs
                folder, path = folder_with(root, victim, tmp_path / f"c{cases}", records, edit)
                check(root, key, folder, path)
                cases += 1
    assert cases > 1000


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_forged_log_is_excluded_or_scored_never_a_traceback(study, tmp_path_factory, data):
    root, key, victim, records = study
    kind, k, edit = data.draw(edits(len(records)))
    folder, path = folder_with(root, victim, tmp_path_factory.mktemp("try"), records, edit)
    check(root, key, folder, path)
