"""The participant page in a real headless Chromium (Selenium), served by the real server
process, driven with real key and pointer events: the consent rule (no clip before an accepted
consent; keys that would start a clip do nothing; a decline ends the session and a new visit
asks again), pointer marks in the first viewing, timeline edits with the pointer, and the
currentTime fallback of a browser without requestVideoFrameCallback."""

from __future__ import annotations

import time

import pytest
from conftest import need_module, need_tool

need_module("aiohttp")
need_module("selenium")

from tiny_bundle import make_bundle  # noqa: E402

from study_app.protocol.log import read_log  # noqa: E402


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    need_tool("chromium", "chromedriver")
    from study_app.online.browser import chromium
    from study_app.online.server import ServerProcess

    root = tmp_path_factory.mktemp("page")
    manifest = make_bundle(root / "bundle", seconds=(2.0, 2.0), practice=2.0)
    with ServerProcess(root / "bundle", root / "logs") as server:
        driver = chromium()
        yield root, manifest, server.url, driver
        driver.quit()


def _new_participant(root):
    """A link written while the server runs (the store is shared through its file lock)."""
    from study_app.online.participants import ParticipantStore

    (token, code), = ParticipantStore.in_logs(root / "logs").new_tokens(1)
    return token, code


def _events(root, code):
    return [[r["event"] for r in read_log(p).records] for p in sorted((root / "logs" / code).glob("*.jsonl"))]


def test_no_clip_before_consent_and_a_decline_ends_the_session(served):
    from selenium.webdriver.common.keys import Keys

    from study_app.online.browser import BrowserParticipant

    root, manifest, url, driver = served
    token, code = _new_participant(root)
    page = BrowserParticipant(driver, f"{url}/s/{token}")
    page.run(stop_at=3)  # audio, heard, then the consent screen
    assert page.seen[-1][0] == "consent"
    page.keys(Keys.RETURN, " ", " ", Keys.ENTER)  # the keys that go on elsewhere: nothing may happen
    time.sleep(0.8)
    assert page.state()["screen"] == "consent"
    assert driver.execute_script("return document.getElementById('video').getAttribute('src')") is None
    assert _events(root, code) == [["session_start"]]
    page.keys("n")
    page.next_screen()
    assert page.state()["screen"] == "ended"
    time.sleep(0.5)
    assert _events(root, code) == [["session_start", "consent", "session_end"]]
    log = sorted((root / "logs" / code).glob("*.jsonl"))[0]
    assert read_log(log).records[1]["data"]["accepted"] is False
    # a later visit asks again
    page2 = BrowserParticipant(driver, f"{url}/s/{token}")
    page2.run(stop_at=3)
    assert page2.seen[-1][0] == "consent"
    page2.keys("y")
    page2.next_screen()
    time.sleep(0.5)
    assert _events(root, code)[1] == ["session_start", "consent"]


