"""Redraw the pictures in docs/images/ from a finished demo (``bash demo.sh``), so that they show
what the code does today:

- ``app-*.png``: the participant app's screens, in a real X window on a virtual screen (Xvfb),
  one simulated session on the demo bundle (its input plan P001's, at 8x speed);
- ``online-repeated.png``: the participant page's repeated viewing in headless Chromium;
- ``report-*.png``: the report's figures for the demo's sessions (the timeline: the dialogue clip);
- ``avatars-files.png``: one frame of each kind of avatar file (``docs/make_avatar_sheet.py``);
- with ``--judged OUT`` (a build of a study with judged tests, e.g. ``tests/tiny_study.py``'s or
  ``examples/ab-study.toml``): ``app-test-*.png`` and ``online-test-*.png``, each judged test's
  answer screen in the app (offscreen Qt) and on the page (headless Chromium).

Not redrawn (made once, by hand, from the stimulus pipeline): ``stimuli-*.png``.

    .venv/bin/python docs/make_images.py [--demo demo-output]   # needs Xvfb and Chromium (setup.sh)
"""

from __future__ import annotations

import argparse
import base64
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
APP = ("app-setup", "app-consent", "app-instructions", "app-first-viewing", "app-repeated-viewing", "app-end")


def app_screens(demo: Path, tmp: Path) -> None:
    env = {**os.environ, "QT_QPA_PLATFORM": "xcb"}
    subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x800x24", sys.executable, "-m", "study_app",
                    str(demo / "study" / "bundle"), "--logs", str(tmp / "logs"), "--simulate", "X001", "--plans",
                    str(tmp / "plans"), "--rate", "8", "--screenshots", str(tmp / "shots"), "--without-audio"],
                   check=True, env=env, cwd=ROOT, timeout=900)
    for name in APP:
        shutil.copy(tmp / "shots" / f"{name}.png", IMAGES / f"{name}.png")


def online_screen(demo: Path, tmp: Path) -> None:
    from study_app.online.browser import BrowserParticipant, chromium
    from study_app.online.participants import ParticipantStore
    from study_app.online.server import ServerProcess
    from study_app.protocol.input_plan import read_input_plan

    logs = tmp / "online-logs"
    ((token, _),) = ParticipantStore.in_logs(logs).new_tokens(1)
    plan = read_input_plan(tmp / "plans" / "X001.json")["marks"]
    with ServerProcess(demo / "study" / "bundle", logs) as server:
        driver = chromium()
        try:
            page = BrowserParticipant(driver, f"{server.url}/s/{token}", plan)
            while True:
                page.run(stop_at=len(page.seen) + 1, open_page=not page.seen)
                kind, clip = page.seen[-1]
                if kind == "repeated" and not clip.startswith("p"):
                    break
                if kind == "first":
                    page.first_viewing(clip)
                elif kind == "repeated":
                    page.repeated_viewing(clip)
                else:
                    page.keys("y" if kind in ("audio-heard", "consent") else "\ue007")
            page.wait_media(0.0)
            page.keys(" ")
            for a, b in plan.get(clip, {}).get("repeated", [])[:2]:
                page.seek(a)
                page.keys("[")
                page.seek(b)
                page.keys("]")
            page.seek(6.0)
            driver.save_screenshot(str(IMAGES / "online-repeated.png"))
        finally:
            driver.quit()


