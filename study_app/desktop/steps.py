"""The screens of a session as steps, each a small plugin in the manner of jsPsych's trial types:
a step declares what it records (``records``), owns its keys, its timers and its log records, and
ends through one call, :meth:`StepScreen.finish`. :class:`SessionRunner` plays the steps of the
session plan (:func:`study_app.protocol.session.session_steps`) one after another in a
:class:`~study_app.desktop.app.StudyWindow`.

Steps (``Step.kind`` -> class): ``consent`` (Y agrees, N declines and ends the session),
``continue`` (a resumed session), ``instructions``, ``first`` (the first viewing: plays once; the
mark key or the left mouse button held marks from press to release; auto-repeat ignored; a hold
still on at the clip's end is closed there), ``repeated`` (the repeated viewing: Space play/pause,
Left/Right seek 1 s, Home/End to the start/end, ``[`` and ``]`` set the start and end of an
interval at the playhead, Delete removes the interval under it, the mouse edits the timeline,
Enter confirms), ``break`` and ``end`` (writes ``session_end``); for a judged test (every type
of :data:`conventions.paradigms.STEPS`), ``test_intro`` (its question and keys; Enter begins) and
``trial`` (the clip plays; once it has played to its end the answer keys or buttons its type's
plugin gives answer (:mod:`study_app.protocol.paradigms`), or Left/Right then S (or the button) on a
slider, then a confidence 1-5 where the test asks; R plays it again up to the test's
``max_plays``) or ``screen`` (several clips on one screen, MUSHRA's: :class:`MushraStep`).
Enter and Space never answer a trial, and no button takes the keyboard focus.

Media time of an event: ``QVideoFrame.startTime()`` (microseconds) of the last frame the video
sink delivered before the event, not ``QMediaPlayer.position()``.
"""

from __future__ import annotations

import time
from typing import ClassVar

from PyQt6.QtCore import Qt, QTimer
from PyQt6.QtMultimedia import QMediaPlayer

from conventions.paradigms import RECORDS, TYPES
from conventions.paradigms import STEPS as TYPE_STEPS
from study_app.protocol.machine import SessionMachine
from study_app.protocol.paradigms import PLUGINS
from study_app.protocol.screens import CONFIDENCE, answer_keys, intro_text, slider_anchors
from study_app.protocol.session import Step

ENTER = (Qt.Key.Key_Return, Qt.Key.Key_Enter)


def merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Union of intervals as sorted, non-overlapping (start, end) pairs."""
    out: list[list[float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


class StepScreen:
    """One step of a session on screen. Subclasses set ``kind`` and ``records`` and override the
    hooks they need; every step ends by calling :meth:`finish` exactly once."""

    kind: ClassVar[str] = ""
    records: ClassVar[tuple[str, ...]] = ()  # the log events this step writes

    def __init__(self, runner: SessionRunner, step: Step):
        self.runner, self.step, self.window = runner, step, runner.window
        self._finished = False

    def start(self) -> None:
        """Show the screen (and write the records that open the step)."""

    def key_press(self, key: int) -> None:
        pass

    def key_release(self, key: int) -> None:
        pass

    def mouse_press(self, button) -> None:
        pass

    def mouse_release(self, button) -> None:
        pass

    def frame(self, frame_us: int) -> None:
        """A video frame with presentation time ``frame_us`` reached the screen."""

    def media_end(self) -> None:
        """The clip played to its end."""

    def write(self, event: str, **kw) -> dict:
        return self.runner.write(event, **kw)

    def finish(self, stop: str | None = None) -> None:
        """End this step; ``stop``: end the session early for this reason (e.g. consent declined)."""
        if not self._finished:
            self._finished = True
            self.runner.advance(stop)


class TextStep(StepScreen):
    text = ""

    def start(self) -> None:
        self.window.show_text(self.text)

    def key_press(self, key: int) -> None:
        if key in ENTER:
            self.confirmed()

    def confirmed(self) -> None:
        self.finish()


class ConsentStep(TextStep):
    kind, records = "consent", ("consent",)

    def start(self) -> None:
        self.window.show_text(f"{self.runner.manifest.consent.strip()}\n\nPress Y to agree or N to decline.")

    def key_press(self, key: int) -> None:
        if key == Qt.Key.Key_Y:
            self.write("consent", accepted=True)
            self.finish()
        elif key == Qt.Key.Key_N:
            self.write("consent", accepted=False)
            self.finish(stop="consent declined")


class ContinueStep(TextStep):
    kind = "continue"
    text = "The session continues where it stopped. Press Enter."


class InstructionsStep(TextStep):
    kind, records = "instructions", ("instructions",)

    def start(self) -> None:
        self.window.show_text(f"{self.runner.manifest.instructions.strip()}\n\nPress Enter to begin the practice.")

    def confirmed(self) -> None:
        self.write("instructions")
        self.finish()


class BreakStep(TextStep):
    kind, records = "break", ("break_start", "break_end")
    text = "Take a short break. Press Enter when you are ready to go on."

    def start(self) -> None:
        self.write("break_start")
        super().start()

    def confirmed(self) -> None:
        self.write("break_end")
        self.finish()


class EndStep(StepScreen):
    kind, records = "end", ("session_end",)

    def __init__(self, runner, step, reason: str = "completed"):
        super().__init__(runner, step)
        self.reason = reason

    def start(self) -> None:
        self.write("session_end", reason=self.reason)
        self.window.show_text("The session is complete. Thank you!" if self.reason == "completed"
                              else "Thank you. The session has ended.")


class ViewingStep(StepScreen):
    """A clip on screen in one phase."""

    def __init__(self, runner, step):
        super().__init__(runner, step)
        self.stimulus = runner.manifest.stimulus(step.clip)

    def clip_fields(self) -> dict:
        return {"clip": self.stimulus.id, "clip_sha256": self.stimulus.sha256, "phase": self.kind}

    def start(self) -> None:
        n = len(self.runner.order)
        self.window.show_clip(self.stimulus, "Practice" if self.step.practice else f"Clip {self.step.position} of {n}",
                              self.hint(), timeline=self.kind == "repeated")
        self.write("clip_start", **self.clip_fields(), media_time_us=0)
        self.window.play(self.stimulus)

    def hint(self) -> str:
        return ""


class FirstViewingStep(ViewingStep):
    kind, records = "first", ("clip_start", "mark_press", "mark_release", "clip_end")

    def __init__(self, runner, step):
        super().__init__(runner, step)
        self.held = False
        self.ended = False  # the clip played to its end: later key events wait for the next screen
        self.early: list[tuple[str, int, dict]] = []  # key events before the clip's first frame was shown

    def hint(self) -> str:
        return f"Hold {self.runner.settings.mark_key} while the face looks unnatural."

    def _mark(self, event: str, media_us: int | None = None, **data) -> None:
        """Log a press or release at the media time of the frame on screen; before the clip's
        first frame is shown the event waits for it, and is then logged with that frame's time
        (``before_first_frame``) and the moment the key moved (``monotonic_ns``). After the
        clip's end nothing is logged: a key that moves as the clip ends belongs to no viewing."""
        if self.ended:
            return
        self.held = event == "mark_press"
        if media_us is None and self.window.frame_us is None:
            self.early.append((event, time.monotonic_ns(), data))
            return
        self.write(event, **self.clip_fields(), media_time_us=self.window.frame_us if media_us is None else media_us,
                   monotonic_ns=time.monotonic_ns(), **data)

    def frame(self, frame_us: int) -> None:
        for event, ns, data in self.early:
            self.write(event, **self.clip_fields(), media_time_us=frame_us, monotonic_ns=ns, before_first_frame=True,
                       **data)
        self.early.clear()

    def key_press(self, key: int) -> None:
        if key == self.runner.mark_key and not self.held:
            self._mark("mark_press")

    def key_release(self, key: int) -> None:
        if key == self.runner.mark_key and self.held:
            self._mark("mark_release")

    def mouse_press(self, button) -> None:  # a held mouse button marks like the key
        if button == Qt.MouseButton.LeftButton and not self.held:
            self._mark("mark_press", input="mouse")

    def mouse_release(self, button) -> None:
        if button == Qt.MouseButton.LeftButton and self.held:
            self._mark("mark_release", input="mouse")

    def media_end(self) -> None:
        if self.ended:
            return
        end_us = int(round(self.stimulus.duration_s * 1e6))
        if self.early:  # no frame was ever shown (an empty clip): the early events are at its start
            self.frame(0)
        if self.held:
            self._mark("mark_release", media_us=end_us, closed_at_clip_end=True)
        self.write("clip_end", **self.clip_fields(), media_time_us=end_us)
        self.ended = True
        QTimer.singleShot(0, self.finish)


