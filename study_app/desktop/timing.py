"""Mark-timing harness: how well a mark's logged media time matches the frame on screen.

:func:`index_frames` makes frames that show their own index as a row of black and white squares
(robust to video coding); :func:`read_index` reads it back from a decoded or displayed image.
:func:`measure` plays such a clip in a :class:`~study_app.desktop.app.StudyWindow`'s first viewing
through the app's driver (:mod:`study_app.desktop.driver`), posts key events when chosen frames arrive
(as a participant's key would arrive, through the event queue), and returns, per mark, the frame
index the logged ``media_time_us`` names minus the index shown by the frame on screen when the
event was handled. Used by the tests and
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
    """A one-clip bundle of ``n`` index frames (written with :mod:`stimuli.bundle.manifest`'s writers)."""
    from pathlib import Path

    from stimuli.bundle.manifest import SessionSettings, Stimulus, manifest_document, read_manifest, write_manifest
    from stimuli.rendering.encode import write_mp4

    root = Path(root)
    (root / "clips").mkdir(parents=True, exist_ok=True)
    path = root / "clips" / "sidx.mp4"
    write_mp4(path, iter(index_frames(n)), n, fps, np.zeros(int(16000 * n / fps), np.float32), 16000)
    clip = Stimulus.from_file("sidx", "c01", path, "clips/sidx.mp4", n / fps, n, fps)
    write_manifest(root, manifest_document("timing", [clip], [{"group": 1, "stimuli": ["sidx"]}],
                                           session=SessionSettings(phases=("first",), break_every=0)))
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
    from PyQt6.QtCore import QEventLoop, Qt, QTimer
    from PyQt6.QtWidgets import QApplication

    from study_app.desktop.app import StudyWindow
    from study_app.desktop.driver import Driver
    from study_app.protocol.log import read_log

    app = QApplication.instance() or QApplication([])  # noqa: F841 - kept alive while the window exists
    w = StudyWindow(manifest, log_dir, require_audio=False)
    w.show()
    d = Driver(w)
    w.start_session("T001", 1, 1)
    fps = manifest.stimuli[0].fps
    shown: dict[int, int] = {}
    position: dict[int, int] = {}
    n = manifest.stimuli[0].frames
    targets = set(range(20, n - 20, every))

    def on_record(rec: dict) -> None:  # written while the key event is handled: the frame on screen now
        if rec["event"] in ("mark_press", "mark_release") and not rec["data"].get("closed_at_clip_end"):
            shown[rec["seq"]] = read_index(image_array(d.frame_image()))
            position[rec["seq"]] = int(round(d.position_s * fps))

    def on_frame(frame) -> None:
        if not frame.isValid():
            return
        idx = int(round(frame.startTime() * fps / 1e6))
        if d.state == "first" and idx in targets:
            targets.discard(idx)
            d.key(Qt.Key.Key_Space, "release" if d.held else "press", post=True)

    d.on_record(on_record)
    d.on_frame(on_frame)
    for k in (Qt.Key.Key_Y, Qt.Key.Key_Return):  # consent, instructions: the clip plays
        d.key(k, "press")
    loop = QEventLoop()
    poll = QTimer()
    poll.timeout.connect(lambda: loop.quit() if d.state == "end" else None)
    poll.start(50)
    QTimer.singleShot(int(timeout_s * 1000), loop.quit)
    loop.exec()
    poll.stop()
    recs = [r for r in read_log(d.log_path).records
            if r["event"] in ("mark_press", "mark_release") and r["seq"] in shown]
    w.close()
    return {"logged": np.array([round(r["media_time_us"] * fps / 1e6) - shown[r["seq"]] for r in recs], int),
            "position": np.array([position[r["seq"]] - shown[r["seq"]] for r in recs], int)}
