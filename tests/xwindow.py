"""The participant app in a real X window on a virtual screen (Xvfb), driven by real key events
(xdotool), as an operator and a participant would use it: for the ethics tests (consent)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from study_app.protocol.log import read_log


class XScreen:
    """An Xvfb display; :meth:`start_app` runs ``python -m study_app`` on it."""

    def __init__(self):
        # Xvfb picks a free display and writes its number to the pipe (-displayfd): parallel test
        # workers never share one
        read, write = os.pipe()
        self.proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24", "-nolisten",
                                      "tcp"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(write,))
        os.close(write)
        with os.fdopen(read) as f:
            number = f.readline().strip()
        if not number.isdigit():
            self.proc.kill()
            raise RuntimeError("Xvfb did not start (it named no display)")
        self.display = f":{number}"
        self.env = {**os.environ, "DISPLAY": self.display, "QT_QPA_PLATFORM": "xcb"}
        deadline = time.monotonic() + 20
        while subprocess.run(["xdotool", "getmouselocation"], env=self.env, capture_output=True).returncode:
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError(f"Xvfb did not start on {self.display}")
            time.sleep(0.1)
        self.app = None

    def xdo(self, *args) -> str:
        out = subprocess.run(["xdotool", *map(str, args)], env=self.env, capture_output=True, text=True, timeout=30)
        return out.stdout.strip()

    def start_app(self, bundle: Path, logs: Path) -> None:
        """Start the app and click into its window (there is no window manager to give it focus)."""
        self.app = subprocess.Popen([sys.executable, "-m", "study_app", str(bundle), "--logs", str(logs),
                                     "--without-audio"], env=self.env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.PIPE, text=True)
        window = self.xdo("search", "--sync", "--name", "Study session").splitlines()[0]
        self.xdo("mousemove", "--window", window, 640, 400)
        self.xdo("click", 1)
        time.sleep(0.3)

    def type(self, text: str) -> None:
        self.xdo("type", "--delay", 30, text)

    def key(self, *names: str) -> None:
        for name in names:
            self.xdo("key", name)
            time.sleep(0.25)

    def kill_app(self) -> None:
        """kill -9: no chance to write anything more."""
        if self.app is not None and self.app.poll() is None:
            self.app.send_signal(signal.SIGKILL)
            self.app.wait(timeout=10)
        self.app = None

    def close(self) -> None:
        self.kill_app()
        self.proc.terminate()
        self.proc.wait(timeout=10)


def wait_for(predicate, timeout: float = 30.0, what: str = "the condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def events(path: Path) -> list[str]:
    return [r["event"] for r in read_log(path).records]


def newest_log(logs: Path, code: str, after: set[Path] = frozenset()) -> Path | None:
    files = sorted(set((logs / code).glob("*.jsonl")) - set(after)) if (logs / code).is_dir() else []
    return files[-1] if files else None