class RepeatedViewingStep(ViewingStep):
    kind, records = "repeated", ("clip_start", "intervals_final")

    def __init__(self, runner, step):
        super().__init__(runner, step)
        self.intervals: list[tuple[float, float]] = []

    def hint(self) -> str:
        return ("Space: play/pause  Left/Right: seek  Home/End: start/end  [ ]: start/end of an unnatural stretch  "
                "Delete: remove  Enter: confirm")

    def start(self) -> None:
        tl, player = self.window.timeline, self.window.player
        tl.reset(self.stimulus.duration_s, self.intervals)
        tl.is_playing = lambda: player.playbackState() == QMediaPlayer.PlaybackState.PlayingState
        self.pending_live = False
        super().start()

    def frame(self, frame_us: int) -> None:
        self.window.timeline.set_playhead(self.window.player.position() / 1000)

    def key_press(self, key: int) -> None:
        w, tl = self.window, self.window.timeline
        player = w.player
        # the playhead: while playing, the frame on screen (the module's rule; position() updates
        # only every few frames), while paused the position a seek set
        playing = player.playbackState() == QMediaPlayer.PlaybackState.PlayingState
        t = w.frame_us / 1e6 if playing and w.frame_us is not None else player.position() / 1000
        end_ms = int(self.stimulus.duration_s * 1000)
        if key == Qt.Key.Key_Space:
            playing = player.playbackState() == QMediaPlayer.PlaybackState.PlayingState
            player.pause() if playing else player.play()
        elif key in (Qt.Key.Key_Left, Qt.Key.Key_Right):
            step = -1000 if key == Qt.Key.Key_Left else 1000
            player.setPosition(max(0, min(end_ms, player.position() + step)))
        elif key in (Qt.Key.Key_Home, Qt.Key.Key_End):
            player.setPosition(0 if key == Qt.Key.Key_Home else end_ms)
        elif key == Qt.Key.Key_BracketLeft:
            tl.pending, self.pending_live = t, tl.is_playing()
        elif key == Qt.Key.Key_BracketRight and tl.pending is not None:
            a, b = sorted((tl.pending, t))
            if b > a:
                (tl.live.add if self.pending_live else tl.live.discard)(tl.pending)
                tl.set_edge(t)
                self.intervals[:] = merge(self.intervals + [(a, b)])
            tl.pending = None
        elif key == Qt.Key.Key_Delete:
            tl.delete_at(t)
        elif key in ENTER:
            player.pause()  # the next clip's setSource replaces it
            final = merge(self.intervals)
            self.write("intervals_final", **self.clip_fields(),
                       intervals_us=[[int(round(a * 1e6)), int(round(b * 1e6))] for a, b in final],
                       edges_live=tl.edges_live(final))
            self.finish()
        tl.update()


class TestIntroStep(TextStep):
    kind, records = "test_intro", ("test_start",)

    def start(self) -> None:
        t = self.runner.manifest.tests[self.step.test]
        unit = PLUGINS[t.type].UNIT
        self.window.show_text(f"{intro_text(t.type, t.params)} {self.step.total} {unit}.\n\nPress Enter to begin.")

    def confirmed(self) -> None:
        self.write("test_start", test=self.step.test, type=self.step.type)
        self.finish()


