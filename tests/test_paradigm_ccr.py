"""The proof that a new test type is one plugin per layer (issue 37): comparison category rating
(CCR, ITU-T P.800 Annex E) was added as conventions/paradigms/ccr.py, stimuli/paradigms/ccr.py,
study_app/protocol/paradigms/ccr.py, study_app/online/web/paradigms/ccr.js and analysis/judged/paradigms/ccr.py, each
registered once. Here it runs end to end on the tiny real study: built, answered in the app under
Xvfb with real keys, on the page in headless Chromium, by simulated judges of known qualities, and
reported; its analysis is checked against numbers worked out by hand and against known
parameters."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from conftest import need_module, need_tool, write_links

from conventions.paradigms import record_problems
from stimuli.bundle.key import read_key
from stimuli.bundle.manifest import read_manifest
from study_app.protocol.log import read_log

CCR_TEST = '[[tests]]\ntype = "ccr"\nmax_plays = 2\n'


@pytest.fixture(scope="module")
def ccr_build(tmp_path_factory, data_dir):
    """The tiny study (2 items of 2 s, one condition: model) with a CCR test alone, built."""
    from tiny_study import judged_study_text, write_study

    from stimuli.build import build

    root = tmp_path_factory.mktemp("ccr-build")
    build(write_study(root, judged_study_text(CCR_TEST)), root / "out", progress=False, previews=False)
    return root / "out"


def test_the_build_makes_both_orders_of_every_pair_one_after_the_other(ccr_build):
    manifest = read_manifest(ccr_build / "bundle")
    key = read_key(ccr_build / "key")
    [spec] = manifest.tests
    assert spec.type == "ccr" and set(spec.as_record()["params"]) == {"question", "labels", "max_plays"}
    assert len(spec.slots) == 2 and len(spec.clips) == 4  # 2 items x both orders of the one pair
    layouts = {p["id"]: p["layout"] for p in json.loads((ccr_build / "key" / "key.json").read_text())["pairs"]}
    for c in spec.clips:
        a, b = key.renderings[c.stimulus_a], key.renderings[c.stimulus_b]
        assert a.item == b.item == c.item and {a.condition, b.condition} == {"captured", "model"}
        assert layouts[c.clip] == "sequential"  # one after the other: 2 s, the gap, 2 s
        assert manifest.stimulus(c.clip).duration_s == pytest.approx(5.0)
        assert c.stimulus_a not in {x.id for x in manifest.stimuli}  # only the pair videos are bundled
    orders = {(c.item, key.renderings[c.stimulus_a].condition) for c in spec.clips}
    assert orders == {("c01", "captured"), ("c01", "model"), ("c02", "captured"), ("c02", "model")}
    text = (ccr_build / "bundle" / "manifest.json").read_text()
    assert "captured" not in text and "model" not in text  # slots and ids name no condition


def _wait(logs, code, after, event, what):
    from xwindow import newest_log, wait_for

    def found():
        path = newest_log(logs, code)
        recs = read_log(path).records if path else []
        return next((r for r in recs[after:] if r["event"] == event), None)

    return wait_for(found, timeout=40, what=what)


def test_ccr_runs_in_the_app_with_real_keys(xscreen, ccr_build, tmp_path):
    """Keys 1-7 give -3 .. +3 once the pair has played to its end; a key while it plays, Enter and
    Space answer nothing; R plays it again while max_plays allows."""
    need_module("PyQt6.QtMultimedia")
    from xwindow import newest_log

    manifest = read_manifest(ccr_build / "bundle")
    key = read_key(ccr_build / "key")
    logs = tmp_path / "logs"
    code = "P001"
    xscreen.start_app(ccr_build / "bundle", logs)
    xscreen.type(code)
    xscreen.key("Return")
    _wait(logs, code, 0, "session_start", "the session's log")
    xscreen.key("y", "Return", "Return")  # consent, instructions, the test's opening screen
    pos = _wait(logs, code, 0, "test_start", "the test's opening screen")["seq"] + 1
    keys = ["6", "2"]  # +2, -2: one trial per item (this participant's orientation of its pair)
    for k, answer in enumerate(keys):
        pos = _wait(logs, code, pos, "clip_start", "the pair's clip")["seq"] + 1
        if k == 0:
            xscreen.key("5")  # while the pair plays: no answer
        end = _wait(logs, code, pos, "clip_end", "the pair to its end")
        pos = end["seq"] + 1
        if k == 0:
            xscreen.key("Return", "space")
            xscreen.key("r")  # a second play (max_plays = 2)
            pos = _wait(logs, code, pos, "clip_end", "the replay to its end")["seq"] + 1
            recs = read_log(newest_log(logs, code)).records
            assert [r["event"] for r in recs[end["seq"]:]] == ["clip_end", "clip_start", "clip_end"]
        xscreen.key(answer)
        pos = _wait(logs, code, pos, "ccr_rating", "the rating")["seq"] + 1
    end = _wait(logs, code, 0, "session_end", "the session's end")
    assert end["data"]["reason"] == "completed"
    recs = read_log(newest_log(logs, code)).records
    rated = [r for r in recs if r["event"] == "ccr_rating"]
    assert [r["data"]["score"] for r in rated] == [2, -2]
    assert [r["data"]["plays"] for r in rated] == [2, 1]
    [spec] = manifest.tests
    for r in rated:
        assert record_problems("ccr", r["data"], spec.params) == []
        assert key.pairs[r["clip"]].a == r["data"]["stimulus_a"] and key.pairs[r["clip"]].b == r["data"]["stimulus_b"]
    assert {key.pairs[r["clip"]].item for r in rated} == {"c01", "c02"}  # each item's pair once


def test_ccr_runs_on_the_page_in_chromium_and_its_report(ccr_build, tmp_path):
    """The page loads CCR's screen module by its name (/static/paradigms/ccr.js); one participant
    answers by the keys, one by the buttons (the fourth, "about the same": 0); the server fills in
    the pair shown and the plays; then the report reads them."""
    need_module("aiohttp")
    need_module("selenium")
    need_tool("chromium", "chromedriver")
    from study_app.online.browser import BrowserParticipant, chromium
    from study_app.online.server import ServerProcess

    logs = tmp_path / "logs"
    links = write_links(logs, 2, tmp_path / "links.csv")
    server = ServerProcess(ccr_build / "bundle", logs).start()
    driver = chromium()
    pages = {}
    try:
        for code, how in (("W0001", "keys"), ("W0002", "click")):
            pages[code] = BrowserParticipant(driver, links[code].replace("http://127.0.0.1:0", server.url),
                                             answers={"ccr": how})
            pages[code].run()
        loaded = driver.execute_script("return performance.getEntriesByType('resource').map((e) => e.name)")
    finally:
        driver.quit()
        server.stop()
    assert any(u.endswith("/static/paradigms/ccr.js") for u in loaded), loaded
    [spec] = read_manifest(ccr_build / "bundle").tests
    shown = {}
    for code, page in pages.items():
        [path] = sorted((logs / code).glob("*.jsonl"))
        recs = read_log(path).records
        rated = [r for r in recs if r["event"] == "ccr_rating"]
        assert recs[-1]["data"]["reason"] == "completed" and page.completion
        assert [r["data"]["score"] for r in rated] == [0, 0]
        assert all(record_problems("ccr", r["data"], spec.params) == [] and r["data"]["plays"] == 1 for r in rated)
        assert [s for s, _ in page.seen].count("trial") == 2
        shown[code] = {r["clip"] for r in rated}
    # consecutive participants see each item's pair in opposite orders: every pair video once
    assert not shown["W0001"] & shown["W0002"] and len(shown["W0001"] | shown["W0002"]) == 4
    r = subprocess.run([sys.executable, "-m", "analysis", "report", "--key", str(ccr_build / "key"), "--logs",
                        str(logs), "--out", str(tmp_path / "report"), "--pb-sims", "0"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    [test] = json.loads((tmp_path / "report" / "stats.json").read_text())["perceptual_tests"]
    assert test["type"] == "ccr" and test["trials"] == 4 and test["participants"] == 2
    [pair] = test["preference_scores"]
    assert pair["mean"] == 0 and (pair["first_x"], pair["first_y"]) == (2, 2)


def test_simulated_judges_through_the_app_come_out_of_the_report(ccr_build, tmp_path):
    """Judges of known qualities (captured 1.5, model -0.5: the model's pair score is -2 in
    expectation) answer through the real app (offscreen); the report recovers the sign and size."""
    need_module("PyQt6.QtMultimedia")
    import os

    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "MPLBACKEND": "Agg"}
    plans, logs, out = tmp_path / "plans", tmp_path / "logs", tmp_path / "report"
    codes = [f"J{k:03d}" for k in range(1, 9)]
    for cmd in (["analysis", "simulate", "--plans", "--key", str(ccr_build / "key"), "--bundle",
                 str(ccr_build / "bundle"), "--participants", "8", "--prefix", "J", "--seed", "5", "--quality",
                 "captured=1.5,model=-0.5", "--out", str(plans)],
                ["study_app", str(ccr_build / "bundle"), "--logs", str(logs), "--simulate", *codes, "--plans",
                 str(plans), "--rate", "8"],
                ["analysis", "report", "--key", str(ccr_build / "key"), "--bundle", str(ccr_build / "bundle"),
                 "--logs", str(logs), "--out", str(out), "--include-silent", "--pb-sims", "0"]):
        r = subprocess.run([sys.executable, "-m", *cmd], capture_output=True, text=True, env=env)
        assert r.returncode == 0, (cmd[:2], r.stderr[-3000:])
    planned = {c: json.loads((plans / f"{c}.json").read_text())["answers"]["0"] for c in codes}
    responses = pd.read_csv(out / "tables" / "ccr-1.csv")
    assert len(responses) == 16 and set(responses["participant"]) == set(codes)  # 2 items each
    key = read_key(ccr_build / "key")
    by_pair = {(key.renderings[p.a].condition, key.renderings[p.b].condition, key.renderings[p.a].item): cid
               for cid, p in key.pairs.items()}
    for row in responses.itertuples():  # each logged score is the plan's for that pair video
        assert planned[row.participant][by_pair[(row.a, row.b, row.item)]] == row.score
    [test] = json.loads((out / "stats.json").read_text())["perceptual_tests"]
    [pair] = test["preference_scores"]
    assert (pair["condition_x"], pair["condition_y"]) == ("captured", "model")
    assert -2.6 < pair["mean"] < -1.4 and pair["ci_high"] < 0 and pair["p"] < 0.01
    html = (out / "report.html").read_text()
    assert "Comparison category rating (CCR)" in html and "model compared to captured" in html
    assert "<img" in html  # its figure


# --- the analysis on its own: by hand, and against known parameters ---

def test_preference_scores_by_hand():
    """Two participants; x = A, y = B. P1: A then B scored +2 (B better: +2), B then A scored -1
    (B better: +1) -> mean 1.5; P2: A then B 0, B then A +1 (B worse: -1) -> -0.5. Pair score =
    mean of 1.5 and -0.5 = 0.5; t = 0.5 / (sd(1.5, -0.5) / sqrt 2) = 0.5 / (1.41421 / 1.41421) = 0.5,
    df 1. Order effect: P1 (2 - 1) / 2 = 0.5, P2 (0 + 1) / 2 = 0.5: mean 0.5 with sd 0."""
    from analysis.judged.paradigms.ccr import order_effect, preference_scores

    t = pd.DataFrame({"participant": ["P1", "P1", "P2", "P2"], "item": ["i1", "i2", "i1", "i2"],
                      "a": ["A", "B", "A", "B"], "b": ["B", "A", "B", "A"], "score": [2, -1, 0, 1]})
    [row] = preference_scores(t, ["A", "B"]).to_dict(orient="records")
    assert row["mean"] == pytest.approx(0.5) and row["t"] == pytest.approx(0.5) and row["df"] == 1
    assert (row["trials"], row["first_x"], row["first_y"], row["participants"]) == (4, 2, 2, 2)
    assert order_effect(t)["mean"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="outside -3 .. 3"):
        preference_scores(t.assign(score=[4, 0, 0, 0]), ["A", "B"])


def test_the_model_recovers_known_qualities_and_order_effect():
    """Simulated here, independently of the plugin: three conditions with qualities 0, -1, 0.5, an
    order effect of +0.4 (the second is favoured), participant offsets on the order (sd 0.2) and
    normal noise (sd 0.5); scores are not rounded, so the LMM's assumptions hold (and stay within
    -3 .. 3). 60 participants see every ordered pair on 4 items. The estimates fall within 4 SE of
    the truth, and the pair scores agree with the differences of qualities."""
    from analysis.judged.paradigms.ccr import ccr_lmm, preference_scores

    rng = np.random.default_rng(7)
    q = {"C": 0.0, "M": -0.8, "R": 0.4}
    rows = []
    for p in range(60):
        u = rng.normal(0, 0.2)
        for item in ("i1", "i2", "i3", "i4"):
            for a in q:
                for b in q:
                    if a != b:
                        rows.append({"participant": f"P{p}", "item": item, "a": a, "b": b,
                                     "score": 0.4 + u + q[b] - q[a] + rng.normal(0, 0.5)})
    t = pd.DataFrame(rows)
    assert t["score"].abs().max() <= 3
    fit = ccr_lmm(t, ["C", "M", "R"])
    se = np.sqrt(np.diag(fit.cov_beta))
    truth = np.array([0.4, -0.8, 0.4])
    assert fit.names == ["order (second)", "M - C", "R - C"]
    assert np.all(np.abs(fit.beta - truth) < 4 * se), (fit.beta, se)
    prefs = preference_scores(t, ["C", "M", "R"]).set_index(["condition_x", "condition_y"])["mean"]
    for (x, y), m in prefs.items():
        assert m == pytest.approx(q[y] - q[x], abs=0.15)


def test_a_ccr_record_is_checked_on_its_own():
    from conventions.paradigms import ccr

    ok = {"test": 0, "trial": 1, "stimulus_a": "s1", "stimulus_b": "s2", "score": -3, "rt_ms": 800.0, "plays": 1}
    assert record_problems("ccr", ok, ccr.Params()) == []
    assert record_problems("ccr", {**ok, "score": 1.5}) == ["score = 1.5: must be a whole number in [-3, 3]"]
    assert record_problems("ccr", {**ok, "score": 4}) == ["score = 4: must be a whole number in [-3, 3]"]
    assert record_problems("ccr", {**ok, "stimulus_b": "s1"}) == ["stimulus_a and stimulus_b are the same clip"]
    assert record_problems("ccr", {**ok, "plays": 3}, ccr.Params()) == ["plays = 3: the test allows at most 2"]


def test_the_page_is_served_only_the_registered_types_modules(ccr_build, tmp_path):
    """The server's fixed list holds each registered type's module; nothing else under /static."""
    need_module("aiohttp")
    import urllib.error
    import urllib.request

    from study_app.online.server import ServerProcess

    server = ServerProcess(ccr_build / "bundle", tmp_path / "logs").start()
    try:
        with urllib.request.urlopen(server.url + "/static/paradigms/ccr.js") as r:
            body = r.read().decode()
        assert "screens/trial.js" in body
        for bad in ("/static/paradigms/nothing.js", "/static/paradigms/../study.js", "/static/paradigms/ccr.py"):
            with pytest.raises(urllib.error.HTTPError) as e:
                urllib.request.urlopen(server.url + bad)
            assert e.value.code == 404, bad
    finally:
        server.stop()


def test_the_server_holds_a_ccr_page_to_the_plan_whatever_it_sends(ccr_build, tmp_path):
    """A page that breaks the rules on purpose, through the online server's session logic: an
    answer before the pair has played to its end, a score off the scale or not whole, a forged
    pair of stimuli, a third play, the same answer twice, anything after the end. Each is refused
    with its rule and nothing is recorded; the log holds the plan's answers only."""
    from test_study_app_judged_rules import Page

    from study_app.online.sessions import OnlineSettings, OnlineStudy

    study = OnlineStudy(read_manifest(ccr_build / "bundle"), tmp_path / "logs",
                        settings=OnlineSettings(watch_tolerance_s=10.0))
    try:
        [(_, code)] = study.store.new_tokens(1)
        page = Page(study, code)
        page.send("consent", data={"accepted": True})
        page.send("instructions")
        page.send("test_start", data={})
        trials = [s for s in page.reply["steps"] if s["kind"] == "trial"]
        assert len(trials) == 2 and all(s["type"] == "ccr" for s in trials)
        first = trials[0]
        answer = {"score": 1, "rt_ms": 900.0}
        assert page.refused("ccr_rating", clip=first["clip"], phase="trial", data=answer).rule == "plan"  # unplayed
        page.trial_clip(first)
        for bad in ({"score": 4, "rt_ms": 900.0}, {"score": 1.5, "rt_ms": 900.0}, {"score": True, "rt_ms": 9.0}):
            assert page.refused("ccr_rating", clip=first["clip"], phase="trial", data=bad).rule == "fields", bad
        forged = {**answer, "stimulus_a": first["clip"], "stimulus_b": first["clip"]}
        assert page.refused("ccr_rating", clip=first["clip"], phase="trial", data=forged).rule == "fields"
        page.trial_clip(first)  # the second play max_plays allows
        assert page.refused("clip_start", clip=first["clip"], phase="trial", media_time_us=0).rule == "plays"
        page.send("ccr_rating", clip=first["clip"], phase="trial", data=answer)
        assert page.refused("ccr_rating", clip=first["clip"], phase="trial", data=answer).rule == "plan"  # twice
        page.trial_clip(trials[1])
        page.send("ccr_rating", clip=trials[1]["clip"], phase="trial", data={"score": -3, "rt_ms": 400.0})
        page.send("session_end", data={"reason": "completed"})
        assert page.refused("ccr_rating", clip=trials[1]["clip"], phase="trial", data=answer).rule == "ended"
        [path] = sorted((tmp_path / "logs" / code).glob("*.jsonl"))
        rated = [r for r in read_log(path).records if r["event"] == "ccr_rating"]
        assert [(r["data"]["score"], r["data"]["plays"]) for r in rated] == [(1, 2), (-3, 1)]
        key = read_key(ccr_build / "key")
        assert all((r["data"]["stimulus_a"], r["data"]["stimulus_b"]) == (key.pairs[r["clip"]].a,
                                                                          key.pairs[r["clip"]].b) for r in rated)
    finally:
        study.close()
