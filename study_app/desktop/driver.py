"""A small public driver of the participant app, for programs that act as a participant or
measure one: the simulated participant (:mod:`study_app.desktop.simulated`), the mark-timing harness
(:mod:`study_app.desktop.timing`) and the tests. It sends the window the same Qt key and mouse events a
participant's hands would, and reports what the participant would see; nothing else in the project
reaches into the window's attributes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from PyQt6.QtCore import QEvent, QPointF, Qt
from PyQt6.QtGui import QImage, QKeyEvent, QMouseEvent
from PyQt6.QtMultimedia import QMediaPlayer
from PyQt6.QtWidgets import QApplication


class Driver:
    """Drives one :class:`~study_app.desktop.app.StudyWindow`."""

    def __init__(self, window):
        self.window = window

    # --- what is on screen ---

    @property
    def state(self) -> str:
        """``"setup"`` or the kind of the step on screen: consent, continue, instructions, first,
        repeated, break, end."""
        return self.window.state

    @property
    def clip(self):
        """The stimulus on screen (a :class:`stimuli.bundle.manifest.Stimulus`) in a viewing, else None."""
        return getattr(self.window.step, "stimulus", None)

    @property
    def step_key(self) -> tuple[str, str | None, int]:
        """(kind, stimulus id, place in the plan) of the step on screen: changes with every step."""
        r = self.window.runner
        return (self.state, self.clip.id if self.clip else None, r.index if r else -1)

    @property
    def answerable(self) -> bool:
        """A judged trial's clip has played to its end and its answer is awaited."""
        return bool(getattr(self.window.step, "answerable", False))

    @property
    def trial(self) -> tuple[int, str, str, object] | None:
        """(test, stimulus id, test type, its parameters) of the judged trial on screen, else None."""
        step = self.window.step
        if getattr(step, "kind", "") != "trial":
            return None
        return step.step.test, step.step.clip, step.step.type, step.params

    @property
    def held(self) -> bool:
        """Whether a first-viewing mark is being held."""
        return bool(getattr(self.window.step, "held", False))

    @property
    def frame_us(self) -> int | None:
        """Presentation time (us) of the video frame on screen, None before the clip's first frame."""
        return self.window.frame_us

    @property
    def position_s(self) -> float:
        """The player's position (s)."""
        return self.window.player.position() / 1000

    @property
    def log_path(self) -> Path | None:
        return self.window.log.path if self.window.log is not None else None

    def remaining(self) -> list:
        """The session's steps after the one on screen (:class:`study_app.protocol.session.Step`)."""
        return self.window.runner.remaining() if self.window.runner else []

    def frame_image(self) -> QImage:
        """The last video frame delivered to the screen."""
        return self.window.clip.video.image

    def setup_message(self) -> str:
        return self.window.setup.message.text()

    def group_suggested(self) -> int:
        return self.window.setup.group.currentIndex() + 1

    # --- listening ---

    def on_frame(self, callback: Callable) -> None:
        """Call ``callback(frame)`` (a QVideoFrame) for every frame the video sink delivers."""
        self.window.clip.video.videoSink().videoFrameChanged.connect(callback)

    def on_record(self, callback: Callable[[dict], None]) -> None:
        """Call ``callback(record)`` right after each session-log record is written."""
        self.window.recorded.connect(callback)

    # --- acting ---

    def fill_setup(self, participant: str, session: int = 1, group: int | None = None) -> None:
        """Type the experimenter's setup fields (the group is suggested from the code unless given)."""
        s = self.window.setup
        s.participant.setText(participant)
        s.session.setValue(session)
        if group is not None:
            s.group.setCurrentIndex(group - 1)

    def key(self, key: int, kind: str = "click", *, post: bool = False) -> None:
        """Send a key ``press``, ``release`` or ``click`` (both) to the window; ``post`` queues it
        through the event loop as a key from the keyboard would arrive, else it is handled now."""
        kinds = {"press": (QEvent.Type.KeyPress,), "release": (QEvent.Type.KeyRelease,),
                 "click": (QEvent.Type.KeyPress, QEvent.Type.KeyRelease)}[kind]
        for k in kinds:
            event = QKeyEvent(k, key, Qt.KeyboardModifier.NoModifier)
            QApplication.postEvent(self.window, event) if post else QApplication.sendEvent(self.window, event)

    def press(self, key: int = Qt.Key.Key_Space, *, post: bool = False) -> None:
        self.key(key, "press", post=post)

    def release(self, key: int = Qt.Key.Key_Space, *, post: bool = False) -> None:
        self.key(key, "release", post=post)

    def mouse(self, kind: str, button=Qt.MouseButton.LeftButton) -> None:
        """A mouse ``press`` or ``release`` on the window."""
        t = {"press": QEvent.Type.MouseButtonPress, "release": QEvent.Type.MouseButtonRelease}[kind]
        pos = QPointF(self.window.width() / 2, self.window.height() / 2)
        buttons = button if kind == "press" else Qt.MouseButton.NoButton
        QApplication.sendEvent(self.window, QMouseEvent(t, pos, pos, button, buttons, Qt.KeyboardModifier.NoModifier))

    def pause(self) -> None:
        self.window.player.pause()

    @property
    def playing(self) -> bool:
        """Whether the clip is playing."""
        return self.window.player.playbackState() == QMediaPlayer.PlaybackState.PlayingState

    def seek(self, seconds: float) -> None:
        """Move the playhead (as dragging the player's position would)."""
        self.window.player.setPosition(int(round(seconds * 1000)))

    def set_rate(self, rate: float) -> None:
        """Playback rate (simulations only: a participant cannot change it)."""
        self.window.player.setPlaybackRate(rate)

    def drag_interval(self, start_s: float, end_s: float) -> None:
        """Add an interval on the repeated viewing's timeline, as a mouse drag from ``start_s`` to ``end_s``."""
        tl = self.window.timeline
        tl.press(start_s)
        tl.release(end_s)

    def screenshot(self, path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.window.grab().save(str(path))
        return path
