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

**Input plan** (``format = "facestudy.input-plan"``, ``schema_version = 1``; JSON)::

    participant: "P001"
    marks: {<stimulus id>: {"first": [[start_s, end_s], ...], "repeated": [[start_s, end_s], ...]}}
    source: {...}   free-form: what produced the plan (model, parameters, seed)

Stimuli or phases the plan leaves out are watched without marking.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

PLAN_FORMAT = "facestudy.input-plan"


def write_plan(path, participant: str, marks: dict, source: dict) -> Path:
    """Write an input plan (module docstring); ``marks[stimulus][phase]`` lists (start, end) in s."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"format": PLAN_FORMAT, "schema_version": 1, "participant": participant,
           "marks": {sid: {ph: [[round(float(a), 6), round(float(b), 6)] for a, b in ivs] for ph, ivs in phases.items()}
                     for sid, phases in marks.items()}, "source": source}
    path.write_text(json.dumps(doc, indent=1))
    return path


def read_plan(path) -> dict:
    """An input plan, checked: a dict with participant, marks and source."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable input plan ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT or doc.get("schema_version") != 1:
        raise ValueError(f"{path}: not an input plan (format {PLAN_FORMAT!r}, schema_version 1)")
    for sid, phases in doc.get("marks", {}).items():
        for ph, ivs in phases.items():
            if ph not in ("first", "repeated") or any(len(iv) != 2 or not iv[0] < iv[1] for iv in ivs):
                raise ValueError(f"{path}: marks[{sid!r}][{ph!r}] must be a phase's [[start, end], ...] with "
                                 "start < end")
    return doc


def completed_session(log_dir, participant: str, session: int, stimulus_set: str) -> Path | None:
    """A log under ``log_dir`` that completed this participant's session on this stimulus set, if any."""
    from .log import read_log

    for path in sorted((Path(log_dir) / participant).glob(f"{participant}-s{session:02d}-*.jsonl")):
        recs = read_log(path).records
        if recs and recs[0]["stimulus_set"] == stimulus_set and any(
                r["event"] == "session_end" and r["data"].get("reason") == "completed" for r in recs):
            return path
    return None


def run_session(manifest, log_dir, participant: str = "P001", session: int = 1, *, seed: int = 0,
                plan: dict | None = None, rate: float = 1.0, screenshots: Path | None = None,
                timeout_s: float = 600.0, mean_gap_s: float = 6.0, mean_hold_s: float = 0.8) -> Path:
    """Run one session of simulated input; return the log's path. ``plan``: an input plan (see
    :func:`read_plan`) for this participant. With ``screenshots``, save a PNG of every screen (the
    first time it appears) there."""
    from PyQt6.QtCore import QEvent, QEventLoop, Qt, QTimer
    from PyQt6.QtGui import QKeyEvent
    from PyQt6.QtWidgets import QApplication

    from .app import StudyWindow

    app = QApplication.instance() or QApplication([])
    rng = random.Random(seed)
    if plan is not None and plan.get("participant") != participant:
        raise ValueError(f"the input plan is for {plan.get('participant')!r}, not {participant!r}")
    simulated = {"rate": rate, **({"plan": plan.get("source", {})} if plan is not None else {"seed": seed})}
    w = StudyWindow(manifest, log_dir, simulated=simulated)
    w.resize(1280, 800)
    w.show()
    w.player.setPlaybackRate(rate)
    shots: set[str] = set()
    marks: dict[str, list[list[float]]] = {}
    planned = (plan or {}).get("marks", {})
    cursor = {"clip": None, "k": 0}

    def on_frame(frame) -> None:  # planned presses, on the first frame at or after the planned time
        if plan is None or w.state != "first" or not frame.isValid():
            return
        sid = w.current.id
        if cursor["clip"] != sid:
            cursor.update(clip=sid, k=0)
        todo = planned.get(sid, {}).get("first", [])
        t = frame.startTime() / 1e6
        if cursor["k"] < len(todo):
            a, b = todo[cursor["k"]]
            if not w.held and t >= a:
                send(QEvent.Type.KeyPress, Qt.Key.Key_Space)
                shoot("first-viewing")
            if w.held and t >= b:
                send(QEvent.Type.KeyRelease, Qt.Key.Key_Space)
                cursor["k"] += 1

    w.clip.video.videoSink().videoFrameChanged.connect(on_frame)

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
        elif s == "first" and plan is None:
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
                stretches = (planned.get(w.current.id, {}).get("repeated", []) if plan is not None
                             else marks.get(w.current.id, []))
                for a, b in stretches:  # entered on the timeline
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
