"""The rules that decide which logs and sessions are scored (analysis/scoring/load.py): each case, once
silently accepted and changing the numbers, is now refused or excluded, naming the file."""

from __future__ import annotations

import json
import re

import pytest
from conftest import log_of, rewrite

from analysis.scoring.load import StudyMismatchError, load_sessions
from analysis.simulation.observers import ObserverModel, write_logs
from stimuli.synthetic import write_key
from study_app.protocol.log import LogError, read_log


@pytest.fixture
def study(tmp_path):
    key = write_key(tmp_path / "key" / "key.json", n_items=4)
    write_logs(key, tmp_path / "logs", 3, ObserverModel(), seed=2)
    return tmp_path / "key", tmp_path / "logs"


def test_the_simulated_study_loads_as_three_sessions(study):
    key, logs = study
    s = load_sessions(key, logs)
    assert [str(x) for x in s.sessions] == ["S001 session 1", "S002 session 1", "S003 session 1"]
    assert not s.excluded and not s.invalid and not s.incomplete and s.files == 3


def test_clips_before_an_accepted_consent_exclude_the_session_naming_the_file(study):
    key, logs = study
    path = rewrite(log_of(logs, "S002"), lambda recs: [r for r in recs if r["event"] != "consent"])
    s = load_sessions(key, logs)
    (sid, files, why), = s.excluded
    assert str(sid) == "S002 session 1" and files == (path,)
    assert "before consent was accepted" in why and f"{path}:" in why
    assert "S002" not in {lg.participant for lg in s.logs}


def test_a_mark_without_a_media_time_is_not_scored_and_names_its_line(study):
    from analysis.scoring.table import score_table

    key, logs = study

    def drop_time(recs):
        k = next(i for i, r in enumerate(recs) if r["event"] == "mark_press" and r["phase"] == "first"
                 and r["clip"].startswith("c"))  # a scored clip, not the practice
        recs[k]["media_time_us"] = None
        return recs

    path = rewrite(log_of(logs, "S001"), drop_time)
    line = next(k + 1 for k, r in enumerate(read_log(path).records) if r["media_time_us"] is None
                and r["event"] == "mark_press")
    s = load_sessions(key, logs)
    ((pid, clip, phase), why), = s.invalid.items()
    assert (pid, phase) == ("S001", "first") and f"{path}:{line}" in why
    t = score_table(s)
    row = t[(t["participant"] == "S001") & (t["stimulus"] == clip) & (t["phase"] == "first")].iloc[0]
    assert row["excluded"] == "invalid marks"


def test_marks_past_the_end_are_clamped_within_a_frame_and_refused_beyond(study):
    key, logs = study
    k = read_log(log_of(logs, "S003"))
    entry = next(r for r in k.records if r["event"] == "intervals_final")
    end_us = None

    def late(by_us):
        def edit(recs):
            nonlocal end_us
            for r in recs:
                if r["event"] == "intervals_final" and r["clip"] == entry["clip"]:
                    from stimuli.bundle.key import read_key

                    end_us = int(round(read_key(key).entries[r["clip"]].duration_s * 1e6))
                    r["data"]["intervals_us"] = [[end_us - 500_000, end_us + by_us]]
                    if "edges_live" in r["data"]:  # one pair of flags per interval
                        r["data"]["edges_live"] = [[False, False]]
            return recs
        return edit

    rewrite(log_of(logs, "S003"), late(10_000))  # 10 ms past the end: within the last frame
    s = load_sessions(key, logs)
    assert s.clamped == 1 and not s.invalid
    rec = next(r for lg in s.logs if lg.participant == "S003" for r in lg.records
               if r["event"] == "intervals_final" and r["clip"] == entry["clip"])
    assert rec["data"]["intervals_us"] == [[end_us - 500_000, end_us]]
    rewrite(log_of(logs, "S003"), late(900_000))  # almost a second past the end
    assert ("S003", entry["clip"], "repeated") in load_sessions(key, logs).invalid