class TrialStep(ViewingStep):
    """One trial of a judged test (module docstring): the record it ends with is its type's
    (``conventions.paradigms``), written once, after the clip has played to its end."""

    kind = "trial"
    records = ("clip_start", "clip_end", *(RECORDS[t] for t, step in TYPE_STEPS.items() if step == "trial"))

    def __init__(self, runner, step):
        super().__init__(runner, step)
        self.params = runner.manifest.tests[step.test].params
        self.plays = 0
        self.answerable = False
        self.ended_ns = 0
        self.answer = None  # real_or_generated with a confidence: the answer waiting for it
        self.keys = answer_keys(step.type, self.params)

    def hint(self) -> str:
        return "Watch the clip to its end, then answer."

    def start(self) -> None:
        n = self.step.total
        self.window.show_clip(self.stimulus, f"Clip {self.step.position} of {n}", self.hint(), timeline=False)
        self.window.show_answers(self.params.question, [], slider=False, on_answer=None)
        self._play()

    def _play(self) -> None:
        self.plays += 1
        self.answerable = False
        self.write("clip_start", **self.clip_fields(), media_time_us=0)
        self.window.play(self.stimulus)

    def media_end(self) -> None:
        self.write("clip_end", **self.clip_fields(), media_time_us=int(round(self.stimulus.duration_s * 1e6)))
        self.answerable, self.ended_ns = True, time.monotonic_ns()
        self._offer(self.keys)

    def _offer(self, keys) -> None:
        slider = PLUGINS[self.step.type].slider(self.params) and self.answer is None
        again = f"  R: play again ({self.params.max_plays - self.plays} left)" if self.plays < self.params.max_plays \
            else ""
        self.window.clip.hint.setText(("Left/Right or the mouse move the slider; S submits." if slider else
                                       "Answer with the keys or the buttons.") + again)
        self.window.show_answers(self.params.question if self.answer is None else "How sure are you?", keys,
                                 slider=slider, on_answer=self.answered,
                                 anchors=slider_anchors(self.params) if slider else ())

    def key_press(self, key: int) -> None:
        if key == Qt.Key.Key_R and self.answerable and self.plays < self.params.max_plays and self.answer is None:
            self.window.show_answers(self.params.question, [], slider=False, on_answer=None)
            self._play()
            return
        if not self.answerable:
            return
        if self.window.clip.slider.isVisible():
            if key in (Qt.Key.Key_Left, Qt.Key.Key_Right):
                self.window.nudge_slider(-1 if key == Qt.Key.Key_Left else 1)
            elif key == Qt.Key.Key_S and self.window.slider_touched:
                self.answered(self.window.clip.slider.value())
            return
        keys = CONFIDENCE if self.answer is not None else self.keys
        for _, name, value in keys:
            if key == getattr(Qt.Key, f"Key_{name}"):
                self.answered(value)
                return

    def answered(self, value) -> None:
        if not self.answerable or self._finished:
            return
        rt_ms = round((time.monotonic_ns() - self.ended_ns) / 1e6, 1)
        p = self.step.type
        plugin = PLUGINS[p]
        if plugin.asks_confidence(self.params) and self.answer is None:
            self.answer = (value, rt_ms)
            self._offer(CONFIDENCE)
            return
        fields = {"test": self.step.test, "trial": self.step.trial,
                  **dict(zip(TYPES[p].STIMULI, self.step.shown, strict=True))}
        if self.answer is not None:  # the answer, then its confidence
            (answer, rt_ms), confidence = self.answer, value
            fields |= {plugin.ANSWER: answer, "confidence": confidence}
        else:
            fields |= {plugin.ANSWER: value} | ({"confidence": None} if plugin.CONFIDENCE_FIELD else {})
        self.answerable = False
        self.window.show_answers("", [], slider=False, on_answer=None)
        self.write(RECORDS[p], **self.clip_fields(), **fields, rt_ms=rt_ms, plays=self.plays)
        self.finish()


