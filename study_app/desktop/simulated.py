"""A simulated participant driving the real app (headless): for the demo, tests and screenshots.

The simulated participant gives consent, reads the instructions, and in every first viewing holds
the mark key; in the repeated viewing it enters stretches on the timeline with the keyboard and
confirms. What it marks comes from an **input plan** when one is given (for instance one written
by ``python -m analysis simulate --plans`` from a perception model), otherwise from a seeded
process (on average one hold every ``mean_gap_s`` seconds, lasting ``mean_hold_s``; the repeated
viewing repeats those stretches), which exercises the app but is not a model of perception.
With a plan, presses and releases are sent from the video sink's frame signal, on the first frame
at or after the planned time, so the log records them as a participant pressing then would.
``rate`` > 1 plays the clips faster (simulations only). The session's ``session_start`` record
carries ``simulated_input`` (plan source or seed, rate), so the log cannot pass for a real one.

The input plan's format: :mod:`study_app.protocol.input_plan`.
"""

from __future__ import annotations

import random
from pathlib import Path

from conventions.errors import InputError


class _Participant:
    """What the simulated participant does at each tick and each frame (module docstring)."""

    TICK_S = 0.05

    def __init__(self, driver, plan: dict | None, seed: int, screenshots: Path | None, mean_gap_s: float,
                 mean_hold_s: float):
        self.d, self.plan = driver, plan
        self.planned = (plan or {}).get("marks", {})
        self.rng = random.Random(seed)
        self.screenshots, self.shots = screenshots, set()
        self.mean_gap_s, self.mean_hold_s = mean_gap_s, mean_hold_s
        self.marks: dict[str, list[list[float]]] = {}  # without a plan: what was held, per clip
        self.cursor = (None, 0)  # (clip, index of the next planned mark)
        self.reviewed = None
        self.live_jobs: list[tuple[float, float]] = []  # repeated stretches still to set while the clip plays
        self.bracket_open = False
        self.live_started = False  # a frame of the live part arrived (the clip is playing)
        self.paused_jobs: list[tuple[float, float]] = []

    def shoot(self, name: str) -> None:
        if self.screenshots is not None and name not in self.shots:
            self.shots.add(name)
            self.d.screenshot(self.screenshots / f"app-{name}.png")

    def on_frame(self, frame) -> None:
        """With a plan: press and release on the first frame at or after the planned times (the
        first viewing's mark key, or a live stretch's ``[`` and ``]`` in the repeated viewing)."""
        if self.d.state == "repeated" and self.live_jobs and frame.isValid():
            self._live_edge(frame.startTime() / 1e6)
            return
        if self.plan is None or self.d.state != "first" or not frame.isValid():
            return
        sid = self.d.clip.id
        if self.cursor[0] != sid:
            self.cursor = (sid, 0)
        todo = self.planned.get(sid, {}).get("first", [])
        t, k = frame.startTime() / 1e6, self.cursor[1]
        if k < len(todo):
            a, b = todo[k]
            if not self.d.held and t >= a:
                self.d.press()
                self.shoot("first-viewing")
            if self.d.held and t >= b:
                self.d.release()
                self.cursor = (sid, k + 1)

    def tick(self) -> bool:
        """Act on the screen shown; False once the session has ended."""
        from PyQt6.QtCore import Qt

        s = self.d.state
        if s in ("consent", "instructions", "continue", "break", "test_intro"):
            self.shoot(s)
            self.d.key(Qt.Key.Key_Y if s == "consent" else Qt.Key.Key_Return)
        elif s == "trial" and self.d.answerable:
            self._answer()
        elif s == "screen":
            self._mushra()
        elif s == "first" and self.plan is None:
            self._random_marks()
        elif s == "repeated" and self.reviewed != self.d.step_key:
            self.reviewed = self.d.step_key
            self._review()
        elif s == "repeated" and self.live_jobs and self.live_started and not self.d.playing:
            self._clip_ended()
        elif s == "end":
            self.shoot("end")
            return False
        return True

    def _answer(self) -> None:
        """A judged trial: the plan's answer (or a seeded random one), with the keys a participant
        would press (the slider moved step by step from its middle)."""
        from PyQt6.QtCore import Qt

        from study_app.protocol.paradigms import PLUGINS

        test, clip, kind, params = self.d.trial
        plugin = PLUGINS[kind]
        answer = (self.plan or {}).get("answers", {}).get(str(test), {}).get(clip)
        if answer is None:
            answer = plugin.random_answer(self.rng, params)
        self.shoot(f"test-{kind}")
        for name in plugin.keys_for(answer, plugin.slider(params)):
            self.d.key(getattr(Qt.Key, f"Key_{name}"))

    def _mushra(self) -> None:
        """MUSHRA: each sample in turn played to its end, then its slider moved to the planned
        score (Up/Down from the middle: they move the last sample played), then S."""
        from PyQt6.QtCore import Qt

        step = self.d.window.step
        if step.playing is not None:
            return
        touched = self.d.window.mushra_touched
        for k, clip in enumerate(step.step.shown, 1):
            if k in touched:
                continue
            if clip not in step.ended or step.selected != k:
                self.d.key(getattr(Qt.Key, f"Key_{k}"))  # play it (again, to select it)
                return
            planned = (self.plan or {}).get("answers", {}).get(str(step.step.test), {}).get(clip)
            score = int(planned) if planned is not None else self.rng.randint(0, 100)
            for _ in range(abs(score - 50)):
                self.d.key(Qt.Key.Key_Up if score > 50 else Qt.Key.Key_Down)
            if score == 50:  # moved away and back: the slider counts as moved
                self.d.key(Qt.Key.Key_Up)
                self.d.key(Qt.Key.Key_Down)
            return
        self.shoot("test-mushra")
        self.d.key(Qt.Key.Key_S)

    def _random_marks(self) -> None:
        t = (self.d.frame_us or 0) / 1e6
        if t <= 0:
            return
        spans = self.marks.setdefault(self.d.clip.id, [])
        if not self.d.held and self.rng.random() < self.TICK_S / self.mean_gap_s:
            self.d.press()
            spans.append([t, t])
            self.shoot("first-viewing")
        elif self.d.held and self.rng.random() < self.TICK_S / self.mean_hold_s:
            self.d.release()
            spans[-1][1] = t

    def _review(self) -> None:
        """The repeated viewing: the stretches the plan sets live are marked while the clip plays
        (``[`` and ``]`` on the frames at their edges); then, paused, the others are entered on the
        timeline, and Enter confirms."""
        sid = self.d.clip.id
        stretches = self.planned.get(sid, {}).get("repeated", []) if self.plan is not None else self.marks.get(sid, [])
        flags = (self.plan or {}).get("live", {}).get(sid, [False] * len(stretches))
        jobs = [(a, b, live) for (a, b), live in zip(stretches, flags, strict=True) if b > a]
        self.live_jobs = [(a, b) for a, b, live in jobs if live]
        self.paused_jobs = [(a, b) for a, b, live in jobs if not live]
        self.bracket_open = self.live_started = False
        if self.live_jobs:
            self.d.seek(max(0.0, self.live_jobs[0][0] - 0.3))  # playing: from just before the first stretch
        else:
            self._finish_review()

    def _live_edge(self, t: float) -> None:
        from PyQt6.QtCore import Qt

        self.live_started = True
        a, b = self.live_jobs[0]
        end = min(b, self.d.clip.duration_s - 0.1)  # the clip's last frames may not arrive
        if not self.bracket_open and t >= a:
            self.d.key(Qt.Key.Key_BracketLeft)
            self.bracket_open = True
        elif self.bracket_open and t >= end:
            self.d.key(Qt.Key.Key_BracketRight)
            self.bracket_open = False
            self.live_jobs.pop(0)
            if not self.live_jobs:
                self._finish_review()
            elif self.live_jobs[0][0] < t:
                self.d.seek(max(0.0, self.live_jobs[0][0] - 0.3))

    def _clip_ended(self) -> None:
        """The clip stopped at its end before a live stretch was closed: close it there; the
        stretches not reached are entered while paused."""
        from PyQt6.QtCore import Qt

        if self.bracket_open:
            self.d.key(Qt.Key.Key_BracketRight)
            self.live_jobs.pop(0)
        self.paused_jobs += self.live_jobs
        self.live_jobs, self.bracket_open = [], False
        self._finish_review()

    def _finish_review(self) -> None:
        from PyQt6.QtCore import Qt, QTimer

        self.d.pause()
        for a, b in self.paused_jobs:
            self.d.drag_interval(a, b)
        self.shoot("repeated-viewing")
        QTimer.singleShot(200, lambda: self.d.key(Qt.Key.Key_Return))


