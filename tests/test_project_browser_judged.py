"""The judged tests online: the real server (``python -m study_app serve`` on 127.0.0.1) and a
real headless Chromium on the participant page, with real key and pointer events, on the tiny real
study's judged build (tests/tiny_study.py); then the logs into ``python -m analysis report``."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import need_module, need_tool, write_links

need_module("aiohttp")
need_module("selenium")


from stimuli.bundle.key import read_key  # noqa: E402
from stimuli.bundle.manifest import read_manifest  # noqa: E402
from study_app.protocol.log import read_log  # noqa: E402

RESPONSES = ("ab_choice", "rating", "real_or_generated", "mushra_ratings")


@pytest.fixture(scope="module")
def judged_online(tmp_path_factory, judged_build):
    need_tool("chromium", "chromedriver")
    from study_app.online.browser import BrowserParticipant, chromium
    from study_app.online.server import ServerProcess

    root = tmp_path_factory.mktemp("judged-online")
    logs = root / "logs"
    links = write_links(logs, 1, root / "links.csv")
    server = ServerProcess(judged_build / "bundle", logs).start()
    driver = chromium()
    pages = {}
    try:
        for code, answers in (("W0001", {"ab": "keys", "rating": "click", "real_or_generated": "click"}),):
            pages[code] = BrowserParticipant(driver, links[code].replace("http://127.0.0.1:0", server.url),
                                             answers=answers)
            pages[code].run()
        driver.get(server.url + "/")  # leave the page before the shot of a trial below
    finally:
        driver.quit()
        server.stop()
    return root, logs, pages


def _answers(logs, code):
    [path] = sorted((logs / code).glob("*.jsonl"))
    return [r for r in read_log(path).records if r["event"] in RESPONSES], read_log(path).records


def test_each_judged_test_runs_on_the_page_with_keys_and_pointer(judged_online, judged_build):
    root, logs, pages = judged_online
    manifest = read_manifest(judged_build / "bundle")
    key = read_key(judged_build / "key")
    code = "W0001"  # A/B by the keys; the slider and real-or-generated (with its confidence) by the pointer
    answers, records = _answers(logs, code)
    assert records[-1]["event"] == "session_end" and records[-1]["data"]["reason"] == "completed"
    assert [r["event"] for r in answers] == ["ab_choice"] * 2 + ["rating"] * 4 + ["real_or_generated"] * 4 + [
        "mushra_ratings"] * 2
    assert pages[code].completion
    screens = [s for s, _ in pages[code].seen]
    assert screens.count("test_intro") == 4 and screens.count("trial") == 10 and screens.count("screen") == 2
    for r in answers[10:]:  # MUSHRA by the keys: each sample played, then Up ten times from the middle
        assert r["data"]["scores"] == [60, 60] and len(set(r["data"]["stimuli"])) == 2
    answers = answers[:10]
    for r in answers:  # the server filled in what the page does not say: test, trial, stimuli, plays
        spec = manifest.tests[r["data"]["test"]]
        assert r["data"]["plays"] == 1 and r["data"]["rt_ms"] >= 0 and "client_ms" not in r["data"]
        assert r["clip"] in {c.clip for c in spec.clips}
    assert {r["data"]["choice"] for r in answers[:2]} == {"a"}  # the key A
    assert {r["data"]["answer"] for r in answers[6:]} == {"captured"}  # the first button
    scores = [r["data"]["score"] for r in answers[2:6]]
    assert all(70 <= s <= 80 for s in scores), scores  # the pointer three quarters along the slider
    assert {r["data"]["confidence"] for r in answers[6:]} == {3}  # the third button
    rated = sorted((key.renderings[r["data"]["stimulus"]].item, key.renderings[r["data"]["stimulus"]].condition)
                   for r in answers[2:6])
    assert rated == [("c01", "captured"), ("c01", "model"), ("c02", "captured"), ("c02", "model")]


def test_the_report_reads_every_judged_test_from_the_online_logs(judged_online, judged_build):
    root, logs, _ = judged_online
    out = root / "report"
    r = subprocess.run([sys.executable, "-m", "analysis", "report", "--key", str(judged_build / "key"), "--logs",
                        str(logs), "--pb-sims", "0", "--out", str(out), "--bootstrap", "100"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    stats = json.loads((out / "stats.json").read_text())
    tests = {t["type"]: t for t in stats["perceptual_tests"]}
    assert sorted(tests) == ["ab", "mushra", "rating", "real_or_generated"]
    [pref] = tests["ab"]["preferences"]
    assert (pref["n"], pref["wins_x"] + pref["wins_y"]) == (2, 2)  # 2 items, a preference each
    mos = {m["condition"]: m for m in tests["rating"]["mos"]}
    assert 70 <= mos["captured"]["mos"] <= 80 and mos["captured"]["participants"] == 1
    assert any("two participants" in n for n in tests["rating"]["notes"])  # no contrasts or model from one
    html = (out / "report.html").read_text()
    assert "Paired comparison" in html and "Mean opinion" in html and "Real or generated" in html
    assert "MUSHRA-style ratings" in html and "Post-screening" in html
