"""The participant app, offscreen, driven by synthetic key events on a small generated bundle
(clips whose frames show their own index as a grey level)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import need_module

need_module("PyQt6.QtMultimedia")

from PyQt6.QtCore import Qt  # noqa: E402
from tiny_bundle import FPS, make_bundle  # noqa: E402

from stimuli.bundle.manifest import BundleError, read_manifest, verify_bundle  # noqa: E402
from study_app.protocol.log import read_log  # noqa: E402


@pytest.fixture
def bundle(tmp_path):
    return make_bundle(tmp_path / "bundle")


def events(driver):
    return [r["event"] for r in read_log(driver.log_path).records] if driver.log_path else []


def window(qtbot, bundle, tmp_path, show=False):
    from study_app.desktop.app import StudyWindow
    from study_app.desktop.driver import Driver

    w = StudyWindow(bundle, tmp_path / "logs", require_audio=False)
    qtbot.addWidget(w)
    if show:
        w.show()
    return w, Driver(w)


def key(qtbot, window, k, release=True):
    qtbot.keyPress(window, k)
    if release:
        qtbot.keyRelease(window, k)


def test_a_complete_session_with_both_phases_practice_and_a_break(qtbot, bundle, tmp_path):
    from study_app.desktop.app import TITLE

    w, d = window(qtbot, bundle, tmp_path, show=True)
    d.fill_setup("P002")
    assert d.group_suggested() == 2  # suggested from the code
    key(qtbot, w, Qt.Key.Key_Return)
    assert d.state == "consent"
    key(qtbot, w, Qt.Key.Key_Y)
    key(qtbot, w, Qt.Key.Key_Return)  # instructions
    clips_seen = []
    for _ in range(4):  # practice + 3 clips
        qtbot.waitUntil(lambda: d.state == "first" and d.frame_us is not None and d.frame_us > 300_000, timeout=10000)
        clips_seen.append(d.clip.id)
        qtbot.keyPress(w, Qt.Key.Key_Space)
        qtbot.keyPress(w, Qt.Key.Key_Space, Qt.KeyboardModifier.NoModifier)  # a second press while held: ignored
        qtbot.wait(200)
        qtbot.keyRelease(w, Qt.Key.Key_Space)
        qtbot.waitUntil(lambda: d.state == "repeated", timeout=10000)
        d.pause()
        d.seek(0.2)
        key(qtbot, w, Qt.Key.Key_BracketLeft)
        d.seek(0.7)
        key(qtbot, w, Qt.Key.Key_BracketRight)
        key(qtbot, w, Qt.Key.Key_Return)
        if d.state == "break":
            key(qtbot, w, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: d.state == "end", timeout=5000)
    assert w.windowTitle() == TITLE
    data = read_log(d.log_path)
    ev = [r["event"] for r in data.records]
    assert ev[:3] == ["session_start", "consent", "instructions"] and ev[-1] == "session_end"
    assert ev.count("clip_end") == 4 and ev.count("intervals_final") == 4 and ev.count("break_start") == 1
    assert ev.count("mark_press") == 4 and ev.count("mark_release") == 4  # the repeated press was ignored
    start = data.records[0]["data"]
    assert start["group"] == 2 and sorted(start["order"]) == sorted(bundle.groups[2])
    assert clips_seen[0] == bundle.practice.id and clips_seen[1:] == start["order"]
    for r in data.records:
        if r["event"] in ("mark_press", "mark_release"):
            assert r["phase"] == "first" and r["media_time_us"] is not None
            assert r["clip_sha256"] == bundle.stimulus(r["clip"]).sha256
        if r["event"] == "intervals_final":
            (a, b), = r["data"]["intervals_us"]
            assert abs(a - 200_000) < 50_000 and abs(b - 700_000) < 50_000
    presses = [r for r in data.records if r["event"] == "mark_press"]
    releases = [r for r in data.records if r["event"] == "mark_release"]
    for p, q in zip(presses, releases, strict=True):
        assert q["media_time_us"] > p["media_time_us"] >= 300_000
        assert q["monotonic_ns"] - p["monotonic_ns"] > 150e6  # held about 200 ms


def test_a_key_pressed_as_the_first_viewing_ends_is_ignored(qtbot, bundle, tmp_path):
    """Space pressed in the instant between a clip's end and the next screen (the end-of-media
    signal handled, the step not yet left): nothing is recorded for it, and the session goes on.
    Before the fix the press was written after clip_end, the state machine refused it and the
    app aborted (seen in CI as a driven session that stopped at the practice)."""
    from PyQt6.QtMultimedia import QMediaPlayer

    w, d = window(qtbot, bundle, tmp_path, show=True)
    d.fill_setup("P009")
    for k in (Qt.Key.Key_Return, Qt.Key.Key_Y, Qt.Key.Key_Return):
        key(qtbot, w, k)
    pressed = []

    def at_end(status):  # runs right after the window's own handler, before the step is left
        if status == QMediaPlayer.MediaStatus.EndOfMedia and d.state == "first" and not pressed:
            pressed.append(d.clip.id)
            qtbot.keyPress(w, Qt.Key.Key_Space)
            qtbot.keyRelease(w, Qt.Key.Key_Space)

    w.player.mediaStatusChanged.connect(at_end)
    qtbot.waitUntil(lambda: d.state == "repeated", timeout=10000)
    assert pressed == [bundle.practice.id]
    ev = events(d)
    assert ev[-2:] == ["clip_end", "clip_start"], ev  # the practice's repeated viewing began
    assert "mark_press" not in ev and "mark_release" not in ev
    key(qtbot, w, Qt.Key.Key_Return)  # the session goes on: the repeated viewing is confirmed
    qtbot.waitUntil(lambda: "intervals_final" in events(d), timeout=5000)


def test_declining_consent_records_only_the_refusal(qtbot, bundle, tmp_path):
    w, d = window(qtbot, bundle, tmp_path)
    d.fill_setup("P003")
    key(qtbot, w, Qt.Key.Key_Return)
    key(qtbot, w, Qt.Key.Key_N)
    assert d.state == "end"
    assert events(d) == ["session_start", "consent", "session_end"]
    assert read_log(d.log_path).records[1]["data"] == {"accepted": False}


def test_a_name_is_refused_as_participant_code(qtbot, bundle, tmp_path):
    w, d = window(qtbot, bundle, tmp_path)
    d.fill_setup("Jane Doe")
    key(qtbot, w, Qt.Key.Key_Return)
    assert d.state == "setup" and "not a name" in d.setup_message()
    assert not (tmp_path / "logs").exists()


def test_tampered_or_incomplete_bundles_are_refused_naming_the_clip(bundle, tmp_path):
    from study_app.__main__ import main

    bad = tmp_path / "bad"
    shutil.copytree(bundle.root, bad)
    m = read_manifest(bad)
    (bad / m.stimuli[0].file).write_bytes(b"not a video")
    with pytest.raises(BundleError, match=f"altered clip {m.stimuli[0].file}"):
        verify_bundle(m)
    assert main([str(bad)]) == 1
    (bad / m.stimuli[0].file).unlink()
    with pytest.raises(BundleError, match=f"missing clip {m.stimuli[0].file}"):
        verify_bundle(m)


DRIVER = """
import sys
from pathlib import Path
from PyQt6.QtCore import Qt, QTimer
from PyQt6.QtTest import QTest
from PyQt6.QtWidgets import QApplication
from stimuli.bundle.manifest import read_manifest
from study_app.desktop.app import StudyWindow
from study_app.desktop.driver import Driver

