"""A simulated participant in a real browser: headless Chromium (Selenium with chromedriver) going
through the participant page with real key events, for the tests, the timing bench and the demo.

It passes the audio check, agrees to the consent, reads the instructions, and follows an input
plan (:mod:`study_app.desktop.simulated`'s format): in a first viewing it holds the mark key from the first
frame at or after each planned start to the first frame at or after the planned end (it waits for
the frame with ``requestVideoFrameCallback``, then sends the key through the browser's input
pipeline); in a repeated viewing it sets the stretches the plan marks ``live`` while the clip
plays (it seeks to just before one, lets it play and presses ``[`` on the frame at its start and
``]`` on the frame at its end), then pauses, and for each other stretch seeks to its start,
presses ``[``, seeks to its end, presses ``]`` (edges placed while paused), then confirms with
Enter. Stimuli or phases the plan leaves out are watched without marking. A judged test's trial
(every type whose step is ``trial``, :data:`conventions.paradigms.STEPS`) is watched to its end
and answered as ``answers`` says (per test type: the keys to press, or ``click`` to press the
buttons with the pointer; default: A, the fourth category or three steps right on the slider, C
with confidence 3). Each screen is recognised by the page's ``document.body.dataset.screen`` and ``screenNo``.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass, field

log = logging.getLogger("study_app.online.browser")

CHROMIUM_ARGS = ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,900",
                 "--autoplay-policy=no-user-gesture-required", "--disable-gpu")

WAIT_MEDIA = """
const [target, done] = arguments;
const v = document.getElementById('video');
const step = () => v.requestVideoFrameCallback((now, meta) => {
  if (meta.mediaTime >= target - 1e-6 || v.ended) done(meta.mediaTime); else step();
});
if (v.ended) done(v.currentTime); else step();
"""


def chromium(headless_args=CHROMIUM_ARGS):
    """A Selenium driver of the system's Chromium (Debian: chromium, chromium-driver)."""
    from selenium import webdriver

    options = webdriver.ChromeOptions()
    for a in headless_args:
        options.add_argument(a)
    binary = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if binary:
        options.binary_location = binary
    driver_path = shutil.which("chromedriver")
    service = webdriver.ChromeService(driver_path) if driver_path else webdriver.ChromeService()
    driver = webdriver.Chrome(service=service, options=options)
    driver.set_script_timeout(120)
    return driver