def judged_screens(build: Path, tmp: Path) -> list[Path]:
    """Each judged test's answer screen, in the app and on the page (module docstring)."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PyQt6.QtCore import QCoreApplication, Qt
    from PyQt6.QtWidgets import QApplication

    from stimuli.bundle.manifest import read_manifest
    from study_app.desktop.app import StudyWindow
    from study_app.desktop.driver import Driver

    manifest = read_manifest(build / "bundle")
    app = QApplication.instance() or QApplication([])
    window = StudyWindow(manifest, tmp / "app-logs", require_audio=False)
    window.resize(1000, 760)
    window.show()
    d = Driver(window)
    d.fill_setup("P001")
    d.key(Qt.Key.Key_Return)
    d.key(Qt.Key.Key_Y)
    d.key(Qt.Key.Key_Return)
    written, shot = [], set()

    def wait(pred, what):
        import time

        end = time.monotonic() + 60
        while not pred():
            if time.monotonic() > end:
                raise SystemExit(f"the app did not reach {what}")
            QCoreApplication.processEvents()
            time.sleep(0.01)

    while d.state != "end":
        if d.state == "test_intro":
            d.key(Qt.Key.Key_Return)
            continue
        if d.state == "mushra":
            step = window.step
            for k in range(1, len(step.step.shown) + 1):
                d.key(getattr(Qt.Key, f"Key_{k}"))
                wait(lambda k=k, s=step: s.playing is None and s.step.shown[k - 1] in s.ended, "a sample's end")
                for _ in range(10 * k):
                    d.key(Qt.Key.Key_Up)
            if "mushra" not in shot:
                shot.add("mushra")
                written.append(d.screenshot(IMAGES / "app-test-mushra.png"))
            d.key(Qt.Key.Key_S)
            continue
        wait(lambda: getattr(window.step, "answerable", False), "a trial's answer")
        kind = window.step.step.type
        if kind == "rating":
            for _ in range(20):
                d.key(Qt.Key.Key_Right)
        if kind not in shot:
            shot.add(kind)
            written.append(d.screenshot(IMAGES / f"app-test-{kind}.png"))
        keys = {"ab": [Qt.Key.Key_A], "rating": [Qt.Key.Key_S], "real_or_generated": [Qt.Key.Key_G, Qt.Key.Key_4]}
        for k in keys[kind]:
            d.key(k)
    window.close()
    app.processEvents()
    written += online_judged(build, tmp)
    return written


def online_judged(build: Path, tmp: Path) -> list[Path]:
    from study_app.online.browser import BrowserParticipant, chromium
    from study_app.online.participants import ParticipantStore
    from study_app.online.server import ServerProcess

    logs = tmp / "online-logs"
    [(token, _code)] = ParticipantStore.in_logs(logs).new_tokens(1)
    server = ServerProcess(build / "bundle", logs).start()
    driver = chromium()
    written = []
    try:
        page = BrowserParticipant(driver, f"{server.url}/s/{token}")
        shot = set()

        def answering(kind):  # each test's screen, the first time it is about to be answered
            if kind not in shot:
                shot.add(kind)
                path = IMAGES / f"online-test-{kind}.png"
                driver.save_screenshot(str(path))
                written.append(path)

        page.on_answer = answering
        page.run()
    finally:
        driver.quit()
        server.stop()
    return written


def report_figures(demo: Path) -> None:
    from analysis.report.page import figures_of
    from analysis.results import ReportSettings, analyse

    results = analyse(demo / "study" / "key", [demo / "sessions"], ReportSettings(n_boot=200, include_silent=True))
    items = [e for e in results.key.entries.values() if not e.practice]
    dialogue = next((e.item for e in items if any(s["speaker"] != "avatar" for s in e.raw.get("segments", []))),
                    items[0].item)
    for fid, _, png in figures_of(results):
        name = "timeline" if fid == f"timeline-{dialogue}" else fid
        if not fid.startswith("timeline-") or name == "timeline":
            (IMAGES / f"report-{name}.png").write_bytes(base64.b64decode(png))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--demo", type=Path, default=ROOT / "demo-output", help="a finished demo (bash demo.sh)")
    p.add_argument("--judged", type=Path, metavar="OUT", help="only the judged tests' screens, from this build")
    a = p.parse_args()
    if a.judged is not None:
        with tempfile.TemporaryDirectory() as tmp:
            print("drawn:", ", ".join(x.name for x in judged_screens(a.judged, Path(tmp))))
        return
    if not (a.demo / "study" / "bundle" / "manifest.json").is_file():
        raise SystemExit(f"{a.demo}: no demo here; run bash demo.sh first")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        subprocess.run([sys.executable, "-m", "analysis", "simulate", "--plans", "--key", str(a.demo / "study" / "key"),
                        "--bundle", str(a.demo / "study" / "bundle"), "--participants", "1", "--prefix", "X",
                        "--seed", "1", "--hit-prob", "0.6", "--out", str(tmp / "plans")], check=True, cwd=ROOT)
        app_screens(a.demo, tmp)
        online_screen(a.demo, tmp)
    report_figures(a.demo)
    subprocess.run([sys.executable, str(ROOT / "docs" / "make_avatar_sheet.py")], check=True, cwd=ROOT)
    print("redrawn:", ", ".join(sorted(p.name for p in IMAGES.glob("*.png") if not p.name.startswith("stimuli-"))))


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
