"""A simulated participant driving the real app (headless): for the demo and for screenshots.

The simulated participant gives consent, reads the instructions, and in every first viewing holds
the mark key for stretches drawn from a seeded process (on average one hold every ``mean_gap_s``
seconds, lasting ``mean_hold_s``); in the repeated viewing it enters the same stretches on the
timeline with the keyboard and confirms. This exercises the app end to end; it is not a model of
perception (the analysis package's simulated observers are).
"""

from __future__ import annotations

import random
from pathlib import Path


def run_session(manifest, log_dir, participant: str = "P001", session: int = 1, *, seed: int = 0,
                screenshots: Path | None = None, timeout_s: float = 600.0, mean_gap_s: float = 6.0,
                mean_hold_s: float = 0.8) -> Path:
    """Run one session of simulated input; return the log's path. With ``screenshots``, save a
    PNG of every screen (the first time it appears) there."""
    from PyQt6.QtCore import QEvent, QEventLoop, Qt, QTimer
    from PyQt6.QtGui import QKeyEvent
    from PyQt6.QtWidgets import QApplication

    from .app import StudyWindow

    app = QApplication.instance() or QApplication([])
    rng = random.Random(seed)
    w = StudyWindow(manifest, log_dir)
    w.resize(1280, 800)
    w.show()
    shots: set[str] = set()
    marks: dict[str, list[list[float]]] = {}

    def send(kind, k):
        QApplication.sendEvent(w, QKeyEvent(kind, k, Qt.KeyboardModifier.NoModifier))

    def key(k):  # press and release
        send(QEvent.Type.KeyPress, k)
        send(QEvent.Type.KeyRelease, k)

    def shoot(name: str) -> None:
        if screenshots is not None and name not in shots:
            shots.add(name)
            screenshots.mkdir(parents=True, exist_ok=True)
            w.grab().save(str(screenshots / f"app-{name}.png"))

    shoot("setup-empty")
    w.setup.participant.setText(participant)
    w.setup.session.setValue(session)
    shoot("setup")
    key(Qt.Key.Key_Return)
    tick_s = 0.05
    state = {"review": None}

    def tick():
        s = w.state
        if s in ("consent", "instructions", "continue", "break"):
            shoot(s)
            key(Qt.Key.Key_Y if s == "consent" else Qt.Key.Key_Return)
        elif s == "first":
            t = (w.frame_us or 0) / 1e6
            if t <= 0:
                return
            spans = marks.setdefault(w.current.id, [])
            if not w.held and rng.random() < tick_s / mean_gap_s:
                send(QEvent.Type.KeyPress, Qt.Key.Key_Space)
                spans.append([t, t])
                shoot("first-viewing")
            elif w.held and rng.random() < tick_s / mean_hold_s:
                send(QEvent.Type.KeyRelease, Qt.Key.Key_Space)
                spans[-1][1] = t
        elif s == "repeated":
            if state["review"] != (w.current.id, w.step_index):
                state["review"] = (w.current.id, w.step_index)
                w.player.pause()
                for a, b in marks.get(w.current.id, []):  # the same stretches, entered on the timeline
                    if b > a:
                        w.clip.timeline.press(a)
                        w.clip.timeline.release(b)
                shoot("repeated-viewing")
                QTimer.singleShot(200, lambda: key(Qt.Key.Key_Return))
        elif s == "end":
            shoot("end")
            loop.quit()

    loop = QEventLoop()
    timer = QTimer()
    timer.timeout.connect(tick)
    timer.start(int(tick_s * 1000))
    QTimer.singleShot(int(timeout_s * 1000), loop.quit)
    loop.exec()
    timer.stop()
    path = w.log.path
    finished = w.state == "end"
    w.close()
    if not finished:
        raise TimeoutError(f"the simulated session did not finish within {timeout_s:g} s (log: {path})")
    return path