class MushraStep(StepScreen):
    """MUSHRA's screen for one item (``conventions.paradigms.mushra``): R plays the reference, 1-9
    a sample, Up/Down (PageUp/PageDown: 10) move the last sample played's slider, the pointer
    plays and moves any; S (or Submit) records ``mushra_ratings`` once every sample has played to
    its end and every slider was moved."""

    kind = "screen"
    records = ("clip_start", "clip_end", *(RECORDS[t] for t, step in TYPE_STEPS.items() if step == "screen"))

    def __init__(self, runner, step):
        super().__init__(runner, step)
        self.manifest = runner.manifest
        self.params = runner.manifest.tests[step.test].params
        self.samples = [runner.manifest.stimulus(c) for c in step.shown]
        self.reference = runner.manifest.stimulus(step.clip)
        self.playing = None
        self.selected = 1
        self.ended: set[str] = set()
        self.started_ns = 0

    def _fields(self, stim) -> dict:
        return {"clip": stim.id, "clip_sha256": stim.sha256, "phase": "trial"}

    def start(self) -> None:
        self.window.show_clip(self.reference, f"Screen {self.step.position} of {self.step.total}", "", timeline=False)
        self.window.show_mushra(self.params.question, len(self.samples), on_play=self.play, on_submit=self.submit,
                                anchors=mushra_anchors())
        self._hint()
        self.started_ns = time.monotonic_ns()

    def _hint(self, extra: str = "") -> None:
        left = len([s for s in self.samples if s.id not in self.ended])
        self.window.clip.hint.setText(f"R: reference  1-{len(self.samples)}: play a sample  Up/Down: its score  "
                                      f"S: submit ({left} sample(s) still to play to the end){extra}")

    def play(self, k: int) -> None:
        stim = self.reference if k == 0 else self.samples[k - 1]
        if k:
            self.selected = k
        if self.step.max_plays <= self.runner.machine.plays:
            return
        self.playing = stim
        self.write("clip_start", **self._fields(stim), media_time_us=0)
        self.window.play(stim)

    def media_end(self) -> None:
        if self.playing is None:
            return
        stim, self.playing = self.playing, None
        self.write("clip_end", **self._fields(stim), media_time_us=int(round(stim.duration_s * 1e6)))
        self.ended.add(stim.id)
        self._hint()

    def key_press(self, key: int) -> None:
        n = len(self.samples)
        if key == Qt.Key.Key_R:
            self.play(0)
        elif Qt.Key.Key_1 <= key <= Qt.Key.Key_9 and key - Qt.Key.Key_0 <= n:
            self.play(key - Qt.Key.Key_0)
        elif key in (Qt.Key.Key_Up, Qt.Key.Key_Down, Qt.Key.Key_PageUp, Qt.Key.Key_PageDown):
            step = {Qt.Key.Key_Up: 1, Qt.Key.Key_Down: -1, Qt.Key.Key_PageUp: 10, Qt.Key.Key_PageDown: -10}[key]
            self.window.nudge_mushra(self.selected, step)
        elif key == Qt.Key.Key_S:
            self.submit()

    def submit(self) -> None:
        unplayed = [k + 1 for k, s in enumerate(self.samples) if s.id not in self.ended]
        unrated = [k for k in range(1, len(self.samples) + 1) if k not in self.window.mushra_touched]
        if unplayed or unrated or self.playing is not None or self._finished:
            self._hint(f"; still to play: {', '.join(map(str, unplayed)) or 'none'}, to rate: "
                       f"{', '.join(map(str, unrated)) or 'none'}")
            return
        self.window.player.pause()
        self.write(RECORDS[self.step.type], **self._fields(self.reference), test=self.step.test,
                   trial=self.step.trial, stimuli=[s.id for s in self.samples], scores=self.window.mushra_scores(),
                   rt_ms=round((time.monotonic_ns() - self.started_ns) / 1e6, 1))
        self.finish()


def mushra_anchors() -> list[str]:
    """The labels MUSHRA's sliders show (ITU-T P.910's five, 0-100)."""
    from study_app.protocol.paradigms.mushra import anchors

    return anchors(None)


STEPS: dict[str, type[StepScreen]] = {cls.kind: cls for cls in (
    ConsentStep, ContinueStep, InstructionsStep, FirstViewingStep, RepeatedViewingStep, BreakStep, TestIntroStep,
    TrialStep, MushraStep, EndStep)}


class SessionRunner:
    """Plays a session's steps in a window, writing every record to the session log; each record
    is first checked against the session plan (:class:`study_app.protocol.machine.SessionMachine`: a
    record out of turn is a bug of a step, and raises)."""

    def __init__(self, window, manifest, log, steps: list[Step], order: list[str], interrupted=()):
        self.window, self.manifest, self.log = window, manifest, log
        self.settings = manifest.session
        self.mark_key = getattr(Qt.Key, f"Key_{self.settings.mark_key}")
        self.steps, self.order = list(steps), list(order)
        self.machine = SessionMachine(self.steps, frozenset(interrupted), tests=manifest.tests)
        self.index = -1
        self.current: StepScreen | None = None

    def write(self, event: str, **kw) -> dict:
        rec = self.machine.write(self.log, event, **kw)
        self.window.recorded.emit(rec)
        return rec

    def start(self) -> None:
        self.advance()

    def advance(self, stop: str | None = None) -> None:
        """Show the next step, or with ``stop`` the end (its ``session_end`` gives the reason)."""
        if stop is not None:
            self.index = len(self.steps) - 1
            self.current = EndStep(self, self.steps[-1], reason=stop)
        else:
            self.index += 1
            step = self.steps[self.index]
            self.current = STEPS[step.kind](self, step)
        self.window.step_changed(self.current)
        self.current.start()

    @property
    def kind(self) -> str:
        return self.current.kind if self.current is not None else "setup"

    def remaining(self) -> list[Step]:
        """The steps after the current one."""
        return self.steps[self.index + 1:]
