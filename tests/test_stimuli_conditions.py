"""Conditions: other systems' track files (Audio2Face JSON, plain CSV), command templates, the
mismatched control, their composition per interval, and the errors for bad input (real FACEGOOD
takes; nothing rendered but in the one build test)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_study import STUDY, write_study

from model.shapes import livelink_name
from model.tracks.formats import read_audio2face_json, read_plain_csv, read_track
from model.tracks.track import TrackError
from stimuli.design.study import StudyError


def a2f_export(path: Path, track, *, fps: float | None = None, names=None, pascal=False) -> Path:
    """An Audio2Face blendshape export in its real layout (exportFps, trackPath, numPoses,
    numFrames, facsNames, weightMat, joints, rotations, translations)."""
    names = list(names or track.names)
    w = track.select(names).weights
    doc = {"exportFps": fps or track.fps, "trackPath": "/World/audio2face/CoreFullface", "numPoses": len(names),
           "numFrames": len(w), "facsNames": [livelink_name(n) if pascal else n for n in names],
           "weightMat": w.astype(float).round(6).tolist(), "joints": ["jaw", "eye_L", "eye_R"],
           "rotations": [[[0, 0, 0, 1]] * 3] * len(w), "translations": [[[0, 0, 0]] * 3] * len(w)}
    path.write_text(json.dumps(doc))
    return path


def plain_csv(path: Path, track, *, clock="time", times=None) -> Path:
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow([clock, *track.names])
        for i, row in enumerate(track.weights):
            t = times[i] if times is not None else (i / track.fps if clock == "time" else i)
            out.writerow([f"{t:.6f}" if clock == "time" else i, *(f"{v:.7g}" for v in row)])
    return path


# --- readers ---

def test_audio2face_export_reads_back_with_names_mapped_to_arkit(take01, tmp_path):
    track = take01.track
    p = a2f_export(tmp_path / "a.json", track, pascal=True)  # PascalCase facsNames, as some A2F solves write
    got = read_audio2face_json(p)
    assert got.names == track.names and got.fps == track.fps
    np.testing.assert_allclose(got.weights, track.weights, atol=1e-6)
    assert read_track(p).frames == track.frames


@pytest.mark.parametrize("change, message", [
    (lambda d: d.update(numFrames=d["numFrames"] + 1), r"weightMat has shape \(\d+, \d+\) but numFrames"),
    (lambda d: d.update(facsNames=d["facsNames"][:-1]), "numPoses"),
    (lambda d: d["facsNames"].__setitem__(0, "smileBig"), "'smileBig'"),
    (lambda d: d["weightMat"][5].__setitem__(2, float("nan")), "at frame 5 is nan"),
    (lambda d: d["weightMat"][7].__setitem__(1, 1.3), "at frame 7 is 1.3"),
    (lambda d: d.pop("exportFps"), "no exportFps"),
])
def test_audio2face_export_errors_say_what_is_wrong(take01, tmp_path, change, message):
    p = a2f_export(tmp_path / "a.json", take01.track.slice_frames(0, 20))
    doc = json.loads(p.read_text())
    change(doc)
    p.write_text(json.dumps(doc))  # NaN as JSON5-style NaN, which Python reads back
    with pytest.raises(TrackError, match=message) as err:
        read_audio2face_json(p)
    assert str(p) in str(err.value)


def test_audio2face_overshoot_within_tolerance_is_clipped(take01, tmp_path):
    p = a2f_export(tmp_path / "a.json", take01.track.slice_frames(0, 20))
    doc = json.loads(p.read_text())
    doc["weightMat"][3][0] = 1.01
    doc["weightMat"][4][0] = -0.015
    p.write_text(json.dumps(doc))
    w = read_audio2face_json(p).weights
    assert w[3, 0] == 1.0 and w[4, 0] == 0.0


def test_plain_csv_with_time_or_frame_column(take01, tmp_path):
    track = take01.track.slice_frames(0, 90)
    by_time = read_plain_csv(plain_csv(tmp_path / "t.csv", track))
    assert by_time.names == track.names and by_time.fps == pytest.approx(30.0)
    np.testing.assert_allclose(by_time.weights, track.weights, atol=1e-6)
    p = plain_csv(tmp_path / "f.csv", track, clock="frame")
    with pytest.raises(TrackError, match="needs the frame rate"):
        read_plain_csv(p)
    assert read_plain_csv(p, fps=30.0).frames == 90
    assert read_track(p, fps=30.0).frames == 90  # .csv without a Timecode header: plain


def test_plain_csv_off_grid_rows_are_interpolated_and_bad_values_named(take01, tmp_path):
    track = take01.track.slice_frames(0, 31)
    times = np.arange(31) / 30.0
    times[10] += 0.01  # one row 10 ms late
    got = read_plain_csv(plain_csv(tmp_path / "j.csv", track, times=times))
    assert got.frames == 31
    j = track.names.index("jawOpen")
    x = track.weights[:, j].astype(float)
    expected = np.interp(10 / 30.0, times, x)  # the on-grid time, between the given rows
    assert got.weights[10, j] == pytest.approx(expected, abs=1e-6)
    bad = track.weights.copy()
    bad[4, j] = 1.5
    with pytest.raises(TrackError, match=r"'jawOpen' at frame 4 is 1\.5"):
        read_plain_csv(_write_raw(tmp_path / "b.csv", track.names, bad))


def _write_raw(path: Path, names, weights) -> Path:
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["time", *names])
        for i, row in enumerate(weights):
            out.writerow([i / 30.0, *row])
    return path


# --- studies with conditions (planned and composed; not rendered) ---

def study_with(tmp_path: Path, conditions: str, schedule_count: int = 2, versions: int = 2, base: str = STUDY) -> Path:
    """The tiny study (``base``) with ``conditions``, longer clips (15 and 16.5 s) and shorter
    intervals, so that 3 versions x 3 intervals fit."""
    text = base.replace("count = 1\n", f"count = {schedule_count}\n").replace("versions = 2", f"versions = {versions}")
    for old, new in (("min_duration = 1.5", "min_duration = 0.5"), ("max_duration = 2.0", "max_duration = 0.8"),
                     ("min_gap = 1.0", "min_gap = 0.3"), ("end = 22.0", "end = 30.0"),
                     ("start = 5.0, end = 8.0", "start = 5.0, end = 12.0"),
                     ("start = 17.0, end = 20.0", "start = 17.0, end = 24.0")):
        assert old in text
        text = text.replace(old, new)
    return write_study(tmp_path, text.replace("[takes.a]", conditions + "\n[takes.a]"))


def test_three_conditions_planned_composed_and_balanced(tmp_path, corpus):
    from dataclasses import replace

    from stimuli.build import compose_all
    from stimuli.build_plan import plan

    a = corpus.load("1114_2_01").track
    other = replace(a, weights=a.weights[::-1].copy())  # take a's capture backwards, written at 60 fps
    a2f = a2f_export(tmp_path / "a2f_a.json", other.resample(60.0), fps=60.0)
    b_track = corpus.load("1114_2_03").track
    plain = plain_csv(tmp_path / "b.csv", b_track)
    conditions = f"""
