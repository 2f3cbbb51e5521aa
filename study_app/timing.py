"""Mark-timing harness: how well a mark's logged media time matches the frame on screen.

:func:`index_frames` makes frames that show their own index as a row of black and white squares
(robust to video coding); :func:`read_index` reads it back from a decoded or displayed image.
:func:`measure` plays such a clip in a :class:`~study_app.app.StudyWindow`'s first viewing,
posts key events when chosen frames arrive (as a participant's key would arrive, through the event
queue), and returns, per mark, the frame index the logged ``media_time_us`` names minus the index
shown by the frame on screen when the event was handled. Used by the tests and
``bench/mark_timing.py``.
"""

from __future__ import annotations

import numpy as np

BITS = 10


def index_frames(n: int, height: int = 96, width: int = 160) -> list[np.ndarray]:
    """Frames (height, width, 3) uint8; frame i shows i in binary as BITS squares."""
    out = []
    cell = width // BITS
    for i in range(n):
        img = np.full((height, width, 3), 128, np.uint8)
        for b in range(BITS):
            img[height // 4: 3 * height // 4, b * cell + 2:(b + 1) * cell - 2] = 255 if (i >> b) & 1 else 0
        out.append(img)
    return out


def read_index(img: np.ndarray) -> int:
    """The index an :func:`index_frames` image shows (any size: sampled at the squares' centres)."""
    h, w = img.shape[:2]
    cell = w / BITS
    row = img[h // 2, :, :3].astype(int).mean(axis=-1)
    return sum(1 << b for b in range(BITS) if row[int((b + 0.5) * cell)] > 128)


FPS = 30.0


def write_timing_bundle(root, n: int = 300, fps: float = FPS):
    """A one-clip bundle (manifest format of stimuli/bundle.py) of ``n`` index frames."""
    import json
    from pathlib import Path

    from stimuli.bundle import read_manifest, sha256_path
    from stimuli.encode import write_mp4

    root = Path(root)
    (root / "clips").mkdir(parents=True, exist_ok=True)
    path = root / "clips" / "sidx.mp4"
    write_mp4(path, iter(index_frames(n)), n, fps, np.zeros(int(16000 * n / fps), np.float32), 16000)
    rec = {"id": "sidx", "item": "c01", "file": "clips/sidx.mp4", "duration_s": n / fps, "frames": n, "fps": fps,
           "sha256": sha256_path(path), "bytes": path.stat().st_size}
    (root / "manifest.json").write_text(json.dumps({
        "format": "facestudy.manifest", "schema_version": 1, "study_id": "timing", "stimulus_set": "timing",
        "stimuli": [rec], "groups": [{"group": 1, "stimuli": ["sidx"]}], "practice": None, "instructions": "",
        "consent": "", "session": {"phases": ["first"], "break_every": 0, "mark_key": "Space"}}))
    return read_manifest(root)


def image_array(img) -> np.ndarray:
    """A QImage as (height, width, 3) uint8."""
    from PyQt6.QtGui import QImage

    img = img.convertToFormat(QImage.Format.Format_RGB888)
    ptr = img.constBits()
    ptr.setsize(img.height() * img.bytesPerLine())
    arr = np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine())
    return arr[:, :img.width() * 3].reshape(img.height(), img.width(), 3).copy()


def measure(manifest, log_dir, *, every: int = 4, timeout_s: float = 60.0) -> dict[str, np.ndarray]:
    """Play the timing clip in a first viewing, posting a Space press or release whenever a frame
    whose index is a multiple of ``every`` arrives; return, per mark, the frame index named by the
    logged media time minus the index shown on screen when the event was handled (0: exact; +-1:
    one frame period), as ``"logged"``, and for comparison the same for ``QMediaPlayer.position()``
    read at that moment, as ``"position"``."""
    from PyQt6.QtCore import QEvent, QEventLoop, Qt, QTimer
    from PyQt6.QtGui import QKeyEvent
    from PyQt6.QtWidgets import QApplication

    from .app import StudyWindow
    from .log import read_log

    app = QApplication.instance() or QApplication([])
    w = StudyWindow(manifest, log_dir)
    w.show()
    w.start_session("T001", 1, 1)
    shown: dict[int, int] = {}
    position: dict[int, int] = {}
    last: dict = {}
    n = manifest.stimuli[0].frames
    targets = set(range(20, n - 20, every))
    original = w._mark

    def spy(event, media_us=None, **data):
        if media_us is None:  # a key event: note the frame on screen, by its pixels
            shown[w.log._seq] = read_index(image_array(last["frame"].toImage()))
            position[w.log._seq] = int(round(w.player.position() / 1000 * manifest.stimuli[0].fps))
        original(event, media_us, **data)

    def on_frame(frame):
        if not frame.isValid():
            return
        last["frame"] = frame
        idx = int(round(frame.startTime() * manifest.stimuli[0].fps / 1e6))
        if w.state == "first" and idx in targets:
            targets.discard(idx)
            kind = QEvent.Type.KeyRelease if w.held else QEvent.Type.KeyPress
            QApplication.postEvent(w, QKeyEvent(kind, Qt.Key.Key_Space, Qt.KeyboardModifier.NoModifier))

    w._mark = spy
    w.clip.video.videoSink().videoFrameChanged.connect(on_frame)
    for k in (Qt.Key.Key_Y, Qt.Key.Key_Return):  # consent, instructions: the clip plays
        QApplication.sendEvent(w, QKeyEvent(QEvent.Type.KeyPress, k, Qt.KeyboardModifier.NoModifier))
    loop = QEventLoop()
    poll = QTimer()
    poll.timeout.connect(lambda: loop.quit() if w.state == "end" else None)
    poll.start(50)
    QTimer.singleShot(int(timeout_s * 1000), loop.quit)
    loop.exec()
    poll.stop()
    fps = manifest.stimuli[0].fps
    recs = [r for r in read_log(w.log.path).records
            if r["event"] in ("mark_press", "mark_release") and r["seq"] in shown]
    w.close()
    return {"logged": np.array([round(r["media_time_us"] * fps / 1e6) - shown[r["seq"]] for r in recs], int),
            "position": np.array([position[r["seq"]] - shown[r["seq"]] for r in recs], int)}
