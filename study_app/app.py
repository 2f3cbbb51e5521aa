"""The participant app's window: experimenter setup, consent, instructions, practice, clips in two
viewing phases, breaks, end. Keyboard-only; every event goes to the session log as it happens.

Screens (a ``QStackedWidget``): setup (participant code, session, group) -> consent (Y / N) ->
instructions (Enter) -> practice clip -> clips -> end, with a break screen every ``break_every``
clips. A clip's first viewing plays once without pause or seek: holding the mark key (Space by
default) marks "unnatural" from press to release (auto-repeat ignored; a key still held when the
clip ends closes at the clip's end). The repeated viewing lets the participant play/pause (Space),
seek (Left/Right: 1 s, Home/End), set an interval's start and end at the current time ([ and ]),
delete the interval under the playhead (Delete) and confirm (Enter); the first viewing's marks are
never changed by it.

Media time of an event: ``QVideoFrame.startTime()`` (microseconds) of the last frame the video
sink delivered before the event, not ``QMediaPlayer.position()``.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from PyQt6.QtCore import QRect, Qt, QTimer, QUrl
from PyQt6.QtGui import QColor, QImage, QKeyEvent, QPainter
from PyQt6.QtMultimedia import QAudioOutput, QMediaDevices, QMediaPlayer, QVideoSink
from PyQt6.QtWidgets import (QComboBox, QLabel, QLineEdit, QMainWindow, QSpinBox, QStackedWidget, QVBoxLayout,
                             QWidget, QFormLayout)

from stimuli.bundle import Manifest

from .log import SessionLog, check_participant, read_log
from .session import Step, clip_order, default_group, plan_session

log = logging.getLogger(__name__)

TITLE = "Study session"  # the same for every screen and clip: nothing about conditions


class TextScreen(QWidget):
    def __init__(self):
        super().__init__()
        self.label = QLabel(wordWrap=True, alignment=Qt.AlignmentFlag.AlignCenter)
        self.label.setStyleSheet("font-size: 20px; padding: 40px;")
        lay = QVBoxLayout(self)
        lay.addWidget(self.label)


class SetupScreen(QWidget):
    """The experimenter's screen: participant code, session number, group."""

    def __init__(self, n_groups: int):
        super().__init__()
        self.participant = QLineEdit(placeholderText="e.g. P017")
        self.session = QSpinBox(minimum=1, maximum=99)
        self.group = QComboBox()
        self.group.addItems([str(g) for g in range(1, n_groups + 1)])
        self.message = QLabel()
        self.versions = QLabel(wordWrap=True)
        self.participant.textChanged.connect(self._suggest_group)
        form = QFormLayout(self)
        form.addRow("Participant code", self.participant)
        form.addRow("Session", self.session)
        form.addRow("Group", self.group)
        form.addRow("Stimuli of the group", self.versions)
        form.addRow(QLabel("Press Enter to start."))
        form.addRow(self.message)

    def _suggest_group(self, text: str) -> None:
        try:
            check_participant(text)
        except ValueError:
            return
        self.group.setCurrentIndex(default_group(text, self.group.count()) - 1)