[conditions.lstm]
source = "model"
[conditions.theirs]
source = "tracks"
tracks = {{a = "{a2f.name}", b = "{plain.name}"}}
[conditions.control]
source = "mismatched"
"""
    p = plan(study_with(tmp_path, conditions, schedule_count=3, versions=3), cache=tmp_path / "cache")
    assert [c.name for c in p.conditions] == ["lstm", "theirs", "control"]
    composed = compose_all(p, tmp_path / "cache")
    driven = list(p.driven)
    checked = {1: 0, 2: 0}
    for s in p.stimuli:
        if s.practice:
            continue
        assert sorted(s.schedule.conditions) == [0, 1, 2]
        c = composed[s.id]
        for (start, end), k in zip(s.schedule.predicted, s.schedule.conditions, strict=True):
            mid = int((start + end) / 2 * 30)
            shown = c.shown.select(driven).weights[mid]
            if k == 1 and s.clip.take == "a":  # Audio2Face file: the other take's capture, resampled 60 -> 30 fps
                cut = int(round(s.clip.turns[0].start * 30)) + mid
                np.testing.assert_allclose(shown, other.select(driven).weights[cut], atol=2e-3)
                checked[1] += 1
            if k == 2:  # mismatched: take b's capture shown with take a's voice (and a's with b's)
                src = corpus.load("1114_2_03" if s.clip.take == "a" else "1114_2_01").track
                seg = [t for t in s.clip.turns if t.speaker == "avatar"][0]
                if s.clip.take == "a":
                    cut = int(round(seg.start * 30)) + mid
                    np.testing.assert_allclose(shown, src.select(driven).weights[cut], atol=1e-5)
                    checked[2] += 1
    assert checked[1] == 3 and checked[2] == 3  # one interval of each in each of the 3 versions of "mono"
    # every slot place shows every condition once across the 3 versions
    mono = sorted((s for s in p.stimuli if s.clip.name == "mono"), key=lambda s: s.version)
    for k in range(3):
        assert sorted(s.schedule.conditions[k] for s in mono) == [0, 1, 2]


@pytest.mark.parametrize("conditions, message", [
    ('[conditions.x]\nsource = "tracks"\ntracks = {a = "short.csv", b = "short.csv"}',
     r"conditions\.x, take 'a': the track lasts 3\.000 s .* within 3 frames"),
    ('[conditions.x]\nsource = "tracks"\ntracks = {a = "nojaw.csv", b = "nojaw.csv"}',
     r"conditions\.x, take 'a': the track has no jawOpen"),
    ('[conditions.x]\nsource = "tracks"\ntracks = {a = "short.csv"}', r"conditions\.x\.tracks: no track for take 'b'"),
    ('[conditions.x]\nsource = "command"\ncommand = "false {audio} {out}"',
     r"conditions\.x, take 'a': the command exited with status 1"),
    ('[conditions.x]\nsource = "command"\ncommand = "true {audio} {out}"',
     r"conditions\.x, take 'a': the command exited with status 0 but wrote nothing"),
    (f'[conditions.x]\nsource = "command"\ntimeout_s = 1\ncommand = "{sys.executable} -c \'import time; '
     f'time.sleep(5)\' {{audio}} {{out}}"', r"conditions\.x, take 'a': the command did not finish within 1 s"),
    ('[conditions.x]\nsource = "command"\ncommand = "no-such-program-here {audio} {out}"',
     r"command not found: 'no-such-program-here'"),
    ('[conditions.x]\nsource = "command"\ncommand = "my-model {audio}"', r"must be text with \{audio\} and \{out\}"),
    ('[conditions.x]\nsource = "magic"', r"conditions\.x\.source = 'magic'"),
])
def test_bad_conditions_are_reported_before_anything_is_built(tmp_path, corpus, conditions, message):
    from stimuli.build import build

    t = corpus.load("1114_2_01").track
    plain_csv(tmp_path / "short.csv", t.slice_frames(0, 90))
    plain_csv(tmp_path / "nojaw.csv", t.select([n for n in t.names if n != "jawOpen"]))
    study = study_with(tmp_path, conditions + '\n[conditions.model]\nsource = "model"\n')
    with pytest.raises(StudyError, match=message):
        build(study, tmp_path / "out", progress=False)
    assert not (tmp_path / "out" / "bundle").exists() and not (tmp_path / "out" / "key").exists()


def test_command_runs_once_per_take_and_is_cached(tmp_path, corpus):
    """A real command: a Python script that writes a plain CSV track from the audio's length."""
    from stimuli.build_plan import plan

    script = tmp_path / "my_model.py"
    counter = tmp_path / "runs.txt"
    script.write_text(f"""
import csv, sys
import soundfile as sf
audio, out = sys.argv[1], sys.argv[2]
info = sf.info(audio)
n = round(info.frames / info.samplerate * 30)
with open({str(counter)!r}, "a") as f:
    f.write(audio + "\\n")
with open(out, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["frame", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthSmileLeft"])
    for i in range(n):
        w.writerow([i, 0.3 + 0.2 * (i % 10) / 10, 0, 0, 0, 0])
""")
    conditions = f"""
[conditions.model]
source = "model"
[conditions.mine]
source = "command"
output = "csv"
command = "{sys.executable} {script} {{audio}} {{out}}"
"""
    study = study_with(tmp_path, conditions)
    with pytest.raises(StudyError, match=r"conditions\.mine, take 'a': .*needs the frame rate"):
        plan(study, cache=tmp_path / "cache")
    # the driven shapes the model predicts are all needed: a real command must write them
    from model.speech.checkpoint import load_checkpoint

    shapes = load_checkpoint(None).shapes
    script.write_text(script.read_text().replace(
        '["frame", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthSmileLeft"]',
        f'["time", *{list(shapes)!r}]').replace(
        "w.writerow([i, 0.3 + 0.2 * (i % 10) / 10, 0, 0, 0, 0])",
        f"w.writerow([i / 30, 0.3 + 0.2 * (i % 10) / 10, *([0] * {len(shapes) - 1})])"))
    counter.unlink(missing_ok=True)
    p = plan(study, cache=tmp_path / "cache")
    runs = [r for c in p.conditions for r in c.runs]
    assert sorted(r["take"] for r in runs) == ["a", "b"] and all(r["exit_status"] == 0 for r in runs)
    assert len(counter.read_text().splitlines()) == 2
    plan(study, cache=tmp_path / "cache")  # cached by command and audio: not run again
    assert len(counter.read_text().splitlines()) == 2
    mine = p.conditions[1].tracks["a"]
    assert mine.frames == p.takes["a"].track.frames and mine.names[0] == shapes[0]


