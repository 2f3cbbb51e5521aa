"""The format marker every document starts with, and its reader's acceptance of older spellings;
atomic writes."""

import json

import numpy as np
import pytest

from conventions.errors import FacestudyError, FormatError, NotFoundError
from conventions.files import atomic_path, write_json_atomic
from conventions.formats import check_header, header


def test_header_and_its_check():
    doc = {**header("facestudy.thing", 2), "x": 1}
    assert doc == {"format": "facestudy.thing", "schema_version": 2, "x": 1}
    assert check_header(doc, "facestudy.thing", 2, "t.json", "thing") == 2
    with pytest.raises(FormatError, match=r"t.json: not a thing \(format 'other'"):
        check_header({"format": "other", "schema_version": 1}, "facestudy.thing", 2, "t.json", "thing")
    with pytest.raises(FormatError, match="t.json: thing schema_version 3; this version of facestudy reads 1..2"):
        check_header(header("facestudy.thing", 3), "facestudy.thing", 2, "t.json", "thing")
    with pytest.raises(FormatError, match="not an input plan"):
        check_header([1, 2], "facestudy.input-plan", 1, "p.json", "input plan")


def test_files_written_before_the_marker_was_unified_are_read(tmp_path):
    assert check_header({"schema": "facestudy.session-log", "schema_version": 1}, "facestudy.session-log", 1,
                        "a.jsonl", "log") == 1
    assert check_header({"format": "facestudy.track", "version": 1}, "facestudy.track", 1, "t.npz", "track") == 1
    # a track .npz as version 1 wrote it
    from model.tracks.track import load_npz

    np.savez_compressed(tmp_path / "old.npz", format="facestudy.track", version=1,
                        weights=np.full((3, 1), 0.5, np.float32), names=np.array(["jawOpen"]), fps=np.float64(30),
                        aux_names=np.array([], dtype=str), aux=np.zeros((3, 0), np.float32))
    t = load_npz(tmp_path / "old.npz")
    assert t.names == ("jawOpen",) and t.frames == 3
    # the bundled checkpoint's metadata predates the marker
    from model.speech.checkpoint import bundled_path

    meta = json.loads(bundled_path().with_suffix(".json").read_text())
    assert meta["version"] == 1 and "schema_version" not in meta


def test_a_session_log_of_the_old_spelling_is_read(tmp_path):
    from study_app.protocol.log import SessionLog, read_log

    with SessionLog.create(tmp_path, "P001", 1, "set") as log:
        log.write("consent", accepted=True)
    lines = [json.loads(x) for x in log.path.read_text().splitlines()]
    assert lines[0]["format"] == "facestudy.session-log" and "schema" not in lines[0]
    old = tmp_path / "old.jsonl"
    legacy = [{"schema": r.pop("format"), **{k: v for k, v in r.items() if k != "prev_sha256"},
               "schema_version": 1} for r in lines]  # version 1: no hash chain
    old.write_text("".join(json.dumps(r) + "\n" for r in legacy))
    assert read_log(old).records[0]["data"] == {"accepted": True}


def test_atomic_writes_leave_nothing_on_failure(tmp_path):
    target = tmp_path / "doc.json"
    write_json_atomic(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"a": 1} and sorted(p.name for p in tmp_path.iterdir()) == ["doc.json"]
    with pytest.raises(ValueError):  # NaN is not JSON
        write_json_atomic(target, {"a": float("nan")})
    assert json.loads(target.read_text()) == {"a": 1}


def test_one_exception_root():
    import analysis.results
    import analysis.scoring.load
    import model.data.audio
    import model.fitting.capture
    import model.rigs.rig
    import model.speech.checkpoint
    import model.tracks.track
    import stimuli.bundle.manifest
    import stimuli.design.schedule
    import stimuli.design.study
    import study_app.protocol.log

    for cls in (model.data.audio.AudioError, model.fitting.capture.CaptureError,
                model.speech.checkpoint.CheckpointError, model.rigs.rig.RigError, model.tracks.track.WeightError,
                model.tracks.track.MissingShapeError,
                stimuli.bundle.manifest.BundleError, stimuli.design.schedule.ScheduleError,
                stimuli.design.study.StudyError, study_app.protocol.log.LogError, analysis.results.ReportError,
                analysis.scoring.load.StudyMismatchError):
        assert issubclass(cls, FacestudyError), cls
    assert str(NotFoundError("no take 'x'")) == "no take 'x'"  # not quoted as a KeyError's would be
    assert issubclass(model.tracks.track.MissingShapeError, KeyError)