@pytest.mark.parametrize("change", ["negative", "swapped"])
def test_negative_or_swapped_marks_are_invalid(study, change):
    key, logs = study

    def edit(recs):
        presses = [r for r in recs if r["event"] == "mark_press" and r["phase"] == "first" and r["clip"][0] == "c"]
        p = presses[0]
        r = next(x for x in recs if x["event"] == "mark_release" and x["clip"] == p["clip"] and x["seq"] > p["seq"])
        if change == "negative":
            p["media_time_us"] = -40_000
        else:
            p["media_time_us"], r["media_time_us"] = r["media_time_us"] + 1, p["media_time_us"]
        return recs

    rewrite(log_of(logs, "S001"), edit)
    s = load_sessions(key, logs)
    assert len(s.invalid) == 1 and next(iter(s.invalid))[0] == "S001"


def test_a_second_session_of_a_participant_is_left_out(study, tmp_path):
    key, logs = study
    from stimuli.bundle.key import read_key

    write_logs(read_key(key), tmp_path / "other", 3, ObserverModel(), seed=5)  # other marks, same codes
    src = log_of(tmp_path / "other", "S001")

    def as_session_2(recs):
        for r in recs:
            r["session"] = 2
        return recs

    rewrite(src, as_session_2, name=src.name.replace("-s01-", "-s02-"), folder=logs / "S001")
    s = load_sessions(key, logs)
    (sid, _, why), = s.excluded
    assert str(sid) == "S001 session 2" and "a later session of S001" in why
    assert [str(x) for x in s.sessions] == ["S001 session 1", "S002 session 1", "S003 session 1"]


def excluded_for(s, code):
    """The one exclusion of participant ``code``'s session 1 (its files, its reason)."""
    (files, why), = [(x.files, x.reason) for x in s.excluded if x.session == f"{code} session 1"]
    return files, why


def test_a_resumed_session_whose_earlier_log_is_missing_is_excluded_or_refused_when_strict(study):
    key, logs = study

    def resumes_a_lost_log(recs):
        recs[0]["data"]["resumes"] = ["S002/S002-s01-20200101T000000000000Z.jsonl"]
        return recs

    path = rewrite(log_of(logs, "S002"), resumes_a_lost_log)
    message = rf"{path.name}: resumes S002-s01-20200101T000000000000Z.jsonl, which is not among the logs"
    with pytest.raises(StudyMismatchError, match=message):
        load_sessions(key, logs, strict=True)
    s = load_sessions(key, logs)
    files, why = excluded_for(s, "S002")
    assert files == (path,) and re.search(message, why)
    assert [str(x) for x in s.sessions] == ["S001 session 1", "S003 session 1"]


def test_a_log_copied_under_another_participant_code_is_excluded_or_refused_when_strict(study):
    key, logs = study
    src = log_of(logs, "S001")

    def as_s099(recs):
        for r in recs:
            r["participant"] = "S099"
        return recs

    copy = rewrite(src, as_s099, name=src.name.replace("S001", "S099"), folder=logs / "S099")
    with pytest.raises(StudyMismatchError, match="a copied log|does not follow from participant S099"):
        load_sessions(key, logs, strict=True)
    s = load_sessions(key, logs)
    files, why = excluded_for(s, "S099")
    assert files == (copy,) and "a copied log" in why and "S099" not in {lg.participant for lg in s.logs}
    assert [str(x) for x in s.sessions] == ["S001 session 1", "S002 session 1", "S003 session 1"]
    # alone (the original removed), it still cannot pass: its clip order was drawn for S001
    src.unlink()
    with pytest.raises(StudyMismatchError, match="clip order does not follow from participant S099"):
        load_sessions(key, logs, strict=True)
    assert "clip order does not follow from participant S099" in excluded_for(load_sessions(key, logs), "S099")[1]


def test_a_name_in_a_log_never_reaches_a_table(study):
    key, logs = study

    def named(recs):
        for r in recs:
            r["participant"] = "Jane Doe"
        return recs

    path = rewrite(log_of(logs, "S003"), named)
    with pytest.raises(LogError, match="participant 'Jane Doe' is not a pseudonymous code"):
        load_sessions(key, logs, strict=True)
    s = load_sessions(key, logs)  # excluded as a file: the name is in no table, not even the exclusions'
    (x,) = s.excluded
    assert x.files == (path,) and "participant 'Jane Doe' is not a pseudonymous code" in x.reason
    assert x.session == "S003 session 1" and "Jane" not in x.session