app = QApplication([])
w = StudyWindow(read_manifest(sys.argv[1]), Path(sys.argv[2]), require_audio=False)
w.show()
d = Driver(w)
d.fill_setup("P004")
for k in (Qt.Key.Key_Return, Qt.Key.Key_Y, Qt.Key.Key_Return):
    QTest.keyClick(w, k)

def tick():  # mark in every first viewing, confirm every repeated one at once
    if d.state == "first" and d.frame_us and d.frame_us > 300_000 and not d.held:
        QTest.keyPress(w, Qt.Key.Key_Space)
        QTimer.singleShot(150, lambda: QTest.keyRelease(w, Qt.Key.Key_Space))
    elif d.state == "repeated":
        QTest.keyClick(w, Qt.Key.Key_Return)

t = QTimer()
t.timeout.connect(tick)
t.start(50)
app.exec()
"""


def test_kill_mid_clip_then_resume(qtbot, tmp_path):
    """kill -9 during a first viewing: every completed mark is in the log, the log parses, and a
    restart for the same participant resumes at the clip, recorded as interrupted (module rule)."""
    import signal
    import subprocess
    import sys
    import time

    from study_app.desktop.app import StudyWindow

    bundle = make_bundle(tmp_path / "bundle", seconds=(1.5, 1.5, 1.5))
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, str(bundle.root), str(logs)])
    try:
        deadline = time.monotonic() + 60
        target = None
        while time.monotonic() < deadline and proc.poll() is None:
            files = list((logs / "P004").glob("*.jsonl")) if (logs / "P004").exists() else []
            if files:
                recs = read_log(files[0]).records
                starts = [r for r in recs if r["event"] == "clip_start" and r["phase"] == "first"]
                # practice, clip 1 done; clip 2 started and marked: kill now
                if len(starts) >= 3 and any(r["event"] == "mark_press" and r["clip"] == starts[2]["clip"]
                                            for r in recs):
                    target = starts[2]["clip"]
                    break
            time.sleep(0.02)
        assert target is not None, ("the driven session did not reach the third clip"
                                    + (f" (its app exited with {proc.returncode})" if proc.poll() is not None else ""))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        proc.kill()
    crashed = read_log(files[0])
    marks = [r for r in crashed.records if r["event"] == "mark_press"]
    assert len(marks) >= 3  # practice, clip 1 and the interrupted clip: nothing lost
    assert sum(r["event"] == "intervals_final" for r in crashed.records) == 2
    from study_app.desktop.driver import Driver

    w = StudyWindow(bundle, logs, require_audio=False)
    qtbot.addWidget(w)
    d = Driver(w)
    w.start_session("P004", 1, 1)
    assert d.state == "continue"
    recs = read_log(d.log_path).records
    assert recs[0]["data"]["resumes"] == [f"P004/{files[0].name}"]  # relative to the log folder: no home paths
    interrupted = [r for r in recs if r["event"] == "clip_interrupted"]
    assert [r["clip"] for r in interrupted] == [target]
    nxt = d.remaining()[0]
    assert nxt.clip == target and nxt.phase == "repeated"  # never a second first viewing
    assert crashed.path.read_bytes() == files[0].read_bytes()  # the crashed log is untouched


def test_index_frames_survive_coding(tmp_path):
    from stimuli.rendering.encode import decode_frames, write_mp4
    from study_app.desktop.timing import index_frames, read_index

    frames = index_frames(90)
    write_mp4(tmp_path / "i.mp4", iter(frames), 90, FPS, np.zeros(48000, np.float32), 16000)
    decoded = decode_frames(tmp_path / "i.mp4")
    assert [read_index(decoded[i]) for i in range(90)] == list(range(90))


def test_mark_media_time_matches_the_frame_on_screen(qtbot, tmp_path):
    """Marks posted when chosen frames arrive: the logged media time names the frame shown when
    the key event was handled, within one frame period for >= 99% of marks."""
    from study_app.desktop.timing import measure, write_timing_bundle

    errors = measure(write_timing_bundle(tmp_path / "bundle"), tmp_path / "logs")["logged"]
    assert len(errors) >= 50
    assert np.mean(np.abs(errors) <= 1) >= 0.99, np.unique(errors, return_counts=True)


def test_timeline_editing_with_the_mouse(qtbot):
    from PyQt6.QtCore import QPoint

    from study_app.desktop.app import Timeline

    tl = Timeline()
    qtbot.addWidget(tl)
    tl.resize(500, 40)
    tl.duration = 10.0
    tl.press(2.0)
    tl.move(4.0)
    tl.release(4.5)  # drag on empty space adds [2, 4.5]
    tl.press(6.0)
    tl.release(5.0)  # dragged leftwards: [5, 6]
    assert tl.intervals == [(2.0, 4.5), (5.0, 6.0)]
    tl.press(4.5, grab=0.1)  # grab the end of the first interval
    tl.release(5.5)  # now it overlaps the second: merged
    assert tl.intervals == [(2.0, 6.0)]
    tl.press(7.0)
    tl.release(7.0)  # a click without a drag adds nothing
    assert tl.intervals == [(2.0, 6.0)]
    qtbot.mouseClick(tl, Qt.MouseButton.RightButton, pos=QPoint(150, 20))  # 3.0 s: inside -> deleted
    assert tl.intervals == []


def test_a_held_mouse_button_marks_in_the_first_viewing(qtbot, bundle, tmp_path):
    w, d = window(qtbot, bundle, tmp_path, show=True)
    w.start_session("P011", 1, 1)
    key(qtbot, w, Qt.Key.Key_Y)
    key(qtbot, w, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: d.state == "first" and (d.frame_us or 0) > 200_000, timeout=10000)
    qtbot.mousePress(w, Qt.MouseButton.LeftButton)
    qtbot.wait(100)
    qtbot.mouseRelease(w, Qt.MouseButton.LeftButton)
    recs = read_log(d.log_path).records
    marks = [r for r in recs if r["event"] in ("mark_press", "mark_release")]
    assert [r["event"] for r in marks] == ["mark_press", "mark_release"]
    assert all(r["data"] == {"input": "mouse"} for r in marks)
    assert w.setup.versions.text() == ", ".join(bundle.groups[1])


def test_simulated_session_through_the_real_app_with_screenshots(bundle, tmp_path):
    from PIL import Image

    from study_app.desktop.simulated import run_session

    path = run_session(bundle, tmp_path / "logs", "P012", seed=3, screenshots=tmp_path / "shots",
                       mean_gap_s=0.5, mean_hold_s=0.2)
    data = read_log(path)
    ev = [r["event"] for r in data.records]
    assert ev[0] == "session_start" and ev[-1] == "session_end" and ev.count("intervals_final") == 4
    assert ev.count("mark_press") >= 1 and ev.count("mark_press") == ev.count("mark_release")
    shots = sorted(p.name for p in (tmp_path / "shots").glob("*.png"))
    for name in ("app-setup.png", "app-consent.png", "app-instructions.png", "app-first-viewing.png",
                 "app-repeated-viewing.png", "app-break.png", "app-end.png"):
        assert name in shots
    for name in shots:
        img = np.asarray(Image.open(tmp_path / "shots" / name).convert("L"), float)
        assert img.std() > 3, name  # not blank
    video = np.asarray(Image.open(tmp_path / "shots" / "app-first-viewing.png").convert("L"), float)
    assert video.std() > 20  # the video frame is in the screenshot


def test_a_real_session_needs_an_audio_output(bundle, tmp_path):
    """Offscreen there is no audio device: the app refuses a real session, naming the flag that
    tests and demos use (and that each session's log records)."""
    import os
    import subprocess
    import sys

    from PyQt6.QtMultimedia import QMediaDevices

    from study_app.desktop.app import AudioOutputError, StudyWindow

    if QMediaDevices.audioOutputs():
        pytest.skip("this machine has an audio output device")
    with pytest.raises(AudioOutputError, match="no audio output device"):
        StudyWindow(bundle, tmp_path / "logs")
    out = subprocess.run([sys.executable, "-m", "study_app", str(bundle.root), "--logs", str(tmp_path / "logs")],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "QT_QPA_PLATFORM": "offscreen"})
    assert out.returncode == 1 and "no audio output device" in out.stderr and "--without-audio" in out.stderr
    assert not (tmp_path / "logs").exists()