def test_pointer_marks_and_timeline_edits_with_the_pointer(served):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    from study_app.online.browser import BrowserParticipant

    root, manifest, url, driver = served
    token, code = _new_participant(root)
    page = BrowserParticipant(driver, f"{url}/s/{token}")
    page.run(stop_at=5)  # audio, heard, consent, instructions, the practice's first viewing
    assert page.seen[-1][0] == "first"
    stage = driver.find_element(By.ID, "stage")
    ActionChains(driver, duration=0).move_to_element(stage).perform()
    page.wait_media(0.3)
    ActionChains(driver, duration=0).click_and_hold().perform()
    page.wait_media(0.9)
    ActionChains(driver, duration=0).release().perform()
    s = page.next_screen()
    assert s["screen"] == "repeated"
    page.wait_media(0.0)
    page.keys(" ")  # pause
    track = driver.find_element(By.ID, "track")
    w = track.size["width"]
    # drag from 25% to 50% of the bar: one stretch of the 2 s clip, about [0.5, 1.0] s
    ActionChains(driver, duration=0).move_to_element_with_offset(track, int(-w / 4), 0).click_and_hold() \
        .move_to_element_with_offset(track, 0, 0).release().perform()
    time.sleep(0.3)
    assert len(driver.find_elements(By.CSS_SELECTOR, "#track .interval")) == 1
    page.keys("\ue006")  # Return: confirm
    page.next_screen()
    time.sleep(0.5)
    recs = [r for p in sorted((root / "logs" / code).glob("*.jsonl")) for r in read_log(p).records]
    press, release = [r for r in recs if r["event"] in ("mark_press", "mark_release")]
    assert press["data"]["input"] == release["data"]["input"] == "pointer"
    assert 0.29 <= press["media_time_us"] / 1e6 <= 0.4 and 0.89 <= release["media_time_us"] / 1e6 <= 1.0
    final = next(r for r in recs if r["event"] == "intervals_final")["data"]
    (a, b), = final["intervals_us"]
    assert a / 1e6 == pytest.approx(0.5, abs=0.05) and b / 1e6 == pytest.approx(1.0, abs=0.05)
    assert final["edges_live"] == [[False, False]]  # placed with the pointer while paused


def test_without_frame_callbacks_marks_fall_back_to_current_time(served):
    """A browser without requestVideoFrameCallback (removed here before the page loads): marks
    take video.currentTime in the handler, and the log says so."""
    from selenium.webdriver.common.action_chains import ActionChains

    from study_app.online.browser import BrowserParticipant, chromium

    root, manifest, url, _ = served
    driver = chromium()
    try:
        driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument",
                               {"source": "delete HTMLVideoElement.prototype.requestVideoFrameCallback;"})
        token, code = _new_participant(root)
        page = BrowserParticipant(driver, f"{url}/s/{token}")
        page.run(stop_at=5)  # audio, heard, consent, instructions, the practice's first viewing
        assert page.seen[-1][0] == "first"
        time.sleep(0.5)
        ActionChains(driver).key_down(" ").perform()
        time.sleep(0.5)
        ActionChains(driver).key_up(" ").perform()
        page.next_screen()  # the repeated viewing: the first one has ended
    finally:
        driver.quit()
    recs = [r for p in sorted((root / "logs" / code).glob("*.jsonl")) for r in read_log(p).records]
    assert recs[0]["data"]["versions"]["frame_callback"] is False
    press, release = [r for r in recs if r["event"] in ("mark_press", "mark_release")]
    assert press["data"]["timing"] == release["data"]["timing"] == "currentTime"
    assert 0.2 < press["media_time_us"] / 1e6 < release["media_time_us"] / 1e6 < 2.0
    assert release["media_time_us"] - press["media_time_us"] == pytest.approx(500_000, abs=150_000)


