"""The participant app's window: the experimenter's setup screen, then the session's steps
(:mod:`study_app.desktop.steps`: consent, instructions, practice, clips in two viewing phases, breaks,
end) in the order the session plan gives (:mod:`study_app.protocol.session`). Keyboard and mouse; every
event goes to the session log as it happens, and is also emitted as :attr:`StudyWindow.recorded`.

Widgets (a ``QStackedWidget``): the setup screen (participant code, session, group), a text
screen, and the clip screen (video painted from the sink's frames, progress, timeline, hint).
Programs drive the window through :mod:`study_app.desktop.driver`, not through its attributes.
"""

from __future__ import annotations

import logging
from pathlib import Path

from PyQt6.QtCore import QRect, Qt, QUrl, pyqtSignal
from PyQt6.QtGui import QColor, QImage, QKeyEvent, QPainter
from PyQt6.QtMultimedia import QAudioOutput, QMediaDevices, QMediaPlayer, QVideoSink
from PyQt6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QPushButton,
    QSlider,
    QSpinBox,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from conventions.errors import FacestudyError
from stimuli.bundle.manifest import Manifest
from study_app.desktop.steps import SessionRunner, StepScreen, merge
from study_app.protocol.log import SessionLog, check_participant, read_log
from study_app.protocol.session import INTERRUPTED_RULE, clip_order, default_group, session_steps

log = logging.getLogger(__name__)

TITLE = "Study session"  # the same for every screen and clip: nothing about conditions
STALE_SLACK_US = 200_000  # a new clip's frame may lead its playback position by this much (us)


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
        self.participant.setFocus()  # typing goes to the code first

    def _suggest_group(self, text: str) -> None:
        try:
            check_participant(text)
        except ValueError:
            return
        self.group.setCurrentIndex(default_group(text, self.group.count()) - 1)


class Timeline(QWidget):
    """The repeated viewing's intervals (seconds) and playhead, drawn as bars, edited with the
    mouse: drag on empty space adds an interval, drag near an end moves that end, a right click
    on an interval deletes it. (The repeated viewing's keys do the same without a mouse.)"""

    GRAB_PX = 6

    def __init__(self):
        super().__init__()
        self.setMinimumHeight(40)
        self.duration, self.playhead, self.intervals, self.pending = 1.0, 0.0, [], None
        self._drag: tuple[int, int] | None = None  # (interval index, 0 = start / 1 = end)
        self.live: set[float] = set()  # edge times (s) set while the clip played
        self.is_playing = lambda: False  # set by the step: whether the clip plays now

    def set_edge(self, t: float) -> None:
        """Note that an edge was set at ``t`` now: live if the clip is playing, else not."""
        (self.live.add if self.is_playing() else self.live.discard)(t)

    def edges_live(self, intervals) -> list[list[bool]]:
        """Per interval (start, end): whether each edge was set while the clip played."""
        return [[a in self.live, b in self.live] for a, b in intervals]

    # seconds-level editing (the mouse handlers convert pixels)
    def press(self, t: float, grab: float = 0.0) -> None:
        for k, (a, b) in enumerate(self.intervals):
            for end, x in ((0, a), (1, b)):
                if abs(t - x) <= grab:
                    self._drag = (k, end)
                    return
        self.intervals.append((t, t))
        self.set_edge(t)  # the new interval's first edge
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
        if self._drag is not None:
            k, end = self._drag
            self.set_edge(self.intervals[k][end])  # where the dragged edge ends up
        self._drag = None
        cleaned = merge([tuple(sorted(iv)) for iv in self.intervals if abs(iv[1] - iv[0]) > 1e-3])
        self.intervals[:] = cleaned
        self.update()

    def reset(self, duration: float, intervals: list) -> None:
        """A new clip: its duration (s) and the (shared) list of intervals to show and edit."""
        self.duration, self.intervals, self.pending, self.playhead = duration, intervals, None, 0.0
        self.live = set()

    def set_playhead(self, t: float) -> None:
        self.playhead = t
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
    """Video, progress text, (in the repeated viewing) the timeline, and (in a judged test's trial)
    the question with its answer buttons or slider; no button takes the keyboard focus, so Enter
    or Space never press one."""

    def __init__(self):
        super().__init__()
        self.video = VideoView()
        self.progress = QLabel(alignment=Qt.AlignmentFlag.AlignCenter)
        self.hint = QLabel(alignment=Qt.AlignmentFlag.AlignCenter)
        self.timeline = Timeline()
        self.question = QLabel(alignment=Qt.AlignmentFlag.AlignCenter, wordWrap=True)
        self.question.setStyleSheet("font-size: 18px;")
        self.answers = QWidget()
        self.buttons = QHBoxLayout(self.answers)
        self.slider = QSlider(Qt.Orientation.Horizontal, minimum=0, maximum=100, value=50)
        self.slider.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.anchors = QWidget()  # the slider's labels, lowest on the left (the test's labels)
        QHBoxLayout(self.anchors)
        self.submit = QPushButton("S: Submit")
        self.submit.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        lay = QVBoxLayout(self)
        lay.addWidget(self.progress)
        lay.addWidget(self.video, 1)
        lay.addWidget(self.timeline)
        lay.addWidget(self.question)
        lay.addWidget(self.answers)
        lay.addWidget(self.slider)
        lay.addWidget(self.anchors)
        self.mushra = QWidget()  # MUSHRA: a row per sample (play button, slider, score)
        QGridLayout(self.mushra)
        lay.addWidget(self.mushra)
        lay.addWidget(self.submit)
        lay.addWidget(self.hint)
        for w in (self.question, self.answers, self.slider, self.anchors, self.mushra, self.submit):
            w.setVisible(False)