def run_session(manifest, log_dir, participant: str = "P001", session: int = 1, *, seed: int = 0,
                plan: dict | None = None, rate: float = 1.0, screenshots: Path | None = None,
                timeout_s: float = 600.0, mean_gap_s: float = 6.0, mean_hold_s: float = 0.8) -> Path:
    """Run one session of simulated input; return the log's path. ``plan``: an input plan (see
    :func:`study_app.protocol.input_plan.read_input_plan`) for this participant. With
    ``screenshots``, save a PNG of every screen (the first time it appears) there."""
    from PyQt6.QtCore import QEventLoop, Qt, QTimer
    from PyQt6.QtWidgets import QApplication

    from study_app.desktop.app import StudyWindow
    from study_app.desktop.driver import Driver

    app = QApplication.instance() or QApplication([])  # noqa: F841 - kept alive while the window exists
    if plan is not None and plan.get("participant") != participant:
        raise InputError(f"the input plan is for {plan.get('participant')!r}, not {participant!r}")
    simulated = {"rate": rate, **({"plan": plan.get("source", {})} if plan is not None else {"seed": seed})}
    w = StudyWindow(manifest, log_dir, simulated=simulated, require_audio=False)
    w.resize(1280, 800)
    w.show()
    d = Driver(w)
    d.set_rate(rate)
    sim = _Participant(d, plan, seed, screenshots, mean_gap_s, mean_hold_s)
    d.on_frame(sim.on_frame)
    sim.shoot("setup-empty")
    d.fill_setup(participant, session)
    sim.shoot("setup")
    d.key(Qt.Key.Key_Return)
    loop = QEventLoop()
    timer = QTimer()
    timer.timeout.connect(lambda: None if sim.tick() else loop.quit())
    timer.start(int(sim.TICK_S * 1000))
    QTimer.singleShot(int(timeout_s * 1000), loop.quit)
    loop.exec()
    timer.stop()
    path, finished = d.log_path, d.state == "end"
    w.close()
    if not finished:
        raise TimeoutError(f"the simulated session did not finish within {timeout_s:g} s (log: {path})")
    return path