def _white_outside_stage(driver) -> tuple[int, object]:
    """(pure white pixels on screen outside the video, the screenshot): the page is grey (#f4f4f4)
    and its buttons white, so white outside the video is a button (or the text screen's box)."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB"))
    r = driver.execute_script("const r = document.getElementById('stage').getBoundingClientRect(); "
                              "return [r.left, r.top, r.right, r.bottom, window.devicePixelRatio];")
    x0, y0, x1, y1 = (int(round(v * r[4])) for v in r[:4])
    white = np.all(img == 255, axis=2)
    white[max(y0, 0):y1, max(x0, 0):x1] = False
    return int(white.sum()), img


def test_the_first_viewing_shows_no_editing_controls_on_screen(served, tmp_path):
    """Looked at as a participant sees it: a screenshot of the first viewing has no buttons (the
    repeated viewing's seven editing buttons were on screen, and dead, during every first viewing);
    the repeated viewing's screenshot has them. The consent screen asks its question once."""
    from PIL import Image

    from study_app.online.browser import BrowserParticipant

    root, manifest, url, driver = served
    token, _ = _new_participant(root)
    page = BrowserParticipant(driver, f"{url}/s/{token}")
    page.run(stop_at=3)
    assert page.seen[-1][0] == "consent"
    text = driver.execute_script("return document.getElementById('text').textContent")
    assert text == manifest.consent.strip() and "Do you agree" not in text  # the study's own question, once
    page.keys("y")
    page.next_screen()  # instructions
    page.keys("\ue007")
    assert page.next_screen()["screen"] == "first"
    page.wait_media(0.5)
    white, img = _white_outside_stage(driver)
    Image.fromarray(img).save(tmp_path / "first.png")
    assert white == 0, f"{white} white pixels (buttons) outside the video in the first viewing ({tmp_path})"
    assert driver.execute_script("return getComputedStyle(document.getElementById('controls')).display") == "none"
    assert page.next_screen()["screen"] == "repeated"
    page.wait_media(0.2)
    white, img = _white_outside_stage(driver)
    assert white > 2000, "the repeated viewing's buttons are not on screen"  # the check can see buttons
    page.keys(" ", "\ue007")


def test_two_tabs_on_one_link_give_one_session_and_one_log(served):
    """The same link opened in two tabs at once: both get the same start (one log file); the tab
    that answers first owns it, the other shows that the session is open in another window."""
    from study_app.online.browser import BrowserParticipant

    root, manifest, url, driver = served
    token, code = _new_participant(root)
    first_tab = driver.current_window_handle
    a = BrowserParticipant(driver, f"{url}/s/{token}")
    a.run(stop_at=3)  # at the consent screen
    driver.switch_to.new_window("tab")
    b = BrowserParticipant(driver, f"{url}/s/{token}")
    b.run(stop_at=3)
    assert a.seen[-1][0] == b.seen[-1][0] == "consent"
    assert len(list((root / "logs" / code).glob("*.jsonl"))) == 1  # the second start was the same start
    b.keys("y")
    assert b.next_screen()["screen"] == "instructions"
    driver.switch_to.window(first_tab)
    a.keys("y")
    s = a.next_screen()
    assert s["screen"] == "closed" and "opened in another window" in s["text"]
    (log,) = (root / "logs" / code).glob("*.jsonl")
    assert [r["event"] for r in read_log(log).records] == ["session_start", "consent"]
    driver.switch_to.window(first_tab)
    for handle in driver.window_handles:
        if handle != first_tab:
            driver.switch_to.window(handle)
            driver.close()
    driver.switch_to.window(first_tab)


def test_a_plan_sets_some_repeated_stretches_while_the_clip_plays(served):
    """A simulated participant as real ones behave: the plan's live stretch is marked while the
    clip plays ([ and ] on the frames at its edges), the other placed while paused; the log says
    which (edges_live) and puts both where the plan does."""
    from study_app.online.browser import BrowserParticipant

    root, manifest, url, driver = served
    token, code = _new_participant(root)
    ids = [s.id for s in manifest.stimuli] + ([manifest.practice.id] if manifest.practice else [])
    plan = {sid: {"repeated": [[0.5, 1.1], [1.4, 1.8]]} for sid in ids}
    page = BrowserParticipant(driver, f"{url}/s/{token}", plan, {sid: [True, False] for sid in ids})
    page.run()
    recs = [r for p in sorted((root / "logs" / code).glob("*.jsonl")) for r in read_log(p).records]
    finals = [r["data"] for r in recs if r["event"] == "intervals_final"]
    assert len(finals) >= 2
    for f in finals:
        assert f["edges_live"] == [[True, True], [False, False]]
        (a, b), (c, d) = (tuple(x / 1e6 for x in iv) for iv in f["intervals_us"])
        # live: the key comes on the frame at (within a frame of) the planned time, or a frame or two
        # later; paused: seeked to exactly
        assert 0.45 <= a <= 0.62 and 1.05 <= b <= 1.22, (a, b)
        assert c == pytest.approx(1.4, abs=0.02) and d == pytest.approx(1.8, abs=0.02)
