"""Session logs: append-only, durable per record, never overwritten, readable after a kill."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap

import pytest

from study_app.protocol.log import LogError, SessionLog, check_participant, read_log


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
        from study_app.protocol.log import SessionLog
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


def _three_records(tmp_path):
    log = SessionLog.create(tmp_path / "logs", "P4", 1, "s")
    for t in (0, 1, 2):
        log.write("break_start", media_time_us=t)
    log.close()
    return log.path, log.path.read_text().splitlines()


def _tampered(tmp_path, name, lines, folder="tampered"):
    """The lines written under the original file name (the chain's first link is the name)."""
    path = tmp_path / folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_malformed_logs_are_refused_naming_the_line(tmp_path):
    path, lines = _three_records(tmp_path)
    with pytest.raises(LogError, match=rf"{path.name}:2: not a JSON record"):
        read_log(_tampered(tmp_path, path.name, [lines[0], "not json", lines[2]]))
    rec = json.loads(lines[0])
    rec["schema_version"] = 99
    with pytest.raises(LogError, match="version 99"):
        read_log(_tampered(tmp_path, path.name, [json.dumps(rec)], "other"))


def test_the_hash_chain_names_the_line_of_an_edit_a_deletion_a_reordering_or_a_rename(tmp_path):
    path, lines = _three_records(tmp_path)
    assert read_log(path).chained and len(read_log(path).records) == 3
    edited = json.loads(lines[1])
    edited["media_time_us"] = 5  # a changed mark time, chain field left as it was
    cases = {"edit": ([lines[0], json.dumps(edited, separators=(",", ":")), lines[2]], 3, "line 2 was edited"),
             "deletion": ([lines[0], lines[2]], 2, "line 1 was edited, removed or reordered"),
             "reordering": ([lines[0], lines[2], lines[1]], 2, "line 1 was edited, removed or reordered")}
    for folder, (new, line, what) in cases.items():
        with pytest.raises(LogError, match=rf"{path.name}:{line}: the hash chain breaks here \(.*\)") as err:
            read_log(_tampered(tmp_path, path.name, new, folder))
        assert what.split(" was")[0] in str(err.value), folder
    renamed = _tampered(tmp_path, path.name.replace("P4-s01", "P4-s02"), lines, "renamed")
    with pytest.raises(LogError, match=r":1: the hash chain breaks here \(the file was renamed"):
        read_log(renamed)


def test_a_log_written_before_the_hash_chain_is_read_as_unchained(tmp_path):
    path, lines = _three_records(tmp_path)
    old = []
    for line in lines:
        rec = json.loads(line)
        rec.pop("prev_sha256")
        rec["schema"] = rec.pop("format")
        rec["schema_version"] = 1
        old.append(json.dumps(rec))
    data = read_log(_tampered(tmp_path, path.name, old, "v1"))
    assert not data.chained and [r["media_time_us"] for r in data.records] == [0, 1, 2]


def test_a_name_in_the_participant_field_is_refused_naming_the_line(tmp_path):
    path, lines = _three_records(tmp_path)
    recs = [json.loads(line) for line in lines]
    from study_app.protocol.log import line_sha256

    prev, out = line_sha256(path.name), []
    for r in recs:  # a forger who rewrites the chain, but puts a name in the file
        r["participant"], r["prev_sha256"] = "Jane Doe", prev
        out.append(json.dumps(r))
        prev = line_sha256(out[-1])
    with pytest.raises(LogError, match=rf"{path.name}:1: participant 'Jane Doe' is not a pseudonymous code"):
        read_log(_tampered(tmp_path, path.name, out))


def test_logs_and_their_folders_are_private(tmp_path):
    path, _ = _three_records(tmp_path)
    assert (path.stat().st_mode & 0o777) == 0o600
    assert (path.parent.stat().st_mode & 0o777) == 0o700 and ((tmp_path / "logs").stat().st_mode & 0o777) == 0o700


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