def test_session_start_records_the_machine(qtbot, bundle, tmp_path):
    from PyQt6.QtCore import QT_VERSION_STR

    w, d = window(qtbot, bundle, tmp_path, show=True)
    w.start_session("P021", 1, 1)
    data = read_log(d.log_path).records[0]["data"]
    assert data["audio"] == {"required": False, "device": None}
    assert data["screen"]["width"] > 0 and data["screen"]["height"] > 0 and data["screen"]["refresh_hz"] > 0
    assert data["versions"]["qt"] == QT_VERSION_STR and isinstance(data["versions"]["ffmpeg"], list)


def test_a_press_before_the_first_frame_is_logged_with_that_frames_time(qtbot, bundle, tmp_path):
    w, d = window(qtbot, bundle, tmp_path, show=True)
    w.start_session("P022", 1, 1)
    key(qtbot, w, Qt.Key.Key_Y)
    key(qtbot, w, Qt.Key.Key_Return)  # the practice clip starts: no frame shown yet
    assert d.state == "first" and d.frame_us is None
    qtbot.keyPress(w, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: (d.frame_us or 0) > 200_000, timeout=10000)
    qtbot.keyRelease(w, Qt.Key.Key_Space)
    marks = [r for r in read_log(d.log_path).records if r["event"] in ("mark_press", "mark_release")]
    press, release = marks
    assert press["media_time_us"] == 0 and press["data"] == {"before_first_frame": True}
    assert release["media_time_us"] > 200_000 and release["monotonic_ns"] > press["monotonic_ns"]