class StudyWindow(QMainWindow):
    """One participant session on a verified bundle, logging to ``log_dir``."""

    recorded = pyqtSignal(dict)  # every session-log record, as it is written

    def __init__(self, manifest: Manifest, log_dir, *, fullscreen: bool = False, simulated: dict | None = None,
                 require_audio: bool = True):
        """``require_audio``: refuse to run without an audio output device (a speech study played
        silently is not the study); only simulations and tests turn it off, and session_start says so."""
        devices = QMediaDevices.audioOutputs()
        if require_audio and not devices:
            raise AudioOutputError("no audio output device: a speech study cannot be run silently; connect "
                                   "headphones or speakers (simulations and tests: --without-audio, which each "
                                   "session's log records)")
        super().__init__()
        self.simulated = simulated  # set only by study_app.desktop.simulated: recorded in session_start
        self.require_audio = require_audio
        self.setWindowTitle(TITLE)
        self.manifest, self.log_dir = manifest, Path(log_dir)
        self.stack = QStackedWidget()
        self.setCentralWidget(self.stack)
        self.setup = SetupScreen(len(manifest.groups))
        self.setup.group.currentIndexChanged.connect(
            lambda i: self.setup.versions.setText(", ".join(manifest.groups.get(i + 1, ()))))
        self.setup.versions.setText(", ".join(manifest.groups.get(1, ())))
        self.text = TextScreen()
        self.clip = ClipScreen()
        self.timeline = self.clip.timeline
        for w in (self.setup, self.text, self.clip):
            self.stack.addWidget(w)
        self.player = QMediaPlayer(self)
        self.audio = QAudioOutput(self)
        self.audio_device = devices[0].description() if devices else None
        if devices:
            self.player.setAudioOutput(self.audio)
        else:  # without a device Qt's PulseAudio output can block the GUI thread (seen on pause + stop)
            log.warning("no audio output device: clips play without sound (allowed for simulations and tests)")
        self.player.setVideoSink(self.clip.video.videoSink())
        self.clip.video.videoSink().videoFrameChanged.connect(self._frame)
        self.player.mediaStatusChanged.connect(self._status)
        self.frame_us: int | None = None  # startTime of the last frame delivered
        # after a change of clip, frames still queued from the clip before are dropped: a frame
        # timed beyond the new clip's playback position (plus STALE_SLACK_US) until the first that
        # is not (one arriving first would give a mark at the new clip's start the previous
        # clip's media time)
        self._switched = False
        self.slider_touched = False  # a judged trial's slider was moved by the participant
        self.mushra_sliders: list = []
        self.mushra_touched: set = set()  # MUSHRA: the samples (1-based) whose slider was moved
        self.log: SessionLog | None = None
        self.runner: SessionRunner | None = None
        self.stack.setCurrentWidget(self.setup)
        if fullscreen:
            self.showFullScreen()

    @property
    def step(self) -> StepScreen | None:
        """The step on screen (None on the setup screen)."""
        return self.runner.current if self.runner is not None else None

    @property
    def state(self) -> str:
        """``"setup"`` or the kind of the step on screen (``consent``, ``first``, ...)."""
        return self.runner.kind if self.runner is not None else "setup"

    # --- the session ---

    def start_session(self, participant: str, session: int, group: int) -> None:
        """Start (or resume) a participant's session: plan it, open its log, show its first step."""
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
        phases = tuple(m.session.phases)
        steps, plan = session_steps(order, phases, m.session.break_every,
                                    practice=m.practice.id if m.practice else None, earlier=earlier_logs,
                                    tests=m.tests, participant=participant, stimulus_set=m.stimulus_set)
        self.log = SessionLog.create(self.log_dir, participant, session, m.stimulus_set)
        newly_interrupted = plan.not_yet_recorded_interrupted(earlier_logs)
        self.runner = SessionRunner(self, m, self.log, steps, order, interrupted=newly_interrupted)
        extra = {"simulated_input": self.simulated} if self.simulated is not None else {}
        resumes = [Path(p).relative_to(self.log_dir).as_posix() for p in plan.resumes]
        self.runner.write("session_start", group=group, order=order, order_seed=seed, phases=list(phases),
                          resumes=resumes, completed=list(plan.completed), break_every=m.session.break_every,
                          practice=m.practice.id if m.practice else None, **self.environment(), **extra)
        for clip in newly_interrupted:
            self.runner.write("clip_interrupted", clip=clip, clip_sha256=m.stimulus(clip).sha256, phase="first",
                              rule=INTERRUPTED_RULE)
        self.runner.start()

    def environment(self) -> dict:
        """What session_start records about the machine: audio output, screen, Qt and FFmpeg."""
        from PyQt6.QtCore import PYQT_VERSION_STR, QT_VERSION_STR
        from PyQt6.QtWidgets import QApplication

        screen = self.screen() or QApplication.primaryScreen()
        size = screen.size() if screen is not None else None
        return {"audio": {"required": self.require_audio, "device": self.audio_device},
                "screen": {"width": size.width() if size else None, "height": size.height() if size else None,
                           "refresh_hz": round(screen.refreshRate(), 3) if screen is not None else None},
                "versions": {"qt": QT_VERSION_STR, "pyqt": PYQT_VERSION_STR, "ffmpeg": ffmpeg_libraries()}}

    # --- what the steps show ---

    def show_text(self, text: str) -> None:
        self.text.label.setText(text)
        self.stack.setCurrentWidget(self.text)

    def show_clip(self, stimulus, progress: str, hint: str, *, timeline: bool) -> None:
        self.clip.progress.setText(progress)
        self.clip.hint.setText(hint)
        self.clip.timeline.setVisible(timeline)
        self.show_answers("", [], slider=False, on_answer=None)
        self.clip.mushra.setVisible(False)
        self.stack.setCurrentWidget(self.clip)

    def show_answers(self, question: str, keys, *, slider: bool, on_answer, anchors=()) -> None:
        """A judged trial's question and answers (``keys``: (label, key name, value)); the
        buttons (or the slider's Submit) call ``on_answer(value)``; no keys: nothing to answer yet.
        ``anchors``: the slider's labels, spread from 0 to 100."""
        c = self.clip
        row = c.anchors.layout()
        while row.count():
            row.takeAt(0).widget().deleteLater()
        for k, text in enumerate(anchors):
            align = Qt.AlignmentFlag.AlignLeft if k == 0 else Qt.AlignmentFlag.AlignRight \
                if k == len(anchors) - 1 else Qt.AlignmentFlag.AlignCenter
            row.addWidget(QLabel(text, alignment=align), 1)
        c.anchors.setVisible(slider and bool(anchors))
        while c.buttons.count():
            c.buttons.takeAt(0).widget().deleteLater()
        for label, _key, value in keys:
            b = QPushButton(label)
            b.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            b.clicked.connect(lambda _=False, v=value: on_answer(v))
            c.buttons.addWidget(b)
        c.question.setText(question)
        c.question.setVisible(bool(question))
        c.answers.setVisible(bool(keys))
        self.slider_touched = False
        c.slider.setValue(50)
        c.slider.setVisible(slider)
        c.submit.setVisible(slider)
        c.submit.setEnabled(False)
        for signal in (c.submit.clicked, c.slider.actionTriggered):
            try:
                signal.disconnect()
            except TypeError:  # nothing connected
                pass
        if slider:
            c.submit.clicked.connect(lambda: on_answer(c.slider.value()))
            c.slider.actionTriggered.connect(lambda _action: self._touched())  # a drag, a click or a wheel

    def show_mushra(self, question: str, n: int, *, on_play, on_submit, anchors=()) -> None:
        """MUSHRA's screen: the reference's button, then per sample a play button, a slider 0-100
        and its score; ``on_play(k)`` (k = 0 for the reference, 1..n the samples), ``on_submit()``."""
        c = self.clip
        grid = c.mushra.layout()
        while grid.count():
            grid.takeAt(0).widget().deleteLater()
        self.mushra_sliders, self.mushra_touched = [], set()
        ref = QPushButton("R: the reference")
        ref.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        ref.clicked.connect(lambda: on_play(0))
        grid.addWidget(ref, 0, 0)
        grid.addWidget(QLabel("   ".join(anchors)), 0, 1)
        for k in range(1, n + 1):
            b = QPushButton(f"{k}: sample {k}")
            b.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            b.clicked.connect(lambda _=False, k=k: on_play(k))
            slider = QSlider(Qt.Orientation.Horizontal, minimum=0, maximum=100, value=50)
            slider.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            value = QLabel("-")
            slider.actionTriggered.connect(lambda _a, k=k, v=value, sl=slider: self._mushra_moved(k, v, sl))
            slider.valueChanged.connect(lambda x, v=value, k=k: v.setText(str(x) if k in self.mushra_touched else "-"))
            grid.addWidget(b, k, 0)
            grid.addWidget(slider, k, 1)
            grid.addWidget(value, k, 2)
            self.mushra_sliders.append(slider)
        c.question.setText(question)
        c.question.setVisible(True)
        c.mushra.setVisible(True)
        c.submit.setVisible(True)
        c.submit.setEnabled(True)
        try:
            c.submit.clicked.disconnect()
        except TypeError:
            pass
        c.submit.clicked.connect(on_submit)

    def _mushra_moved(self, k: int, label, slider) -> None:
        self.mushra_touched.add(k)
        label.setText(str(slider.sliderPosition()))

    def nudge_mushra(self, k: int, step: int) -> None:
        """Move sample ``k``'s slider (1-based) by ``step`` (the keyboard's Up/Down, PageUp/PageDown)."""
        slider = self.mushra_sliders[k - 1]
        self.mushra_touched.add(k)
        slider.setValue(slider.value() + step)
        self.clip.mushra.layout().itemAtPosition(k, 2).widget().setText(str(slider.value()))

    def mushra_scores(self) -> list[int]:
        return [s.value() for s in self.mushra_sliders]

    def nudge_slider(self, step: int) -> None:
        self.clip.slider.setValue(self.clip.slider.value() + step)
        self._touched()

    def _touched(self) -> None:
        """The slider was moved: it may be submitted (its starting place is no answer)."""
        self.slider_touched = True
        self.clip.submit.setEnabled(True)

    def play(self, stimulus) -> None:
        self.frame_us = None
        url = QUrl.fromLocalFile(str(self.manifest.path(stimulus)))
        self._switched = url != self.player.source()  # the same clip again: nothing is reloaded
        self.player.setSource(url)
        self.player.setPosition(0)
        self.player.play()

    def step_changed(self, step: StepScreen) -> None:
        """Hook: a new step is about to start (the driver listens)."""

    # --- events, routed to the step on screen ---

    def closeEvent(self, e) -> None:
        self.player.stop()
        if self.log is not None and self.state != "end":
            self.runner.write("session_end", reason="window closed")
        super().closeEvent(e)

    def _frame(self, frame) -> None:
        if self._switched and frame.isValid():
            if frame.startTime() > self.player.position() * 1000 + STALE_SLACK_US:
                return  # a frame of the clip before, delivered after the change
            self._switched = False
        if frame.isValid():
            self.frame_us = int(frame.startTime())
        if self.step is not None and self.frame_us is not None:
            self.step.frame(self.frame_us)

    def _status(self, status) -> None:
        if status == QMediaPlayer.MediaStatus.EndOfMedia and self.step is not None:
            self.step.media_end()

    def keyPressEvent(self, e: QKeyEvent) -> None:
        if e.isAutoRepeat():
            return
        if self.step is None:
            if e.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
                self._start_from_setup()
            return
        self.step.key_press(e.key())

    def keyReleaseEvent(self, e: QKeyEvent) -> None:
        if not e.isAutoRepeat() and self.step is not None:
            self.step.key_release(e.key())

    def mousePressEvent(self, e) -> None:
        if self.step is not None:
            self.step.mouse_press(e.button())

    def mouseReleaseEvent(self, e) -> None:
        if self.step is not None:
            self.step.mouse_release(e.button())

    def _start_from_setup(self) -> None:
        try:
            self.start_session(self.setup.participant.text().strip(), self.setup.session.value(),
                               self.setup.group.currentIndex() + 1)
        except FacestudyError as exc:
            self.setup.message.setText(str(exc))


class AudioOutputError(FacestudyError, OSError):
    """No audio output device where the session needs one."""


def ffmpeg_libraries() -> list[str]:
    """The FFmpeg libraries Qt Multimedia loaded (``libavcodec.so.61``, ...), read from the process's
    memory map; empty where that cannot be read (not Linux, or none loaded yet)."""
    import re

    try:
        with open("/proc/self/maps") as f:
            return sorted({m.group(1) for line in f if (m := re.search(r"/(lib(?:avcodec|avformat|avutil)[^/\s]*)$",
                                                                       line.strip()))})
    except OSError:
        return []


__all__ = ["StudyWindow", "Timeline", "merge", "TITLE", "AudioOutputError"]