class Timeline(QWidget):
    """The repeated viewing's intervals (seconds) and playhead, drawn as bars, edited with the
    mouse: drag on empty space adds an interval, drag near an end moves that end, a right click
    on an interval deletes it. (The keys of the module docstring do the same without a mouse.)"""

    GRAB_PX = 6

    def __init__(self):
        super().__init__()
        self.setMinimumHeight(40)
        self.duration, self.playhead, self.intervals, self.pending = 1.0, 0.0, [], None
        self._drag: tuple[int, int] | None = None  # (interval index, 0 = start / 1 = end)

    # seconds-level editing (the mouse handlers convert pixels)
    def press(self, t: float, grab: float = 0.0) -> None:
        for k, (a, b) in enumerate(self.intervals):
            for end, x in ((0, a), (1, b)):
                if abs(t - x) <= grab:
                    self._drag = (k, end)
                    return
        self.intervals.append((t, t))
        self._drag = (len(self.intervals) - 1, 1)

    def move(self, t: float) -> None:
        if self._drag is None:
            return
        k, end = self._drag
        a, b = self.intervals[k]
        t = min(max(t, 0.0), self.duration)
        self.intervals[k] = (t, b) if end == 0 else (a, t)
        self.update()

    def release(self, t: float) -> None:
        self.move(t)
        self._drag = None
        cleaned = merge([tuple(sorted(iv)) for iv in self.intervals if abs(iv[1] - iv[0]) > 1e-3])
        self.intervals[:] = cleaned
        self.update()

    def delete_at(self, t: float) -> None:
        self.intervals[:] = [(a, b) for a, b in self.intervals if not a <= t <= b]
        self.update()

    def _t(self, e) -> float:
        return e.position().x() / max(1, self.width()) * self.duration

    def mousePressEvent(self, e) -> None:
        if e.button() == Qt.MouseButton.RightButton:
            self.delete_at(self._t(e))
        elif e.button() == Qt.MouseButton.LeftButton:
            self.press(self._t(e), self.GRAB_PX / max(1, self.width()) * self.duration)

    def mouseMoveEvent(self, e) -> None:
        self.move(self._t(e))

    def mouseReleaseEvent(self, e) -> None:
        if e.button() == Qt.MouseButton.LeftButton:
            self.release(self._t(e))

    def paintEvent(self, _event) -> None:
        p = QPainter(self)
        w, h = self.width(), self.height()
        p.fillRect(0, 0, w, h, QColor(60, 60, 60))
        for a, b in self.intervals:
            a, b = sorted((a, b))
            p.fillRect(int(a / self.duration * w), 4, max(1, int((b - a) / self.duration * w)), h - 8,
                       QColor(230, 160, 40))
        if self.pending is not None:
            p.fillRect(int(self.pending / self.duration * w), 0, 2, h, QColor(230, 160, 40))
        p.fillRect(int(self.playhead / self.duration * w), 0, 2, h, QColor(255, 255, 255))
        p.end()


class VideoView(QWidget):
    """Shows the frames a ``QVideoSink`` receives, scaled to fit on black. Painting the sink's
    own frames (rather than using ``QVideoWidget``) means the picture on screen is exactly the
    frame whose ``startTime()`` a mark records, and the screen can be captured for the docs."""

    def __init__(self):
        super().__init__()
        self.sink = QVideoSink(self)
        self.sink.videoFrameChanged.connect(self._frame)
        self.image = QImage()

    def videoSink(self) -> QVideoSink:
        return self.sink

    def _frame(self, frame) -> None:
        if frame.isValid():
            self.image = frame.toImage()
            self.update()

    def paintEvent(self, _event) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), QColor(0, 0, 0))
        if not self.image.isNull():
            scaled = self.image.size().scaled(self.size(), Qt.AspectRatioMode.KeepAspectRatio)
            x, y = (self.width() - scaled.width()) // 2, (self.height() - scaled.height()) // 2
            p.drawImage(QRect(x, y, scaled.width(), scaled.height()), self.image)
        p.end()


class ClipScreen(QWidget):
    """Video, progress text and (in the repeated viewing) the timeline."""

    def __init__(self):
        super().__init__()
        self.video = VideoView()
        self.progress = QLabel(alignment=Qt.AlignmentFlag.AlignCenter)
        self.hint = QLabel(alignment=Qt.AlignmentFlag.AlignCenter)
        self.timeline = Timeline()
        lay = QVBoxLayout(self)
        lay.addWidget(self.progress)
        lay.addWidget(self.video, 1)
        lay.addWidget(self.timeline)
        lay.addWidget(self.hint)