def test_a_report_over_a_forged_a_conflicting_and_a_silent_log_analyses_the_rest_unchanged(tmp_path):
    """Issue 24's acceptance: the report runs (rc 0), lists the three with their reasons, and every
    other participant's rows are exactly those of a report without them."""
    import shutil
    import subprocess
    import sys

    import pandas as pd

    from stimuli.bundle.key import read_key

    key = write_key(tmp_path / "key" / "key.json", n_items=4)
    logs = tmp_path / "logs"
    write_logs(key, logs, 8, ObserverModel(), seed=3)
    clean = tmp_path / "clean"
    for code in ("S001", "S002", "S003", "S004", "S005"):
        shutil.copytree(logs / code, clean / code)

    def second_first_viewing(recs):  # a forger adds a first viewing of a finished clip (chain recomputed)
        k = next(i for i, r in enumerate(recs) if r["event"] == "clip_end" and r["clip"][0] == "c")
        start = next(i for i in range(k, -1, -1) if recs[i]["event"] == "clip_start")
        return recs[:-1] + [dict(r) for r in recs[start:k + 1]] + recs[-1:]

    forged = rewrite(log_of(logs, "S006"), second_first_viewing)
    other = tmp_path / "other"
    write_logs(read_key(tmp_path / "key"), other, 7, ObserverModel(), seed=4)
    first7 = log_of(logs, "S007")
    conflicting = rewrite(log_of(other, "S007"), lambda recs: recs, name=first7.name.replace("-s01-2", "-s01-3"),
                          folder=logs / "S007")  # a second run of S007's session 1 that names no earlier log

    def silent(recs):
        recs[0]["data"]["audio"] = {"required": False, "device": None}
        return recs

    quiet = rewrite(log_of(logs, "S008"), silent)
    run = [sys.executable, "-m", "analysis", "report", "--pb-sims", "0", "--key", str(tmp_path / "key"),
           "--bootstrap", "100"]
    for folder, out in ((logs, "report"), (clean, "base")):
        r = subprocess.run([*run, "--logs", str(folder), "--out", str(tmp_path / out)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-2000:]
    stats = json.loads((tmp_path / "report" / "stats.json").read_text())
    why = {tuple(x["files"]): x["reason"] for x in stats["data"]["excluded_sessions"]}
    assert set(why) == {(str(forged),), (str(conflicting),), (str(quiet),)}
    assert "leaves the session plan" in why[(str(forged),)] and f"{forged}:" in why[(str(forged),)]
    assert "started afresh" in why[(str(conflicting),)]
    assert "without sound" in why[(str(quiet),)] and "--include-silent" in why[(str(quiet),)]
    html = (tmp_path / "report" / "report.html").read_text()
    assert all(str(p) in html for p in (forged, conflicting, quiet))
    for table in ("scores.csv", "participants.csv"):
        a = pd.read_csv(tmp_path / "report" / "tables" / table)
        b = pd.read_csv(tmp_path / "base" / "tables" / table)
        a = a[a["participant"].isin(b["participant"].unique())].reset_index(drop=True)
        pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert set(pd.read_csv(tmp_path / "report" / "tables" / "participants.csv")["participant"]) == {
        "S001", "S002", "S003", "S004", "S005", "S007"}  # S007's first log, consistent on its own, is scored


def test_an_unreadable_a_huge_and_a_non_utf8_log_are_excluded_by_name(study):
    key, logs = study
    (logs / "S009").mkdir()
    huge = logs / "S009" / "S009-s01-20260101T000000000000Z.jsonl"
    with open(huge, "wb") as f:
        f.truncate(1_500_000_000)  # 1.5 GB (sparse): refused by its size, never read
    src = log_of(logs, "S002")
    raw = src.read_bytes()
    src.write_bytes(raw[:200] + b"\xff" + raw[201:])
    s = load_sessions(key, logs)
    why = {x.files: x.reason for x in s.excluded}
    assert "a session log is at most" in why[(huge,)] and "1,500,000,000 bytes" in why[(huge,)]
    assert f"{src}:1: not UTF-8 text" in why[(src,)]
    assert [str(x) for x in s.sessions] == ["S001 session 1", "S003 session 1"]
    with pytest.raises(LogError, match="not UTF-8 text"):
        load_sessions(key, logs, strict=True)