def test_repeated_viewing_records_which_edges_were_set_while_playing(qtbot, bundle, tmp_path):
    """Edges placed with [ and ] while the clip plays are recorded as live; those placed while
    paused, or an edge dragged with the mouse while paused, are not (the analysis shifts only
    live edges by the repeated viewing's reaction lag)."""
    w, d = window(qtbot, bundle, tmp_path)
    d.fill_setup("P004")
    key(qtbot, w, Qt.Key.Key_Return)
    key(qtbot, w, Qt.Key.Key_Y)
    key(qtbot, w, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: d.state == "repeated", timeout=20000)  # the practice clip's first viewing ends
    d.pause()
    d.seek(0.05)
    key(qtbot, w, Qt.Key.Key_BracketLeft)
    d.seek(0.25)
    key(qtbot, w, Qt.Key.Key_BracketRight)  # paused: neither edge live
    d.seek(0.3)
    w.player.play()
    qtbot.waitUntil(lambda: w.player.position() > 400, timeout=5000)
    key(qtbot, w, Qt.Key.Key_BracketLeft)
    qtbot.waitUntil(lambda: w.player.position() > 650, timeout=5000)
    key(qtbot, w, Qt.Key.Key_BracketRight)  # playing: both live
    d.pause()
    (_, _), (live_a, live_b) = w.timeline.intervals
    assert 0.35 < live_a < live_b < 1.0
    tl = w.timeline
    tl.press(live_b, grab=0.01)  # drag the second interval's end while paused
    tl.release(min(live_b + 0.1, 0.99))
    key(qtbot, w, Qt.Key.Key_Return)
    final = [r for r in read_log(d.log_path).records if r["event"] == "intervals_final"][-1]["data"]
    assert [[round(a / 1e6, 2), round(b / 1e6, 2)] for a, b in final["intervals_us"]][0] == [0.05, 0.25]
    assert final["intervals_us"][1][1] == round(min(live_b + 0.1, 0.99) * 1e6)
    assert final["edges_live"] == [[False, False], [True, False]]