class StudyWindow(QMainWindow):
    """One participant session on a verified bundle, logging to ``log_dir``."""

    def __init__(self, manifest: Manifest, log_dir, *, fullscreen: bool = False, simulated: dict | None = None):
        super().__init__()
        self.simulated = simulated  # set only by study_app.simulate: recorded in session_start
        self.setWindowTitle(TITLE)
        self.manifest, self.log_dir = manifest, Path(log_dir)
        self.session_cfg = {"phases": ["first", "repeated"], "break_every": 0, "mark_key": "Space",
                            **manifest.session}
        self.mark_key = getattr(Qt.Key, f"Key_{self.session_cfg['mark_key']}")
        self.stack = QStackedWidget()
        self.setCentralWidget(self.stack)
        self.setup = SetupScreen(len(manifest.groups))
        self.setup.group.currentIndexChanged.connect(
            lambda i: self.setup.versions.setText(", ".join(manifest.groups.get(i + 1, ()))))
        self.setup.versions.setText(", ".join(manifest.groups.get(1, ())))
        self.text = TextScreen()
        self.clip = ClipScreen()
        for w in (self.setup, self.text, self.clip):
            self.stack.addWidget(w)
        self.player = QMediaPlayer(self)
        self.audio = QAudioOutput(self)
        if QMediaDevices.audioOutputs():
            self.player.setAudioOutput(self.audio)
        else:  # without a device Qt's PulseAudio output can block the GUI thread (seen on pause + stop)
            log.warning("no audio output device: clips play without sound")
        self.player.setVideoSink(self.clip.video.videoSink())
        self.clip.video.videoSink().videoFrameChanged.connect(self._frame)
        self.player.mediaStatusChanged.connect(self._status)
        self.frame_us: int | None = None  # startTime of the last frame delivered
        self.log: SessionLog | None = None
        self.state = "setup"
        self.steps: list[Step] = []
        self.step_index = 0
        self.held = False
        self.review: list[tuple[float, float]] = []
        self.clips_done, self.break_before = 0, -1
        self.stack.setCurrentWidget(self.setup)
        if fullscreen:
            self.showFullScreen()

    # --- events ---

    def closeEvent(self, e) -> None:
        self.player.stop()
        if self.log is not None and self.state not in ("end",):
            self.log.write("session_end", reason="window closed")
        super().closeEvent(e)

    def _frame(self, frame) -> None:
        if frame.isValid():
            self.frame_us = int(frame.startTime())
        if self.state == "repeated":
            self.clip.timeline.playhead = self.player.position() / 1000
            self.clip.timeline.update()

    def keyPressEvent(self, e: QKeyEvent) -> None:
        if e.isAutoRepeat():
            return
        handler = getattr(self, f"_key_{self.state}", None)
        if handler is not None:
            handler(e, pressed=True)

    def keyReleaseEvent(self, e: QKeyEvent) -> None:
        if e.isAutoRepeat():
            return
        if self.state == "first" and e.key() == self.mark_key and self.held:
            self._mark("mark_release")

    def mousePressEvent(self, e) -> None:  # a held mouse button marks like the key
        if self.state == "first" and e.button() == Qt.MouseButton.LeftButton and not self.held:
            self._mark("mark_press", input="mouse")

    def mouseReleaseEvent(self, e) -> None:
        if self.state == "first" and e.button() == Qt.MouseButton.LeftButton and self.held:
            self._mark("mark_release", input="mouse")

    # --- screens ---

    def _key_setup(self, e, pressed) -> None:
        if e.key() not in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            return
        try:
            self.start_session(self.setup.participant.text().strip(), self.setup.session.value(),
                               self.setup.group.currentIndex() + 1)
        except ValueError as exc:
            self.setup.message.setText(str(exc))

    def start_session(self, participant: str, session: int, group: int) -> None:
        check_participant(participant)
        m = self.manifest
        earlier = sorted((self.log_dir / participant).glob(f"{participant}-s{session:02d}-*.jsonl"))
        earlier_logs = [read_log(p) for p in earlier]
        starts = [lg.records[0] for lg in earlier_logs if lg.records and lg.records[0]["event"] == "session_start"]
        if starts and starts[0]["data"].get("group") != group:  # a resumed session keeps its group
            log.warning("participant %s session %d was started in group %s; resuming in that group", participant,
                        session, starts[0]["data"].get("group"))
            group = int(starts[0]["data"]["group"])
        order, seed = clip_order(list(m.groups[group]), m.stimulus_set, participant)
        plan = plan_session(order, tuple(self.session_cfg["phases"]), earlier_logs)
        self.participant, self.group, self.order = participant, group, order
        self.log = SessionLog.create(self.log_dir, participant, session, m.stimulus_set)
        extra = {"simulated_input": self.simulated} if self.simulated is not None else {}
        self.log.write("session_start", group=group, order=order, order_seed=seed, phases=self.session_cfg["phases"],
                       resumes=list(plan.resumes), completed=list(plan.completed), **extra)
        for clip in plan.interrupted:
            if not any(r["event"] == "clip_interrupted" and r["clip"] == clip for lg in earlier_logs for r in lg.records):
                self.log.write("clip_interrupted", clip=clip, clip_sha256=m.stimulus(clip).sha256, phase="first",
                               rule="first viewing cut short: excluded from first-viewing scores; never shown "
                                    "again as a first viewing; its repeated viewing follows")
        self.steps = list(plan.steps)
        if earlier_logs:  # consent and instructions were given in the first start of this session
            self._show_text("The session continues where it stopped. Press Enter.", "continue")
        else:
            self._show_text(f"{m.consent.strip()}\n\nPress Y to agree or N to decline.", "consent")

    def _show_text(self, text: str, state: str) -> None:
        self.state = state
        self.text.label.setText(text)
        self.stack.setCurrentWidget(self.text)

    def _key_consent(self, e, pressed) -> None:
        if e.key() == Qt.Key.Key_Y:
            self.log.write("consent", accepted=True)
            self._show_text(f"{self.manifest.instructions.strip()}\n\nPress Enter to begin the practice.",
                            "instructions")
        elif e.key() == Qt.Key.Key_N:
            self.log.write("consent", accepted=False)
            self.log.write("session_end", reason="consent declined")
            self._show_text("Thank you. The session has ended.", "end")

    def _key_instructions(self, e, pressed) -> None:
        if e.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            self.log.write("instructions")
            if self.manifest.practice is not None:
                self.steps = [Step(self.manifest.practice.id, p) for p in self.session_cfg["phases"]] + self.steps
            self._next()

    def _key_continue(self, e, pressed) -> None:
        if e.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            self._next()

    def _key_break(self, e, pressed) -> None:
        if e.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            self.log.write("break_end")
            self._play_step()

    def _next(self) -> None:
        if self.step_index >= len(self.steps):
            self.log.write("session_end", reason="completed")
            self._show_text("The session is complete. Thank you!", "end")
            return
        step = self.steps[self.step_index]
        practice_id = getattr(self.manifest.practice, "id", None)
        new_clip = self.step_index == 0 or self.steps[self.step_index - 1].clip != step.clip
        every = int(self.session_cfg.get("break_every") or 0)
        if new_clip and step.clip != practice_id and self.clips_done and every and \
                self.clips_done % every == 0 and self.break_before != self.step_index:
            self.break_before = self.step_index
            self.log.write("break_start")
            self._show_text("Take a short break. Press Enter when you are ready to go on.", "break")
            return
        self._play_step()

    def _step_done(self) -> None:
        step = self.steps[self.step_index]
        self.step_index += 1
        last_phase = self.step_index >= len(self.steps) or self.steps[self.step_index].clip != step.clip
        if last_phase and step.clip != getattr(self.manifest.practice, "id", None):
            self.clips_done += 1

    def _play_step(self) -> None:
        step = self.steps[self.step_index]
        s = self.manifest.stimulus(step.clip)
        self.current, self.phase = s, step.phase
        practice = self.manifest.practice is not None and s.id == self.manifest.practice.id
        clips = [c for c in self.order]
        k = clips.index(s.id) + 1 if s.id in clips else 0
        self.clip.progress.setText("Practice" if practice else f"Clip {k} of {len(clips)}")
        self.frame_us = None
        self.held = False
        self.state = step.phase
        self.clip.timeline.setVisible(step.phase == "repeated")
        if step.phase == "first":
            self.clip.hint.setText(f"Hold {self.session_cfg['mark_key']} while the face looks unnatural.")
        else:
            self.review = []
            self.clip.timeline.duration, self.clip.timeline.intervals = s.duration_s, self.review
            self.clip.timeline.pending = None
            self.clip.hint.setText("Space: play/pause  Left/Right: seek  [ ]: start/end of an unnatural stretch  "
                                   "Delete: remove  Enter: confirm")
        self.stack.setCurrentWidget(self.clip)
        self.log.write("clip_start", clip=s.id, clip_sha256=s.sha256, phase=step.phase, media_time_us=0)
        self.player.setSource(QUrl.fromLocalFile(str(self.manifest.path(s))))
        self.player.setPosition(0)
        self.player.play()

    def _mark(self, event: str, media_us: int | None = None, **data) -> None:
        s = self.current
        self.log.write(event, clip=s.id, clip_sha256=s.sha256, phase="first",
                       media_time_us=self.frame_us if media_us is None else media_us,
                       monotonic_ns=time.monotonic_ns(), **data)
        self.held = event == "mark_press"

    def _key_first(self, e, pressed) -> None:
        if e.key() == self.mark_key and not self.held:
            self._mark("mark_press")

    def _status(self, status) -> None:
        if status != QMediaPlayer.MediaStatus.EndOfMedia or self.state not in ("first", "repeated"):
            return
        s = self.current
        if self.state == "first":
            if self.held:
                self._mark("mark_release", media_us=int(round(s.duration_s * 1e6)), closed_at_clip_end=True)
            self.log.write("clip_end", clip=s.id, clip_sha256=s.sha256, phase="first",
                           media_time_us=int(round(s.duration_s * 1e6)))
            self._step_done()
            QTimer.singleShot(0, self._next)
        # in the repeated viewing the clip stops at its end; the participant confirms when ready

    def _key_repeated(self, e, pressed) -> None:
        key, t = e.key(), self.player.position() / 1000
        tl = self.clip.timeline
        if key == Qt.Key.Key_Space:
            playing = self.player.playbackState() == QMediaPlayer.PlaybackState.PlayingState
            self.player.pause() if playing else self.player.play()
        elif key in (Qt.Key.Key_Left, Qt.Key.Key_Right):
            step = -1000 if key == Qt.Key.Key_Left else 1000
            self.player.setPosition(max(0, min(int(self.current.duration_s * 1000), self.player.position() + step)))
        elif key == Qt.Key.Key_Home:
            self.player.setPosition(0)
        elif key == Qt.Key.Key_BracketLeft:
            tl.pending = t
        elif key == Qt.Key.Key_BracketRight and tl.pending is not None:
            a, b = sorted((tl.pending, t))
            if b > a:
                self.review[:] = merge(self.review + [(a, b)])
            tl.pending = None
        elif key == Qt.Key.Key_Delete:
            tl.delete_at(t)
        elif key in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            self.player.pause()  # the next clip's setSource replaces it
            s = self.current
            self.log.write("intervals_final", clip=s.id, clip_sha256=s.sha256, phase="repeated",
                           intervals_us=[[int(round(a * 1e6)), int(round(b * 1e6))] for a, b in merge(self.review)])
            self._step_done()
            self._next()
        tl.update()


def merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Union of intervals as sorted, non-overlapping (start, end) pairs."""
    out: list[list[float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]