def test_condition_and_clip_problems_come_in_one_list(tmp_path, corpus):
    from stimuli.build_plan import plan

    plain_csv(tmp_path / "short.csv", corpus.load("1114_2_01").track.slice_frames(0, 90))
    study = study_with(tmp_path, '[conditions.x]\nsource = "tracks"\ntracks = {a = "short.csv", b = "short.csv"}\n')
    text = study.read_text()
    study.write_text(text.replace("end = 30.0", "end = 999.0"))
    with pytest.raises(StudyError) as err:
        plan(study, cache=tmp_path / "cache")
    text = str(err.value)
    assert "conditions.x, take 'a': the track lasts 3.000 s" in text
    assert "999" in text  # the clip's problem, in the same report


@pytest.mark.parametrize("spelling, fps", [("BlendshapeCount", 60), ("BlendShapeCount", 30)])
def test_live_link_face_csvs_as_the_app_exports_them_pass_check_as_captures_and_as_tracks(tmp_path, corpus,
                                                                                          spelling, fps):
    """The app's CSVs of real motion (a dropped frame each) as take a's capture, beside its audio,
    and as another system's tracks for both takes: `python -m stimuli check` plans the study."""
    import subprocess

    from livelink_asset import app_export

    a, b = corpus.load("1114_2_01").track, corpus.load("1114_2_03").track
    app_export(tmp_path / "a-capture.csv", a, fps, spelling=spelling, drop=(500,))
    app_export(tmp_path / "a-theirs.csv", a.slice_frames(3, a.frames), fps, spelling=spelling, drop=(77,))
    app_export(tmp_path / "b-theirs.csv", b, fps, spelling=spelling, drop=(1200,))
    text = STUDY.replace('[takes.a]\nfacegood = "1114_2_01"',
                         '[takes.a]\naudio = "data:facegood/wav/1114_2_01.wav"\ncapture = "a-capture.csv"')
    assert "a-capture.csv" in text
    conditions = """
[conditions.model]
source = "model"
[conditions.phone]
source = "tracks"
tracks = {a = "a-theirs.csv", b = "b-theirs.csv"}
"""
    study = study_with(tmp_path, conditions, base=text)
    out = subprocess.run([sys.executable, "-m", "stimuli", "check", str(study)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "interpolating the missing frames" in out.stderr and "a-capture.csv" in out.stderr
    from stimuli.build_plan import plan

    p = plan(study, cache=tmp_path / "cache")
    assert [c.name for c in p.conditions] == ["model", "phone"]
