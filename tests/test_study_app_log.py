"""Session logs: append-only, durable per record, never overwritten, readable after a kill."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap

import pytest

from study_app.log import LogError, SessionLog, check_participant, read_log


def test_records_round_trip_with_every_field(tmp_path):
    with SessionLog.create(tmp_path, "P017", 1, "set123") as log:
        log.write("session_start", group=2, order=["sa", "sb"], order_seed=99)
        log.write("clip_start", clip="sa", clip_sha256="ab" * 32, phase="first", media_time_us=0)
        log.write("mark_press", clip="sa", clip_sha256="ab" * 32, phase="first", media_time_us=1_233_333)
        path = log.path
    assert path.parent.name == "P017" and path.name.startswith("P017-s01-") and path.suffix == ".jsonl"
    data = read_log(path)
    assert not data.truncated and data.participant == "P017"
    assert [r["event"] for r in data.records] == ["session_start", "clip_start", "mark_press"]
    assert [r["seq"] for r in data.records] == [0, 1, 2]
    assert data.records[0]["data"] == {"group": 2, "order": ["sa", "sb"], "order_seed": 99}
    press = data.records[2]
    assert press["media_time_us"] == 1_233_333 and press["phase"] == "first" and press["stimulus_set"] == "set123"
    assert press["monotonic_ns"] >= data.records[1]["monotonic_ns"]
    assert press["wall_time"].endswith("+00:00")


def test_a_log_is_never_overwritten(tmp_path):
    log = SessionLog.create(tmp_path, "P1", 1, "s")
    log.write("session_start")
    log.close()
    before = log.path.read_bytes()
    with pytest.raises(FileExistsError):
        SessionLog(log.path, "P1", 1, "s")
    assert log.path.read_bytes() == before
    again = SessionLog.create(tmp_path, "P1", 1, "s")  # a new start is a new file
    assert again.path != log.path
    again.close()


def test_every_record_survives_a_kill(tmp_path):
    """The writer is killed with SIGKILL right after its 50th record: all 50 are on disk."""
    code = textwrap.dedent(f"""
        import sys, time
        from study_app.log import SessionLog
        log = SessionLog.create({str(tmp_path)!r}, "P2", 1, "s")
        for i in range(50):
            log.write("mark_press", clip="c", phase="first", media_time_us=i * 33_333)
        print(log.path, flush=True)
        time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    path = proc.stdout.readline().strip()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    data = read_log(path)
    assert len(data.records) == 50 and [r["media_time_us"] for r in data.records][-1] == 49 * 33_333


def test_a_line_cut_short_by_a_crash_is_dropped_and_reported(tmp_path):
    log = SessionLog.create(tmp_path, "P3", 2, "s")
    log.write("session_start")
    log.write("clip_start", clip="c", phase="first", media_time_us=0)
    log.close()
    with open(log.path, "a") as f:
        f.write('{"schema": "facestudy.session-log", "seq": 2, "ev')  # the app died mid-write
    data = read_log(log.path)
    assert data.truncated and len(data.records) == 2


def test_malformed_logs_are_refused_naming_the_line(tmp_path):
    log = SessionLog.create(tmp_path, "P4", 1, "s")
    for _ in range(3):
        log.write("break_start")
    log.close()
    lines = log.path.read_text().splitlines()
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([lines[0], "not json", lines[2]]) + "\n")
    with pytest.raises(LogError, match=r"bad.jsonl:2: not a JSON record"):
        read_log(bad)
    gap = tmp_path / "gap.jsonl"
    gap.write_text("\n".join([lines[0], lines[2]]) + "\n")
    with pytest.raises(LogError, match="record number 2 where 1 was expected"):
        read_log(gap)
    other = tmp_path / "other.jsonl"
    rec = json.loads(lines[0])
    rec["schema_version"] = 99
    other.write_text(json.dumps(rec) + "\n")
    with pytest.raises(LogError, match="version 99"):
        read_log(other)


@pytest.mark.parametrize("pid", ["John Smith", "", "P", "017", "alice", "P-017", "P0170000"])
def test_participant_ids_must_be_codes(pid):
    with pytest.raises(ValueError, match="not a name"):
        check_participant(pid)


def test_unknown_events_and_phases_are_refused(tmp_path):
    with SessionLog.create(tmp_path, "P5", 1, "s") as log:
        with pytest.raises(ValueError, match="unknown event"):
            log.write("predicted_seen")
        with pytest.raises(ValueError, match="unknown phase"):
            log.write("clip_start", phase="third")
