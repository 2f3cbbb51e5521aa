"""Benchmark: a browser mark's logged media time against the frame on screen, in headless
Chromium, with the frame-indexed clip of the desktop bench (``study_app.desktop.timing``): the real
server and page, key presses and releases sent through the browser's input pipeline
(Selenium, chromedriver) at random moments of the clip, and a probe listener (added by the
bench, not part of the page) that, when each key event is handled, draws the video element into a
canvas and reads the index the frame shows, and reads ``video.currentTime``. Candidate: the time
the page logs (``requestVideoFrameCallback``: the frame presented at or before the event);
baseline: ``currentTime`` read in the handler, in the same run. Prints the share of marks within
one frame of the frame drawn, per run and over all.

    .venv/bin/python -m bench.browser_timing [--runs 5] [--marks 60]
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import tempfile
from pathlib import Path

PROBE = """
window.__probe = [];
const canvas = document.createElement('canvas');
const ctx = canvas.getContext('2d', {willReadFrequently: true});
const record = (e) => {
  if (e.code !== 'Space' || e.repeat) return;
  const v = document.getElementById('video');
  canvas.width = v.videoWidth; canvas.height = v.videoHeight;
  ctx.drawImage(v, 0, 0);
  const row = ctx.getImageData(0, Math.floor(canvas.height / 2), canvas.width, 1).data;
  const cell = canvas.width / 10;
  let index = 0;
  for (let b = 0; b < 10; b++) {
    const x = Math.floor((b + 0.5) * cell) * 4;
    if ((row[x] + row[x + 1] + row[x + 2]) / 3 > 128) index |= 1 << b;
  }
  window.__probe.push({type: e.type, drawn: index, current: v.currentTime});
};
window.addEventListener('keydown', record, true);
window.addEventListener('keyup', record, true);
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--marks", type=int, default=60, help="key events per run (presses and releases)")
    a = p.parse_args()
    import numpy as np
    from selenium.webdriver.common.action_chains import ActionChains

    from study_app.desktop.timing import FPS, write_timing_bundle
    from study_app.online.browser import BrowserParticipant, chromium
    from study_app.online.participants import ParticipantStore
    from study_app.online.server import ServerProcess
    from study_app.protocol.log import read_log

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        manifest = write_timing_bundle(tmp / "bundle", n=450)
        clip = manifest.stimuli[0]
        server = ServerProcess(tmp / "bundle", tmp / "logs").start()
        driver = chromium()
        version = driver.capabilities.get("browserVersion")
        print(f"machine: {platform.node()} ({os.cpu_count()} cores); Chromium {version} headless; "
              f"clip {clip.frames} frames at {FPS:g} fps")
        totals = {"logged": [], "currentTime": []}
        try:
            tokens = ParticipantStore.in_logs(tmp / "logs").new_tokens(a.runs)
            for k, (token, code) in enumerate(tokens):
                rng = random.Random(k)
                times = sorted(rng.uniform(0.3, clip.duration_s - 0.5) for _ in range(a.marks))
                page = BrowserParticipant(driver, f"{server.url}/s/{token}")
                page.run(stop_at=5)  # audio, heard, consent, instructions, then the clip playing
                driver.execute_script(PROBE)
                held = False
                for t in times:
                    page.wait_media(t)
                    chain = ActionChains(driver)
                    (chain.key_up(" ") if held else chain.key_down(" ")).perform()
                    held = not held
                if held:
                    ActionChains(driver).key_up(" ").perform()
                probe = driver.execute_script("return window.__probe;")
                page.run(open_page=False)
                recs = [r for p in sorted((tmp / "logs" / code).glob("*.jsonl")) for r in read_log(p).records
                        if r["event"] in ("mark_press", "mark_release") and not r["data"].get("closed_at_clip_end")]
                n = min(len(recs), len(probe))
                drawn = np.array([q["drawn"] for q in probe[:n]])
                logged = np.array([round(r["media_time_us"] * FPS / 1e6) for r in recs[:n]])
                current = np.array([int(q["current"] * FPS + 1e-6) for q in probe[:n]])
                for name, idx in (("logged", logged), ("currentTime", current)):
                    totals[name].append(idx - drawn)
                print(f"run {k + 1}: {n} key events; within one frame of the frame drawn: logged "
                      f"{np.mean(np.abs(logged - drawn) <= 1):.1%} (exact {np.mean(logged == drawn):.1%}), "
                      f"currentTime {np.mean(np.abs(current - drawn) <= 1):.1%} "
                      f"(exact {np.mean(current == drawn):.1%})")
        finally:
            driver.quit()
            server.stop()
    for name in ("logged", "currentTime"):
        e = np.concatenate(totals[name])
        share = np.mean(np.abs(e) <= 1)
        print(f"{name}: {len(e)} events over {a.runs} runs, within one frame {share:.1%}, exact {np.mean(e == 0):.1%}, "
              f"error (frames) median {np.median(e):+.0f}, range {e.min():+d} to {e.max():+d}")
    lo, cu = (np.mean(np.abs(np.concatenate(totals[n])) <= 1) for n in ("logged", "currentTime"))
    print(f"ratio of marks within one frame, logged / currentTime: {lo / max(cu, 1e-9):.2f}")


if __name__ == "__main__":
    main()