@dataclass
class BrowserParticipant:
    """Drives one session in ``driver`` from the page at ``url`` (module docstring)."""

    driver: object
    url: str
    plan: dict = field(default_factory=dict)  # marks: {stimulus id: {phase: [[start_s, end_s], ...]}}
    live: dict = field(default_factory=dict)  # {stimulus id: [bool per repeated stretch]}: set while playing
    mark_key: str = " "
    timeout_s: float = 120.0
    seen: list = field(default_factory=list)  # (screen, clip) in the order shown
    sent: list = field(default_factory=list)  # (clip, event, media time (s) of the frame waited for) per key
    completion: str | None = None
    answers: dict = field(default_factory=dict)  # test type -> "keys" (default) or "click" (module docstring)
    planned_answers: dict = field(default_factory=dict)  # an input plan's answers: {test: {clip: answer}}
    on_answer: object = None  # called with the test type just before each judged answer (screenshots)
    _last: str = "0"

    def state(self) -> dict:
        return self.driver.execute_script(
            "const d = document.body.dataset; return {screen: d.screen || '', no: d.screenNo || '0', "
            "clip: d.clip || '', text: (document.getElementById('text') || {}).textContent || ''};")

    def next_screen(self) -> dict:
        end = time.monotonic() + self.timeout_s
        while time.monotonic() < end:
            s = self.state()
            if s["no"] != self._last:
                self._last = s["no"]
                self.seen.append((s["screen"], s["clip"] or None))
                return s
            time.sleep(0.02)
        raise TimeoutError(f"the page showed no new screen within {self.timeout_s:g} s (last: {self.seen[-1:]})")

    def keys(self, *keys: str) -> None:
        from selenium.webdriver.common.action_chains import ActionChains

        chain = ActionChains(self.driver)
        for k in keys:
            chain.send_keys(k)
        chain.perform()

    def open(self) -> None:
        self.driver.get(self.url)

    def run(self, *, stop_at: int | None = None, open_page: bool = True) -> list:
        """Go through the session until its end screen, or return when the ``stop_at``-th screen
        appears (without acting on it); the screens seen. ``open_page=False`` goes on in the page
        as it is (after a stop)."""
        from selenium.webdriver.common.keys import Keys

        if open_page:
            self.open()
        while True:
            s = self.next_screen()
            kind = s["screen"]
            if stop_at is not None and len(self.seen) >= stop_at:
                return self.seen
            if kind == "audio":
                self.keys(Keys.RETURN)
            elif kind == "audio-heard" or kind == "consent":
                self.keys("y")
            elif kind in ("instructions", "continue", "break"):
                self.keys(Keys.RETURN)
            elif kind == "test_intro":
                self.keys(Keys.RETURN)
            elif kind == "trial":
                self.judged_trial()
            elif kind == "screen":
                self.mushra_screen()
            elif kind == "first":
                self.first_viewing(s["clip"])
            elif kind == "repeated":
                self.repeated_viewing(s["clip"])
            elif kind == "end":
                self.completion = s["text"].rsplit(":", 1)[-1].strip()
                return self.seen
            elif kind in ("ended", "refused", "closed"):
                return self.seen

    def _answerable(self) -> None:
        end = time.monotonic() + self.timeout_s
        while self.driver.execute_script("return document.body.dataset.answerable || ''") != "true":
            if time.monotonic() > end:
                raise TimeoutError("the trial offered no answer")
            time.sleep(0.02)

    def _buttons(self) -> list:
        from selenium.webdriver.common.by import By

        return self.driver.find_elements(By.CSS_SELECTOR, "#answer-buttons button")

    def judged_trial(self) -> None:
        """Watch the trial's clip to its end and answer (module docstring)."""
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys

        self._answerable()
        if self.on_answer is not None:
            self.on_answer(self._kind())
        slider = self.driver.find_element(By.ID, "slider")
        click = self.answers.get(self._kind(), "keys") == "click"
        planned = self._planned()
        if planned is not None:
            return self._planned_keys(planned, slider.is_displayed())
        if slider.is_displayed():
            if click:  # the pointer on the slider three quarters along, then the Submit button
                ActionChains(self.driver).move_to_element_with_offset(slider, slider.size["width"] // 4, 0) \
                    .click().perform()
                self.driver.find_element(By.ID, "submit").click()
            else:
                self.keys(Keys.ARROW_RIGHT, Keys.ARROW_RIGHT, Keys.ARROW_RIGHT, "s")
            return
        from study_app.protocol.paradigms import PLUGINS

        buttons = self._buttons()
        choice = PLUGINS[self._kind()].DEFAULT_BUTTON  # the fourth category; A; C
        if click:
            buttons[choice].click()
        else:
            self.keys(buttons[choice].text.split(":", 1)[0].lower())
        time.sleep(0.1)
        if self.driver.execute_script("return document.body.dataset.answerable || ''") == "true":
            confidence = self._buttons()  # a confidence asked after the answer: 3
            (confidence[2].click() if click else self.keys("3"))

    def mushra_screen(self) -> None:
        """Each sample played to its end (its digit), its slider moved with Up/Down to the plan's
        score (or, with ``answers["mushra"] == "click"``, clicked at three quarters), then S."""
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By
        from selenium.webdriver.common.keys import Keys

        test, n = self.driver.execute_script(
            "return [document.body.dataset.test, document.querySelectorAll('#mushra input').length]")
        samples = self.driver.execute_script("return window.__mushraSamples || []")
        planned = self.planned_answers.get(test, {})
        for k in range(1, n + 1):
            left = int(self.driver.execute_script("return document.body.dataset.left"))
            self.keys(str(k))
            end = time.monotonic() + self.timeout_s
            while int(self.driver.execute_script("return document.body.dataset.left")) >= left:
                if time.monotonic() > end:
                    raise TimeoutError(f"MUSHRA sample {k} did not play to its end")
                time.sleep(0.05)
            score = planned.get(samples[k - 1]) if k - 1 < len(samples) else None
            if self.answers.get("mushra") == "click" and score is None:
                slider = self.driver.find_elements(By.CSS_SELECTOR, "#mushra input")[k - 1]
                ActionChains(self.driver).move_to_element_with_offset(slider, slider.size["width"] // 4, 0) \
                    .click().perform()
                continue
            score = 60 if score is None else int(score)
            steps = score - 50
            self.keys(*([Keys.ARROW_UP if steps > 0 else Keys.ARROW_DOWN] * abs(steps)
                        or [Keys.ARROW_UP, Keys.ARROW_DOWN]))
        if self.on_answer is not None:
            self.on_answer("mushra")
        self.keys("s")

    def _planned(self):
        d = self.driver.execute_script("return [document.body.dataset.test || '', document.body.dataset.clip || '']")
        return self.planned_answers.get(d[0], {}).get(d[1])

    def _planned_keys(self, answer, slider: bool) -> None:
        """The plan's answer, with the keys a participant would press (module docstring)."""
        from selenium.webdriver.common.keys import Keys

        from study_app.protocol.paradigms import PLUGINS

        plugin = PLUGINS[self._kind()]
        names = [{"Right": Keys.ARROW_RIGHT, "Left": Keys.ARROW_LEFT}.get(n, n.lower())
                 for n in plugin.keys_for(answer, slider)]
        if plugin.CONFIDENCE_FIELD and len(names) > 1:  # the answer, then its confidence on the next screen
            self.keys(*names[:1])
            time.sleep(0.1)
            names = names[1:]
        self.keys(*names)

    def _kind(self) -> str:
        return self.driver.execute_script("return document.body.dataset.trialType || ''")

    def wait_media(self, t: float) -> float:
        return float(self.driver.execute_async_script(WAIT_MEDIA, float(t)))

    def first_viewing(self, clip: str) -> None:
        from selenium.webdriver.common.action_chains import ActionChains

        for a, b in self.plan.get(clip, {}).get("first", []):
            self.sent.append((clip, "mark_press", self.wait_media(a)))
            ActionChains(self.driver).key_down(self.mark_key).perform()
            self.sent.append((clip, "mark_release", self.wait_media(b)))
            ActionChains(self.driver).key_up(self.mark_key).perform()

    def seek(self, t: float) -> None:
        self.driver.execute_async_script(
            "const [t, done] = arguments; const v = document.getElementById('video');"
            "v.addEventListener('seeked', () => done(v.currentTime), {once: true}); v.currentTime = t;", float(t))

    def repeated_viewing(self, clip: str) -> None:
        from selenium.webdriver.common.keys import Keys

        self.wait_media(0.0)
        stretches = self.plan.get(clip, {}).get("repeated", [])
        flags = self.live.get(clip, [False] * len(stretches))
        for (a, b), live in zip(stretches, flags, strict=True):
            if live:  # the clip is playing: seek to just before, and press on the frames at the edges
                self.seek(max(0.0, a - 0.3))
                self.sent.append((clip, "[", self.wait_media(a)))
                self.keys("[")
                self.sent.append((clip, "]", self.wait_media(b)))
                self.keys("]")
        self.keys(" ")  # pause
        self.driver.execute_async_script(
            "const done = arguments[0]; const v = document.getElementById('video');"
            "const check = () => v.paused ? done(true) : setTimeout(check, 10); check();")
        for (a, b), live in zip(stretches, flags, strict=True):
            if not live:
                self.seek(a)
                self.keys("[")
                self.seek(b)
                self.keys("]")
        self.keys(Keys.RETURN)


def simulate_online(bundle, logs, plans: list, *, timeout_s: float = 600.0) -> list[str]:
    """Serve ``bundle`` (``python -m study_app serve`` on a free port of 127.0.0.1), write one
    link per input plan (:func:`study_app.desktop.simulated.read_input_plan` files, given to the links in
    order) and run each session in headless Chromium; returns the participant codes."""
    from pathlib import Path

    from study_app.online.participants import ParticipantStore
    from study_app.online.server import ServerProcess
    from study_app.protocol.input_plan import read_input_plan

    pairs = ParticipantStore.in_logs(Path(logs)).new_tokens(len(plans))
    with ServerProcess(bundle, logs) as server:
        driver = chromium()
        try:
            for (token, code), path in zip(pairs, plans, strict=True):
                plan = read_input_plan(path)
                p = BrowserParticipant(driver, f"{server.url}/s/{token}", plan["marks"], plan.get("live", {}),
                                       timeout_s=timeout_s, planned_answers=plan.get("answers", {}))
                p.run()
                log.info("%s: a browser session following %s, %d screens", code, Path(path).name, len(p.seen))
        finally:
            driver.quit()
    return [code for _, code in pairs]