def test_a_simulated_participant_sets_planned_stretches_while_the_clip_plays(bundle, tmp_path):
    """The input plan's ``live`` stretches are marked while the clip plays ([ and ] sent on the
    frames at their edges), the others entered while paused; the log's edges_live says which."""
    from study_app.desktop.simulated import run_session
    from study_app.protocol.input_plan import PLAN_FORMAT, PLAN_VERSION

    ids = [s.id for s in bundle.stimuli] + ([bundle.practice.id] if bundle.practice else [])
    dur = {sid: bundle.stimulus(sid).duration_s for sid in ids}
    plan = {"format": PLAN_FORMAT, "schema_version": PLAN_VERSION, "participant": "P014", "source": {"test": True},
            "marks": {sid: {"repeated": [[0.4 * dur[sid], 0.6 * dur[sid]], [0.75 * dur[sid], 0.9 * dur[sid]]]}
                      for sid in ids},
            "live": {sid: [True, False] for sid in ids}}
    path = run_session(bundle, tmp_path / "logs", "P014", plan=plan, rate=2.0, timeout_s=120)
    finals = [r for r in read_log(path).records if r["event"] == "intervals_final"]
    assert len(finals) == 4
    for r in finals:
        d = dur[r["clip"]]
        assert r["data"]["edges_live"] == [[True, True], [False, False]]
        (a, b), (c, e) = ((x / 1e6 for x in iv) for iv in r["data"]["intervals_us"])
        # live: the key on the first frame at or after the planned time (frames at 2x speed), paused: exact
        assert 0.4 * d - 0.02 <= a <= 0.4 * d + 0.2 and 0.6 * d - 0.02 <= b <= 0.6 * d + 0.2, (a, b)
        assert c == pytest.approx(0.75 * d, abs=1e-3) and e == pytest.approx(0.9 * d, abs=1e-3)


def test_a_frame_of_the_clip_before_does_not_time_a_mark_in_the_next(qtbot, bundle, tmp_path):
    """After a change of clip, a frame still queued from the clip before (here the frame at
    0.667 s that a repeated viewing's seek showed) is dropped until the new clip has loaded: a
    press at the new clip's start waits for the new clip's first frame instead of taking the old
    clip's media time (seen in CI: a release at 0.2 s after its press at 0.667 s)."""
    from PyQt6.QtCore import QSize
    from PyQt6.QtMultimedia import QVideoFrame, QVideoFrameFormat

    w, _ = window(qtbot, bundle, tmp_path)
    first, second = bundle.stimuli[0], bundle.stimuli[1]
    w.play(first)
    qtbot.waitUntil(lambda: w.frame_us is not None, timeout=10000)
    w.play(second)  # a new clip: its frames come once it has loaded
    stale = QVideoFrame(QVideoFrameFormat(QSize(16, 16), QVideoFrameFormat.PixelFormat.Format_RGBA8888))
    stale.setStartTime(666_667)
    assert stale.isValid()
    w._frame(stale)
    assert w.frame_us is None or w.frame_us < 300_000  # not the old clip's 0.667 s
    qtbot.waitUntil(lambda: w.frame_us is not None, timeout=10000)
    w.player.stop()
