"""Online sessions end to end: the real server (``python -m study_app serve``, a separate process
on 127.0.0.1) and a real headless Chromium driven with real key events through the participant
page, on the tiny real study; links written by ``python -m study_app links``; the logs scored by
``python -m analysis report``, which must give the rates of the planned marks (exactly in the
repeated viewing, within a frame per edge in the first); a server killed mid-session and
restarted, after which the page resumes the session and nothing recorded is lost; 200 parallel
starts of one link before its page opens, after which there is one session with one log."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pandas as pd
import pytest
from conftest import need_module, need_tool, write_links

need_module("aiohttp")
need_module("selenium")


CODES = ["W0001", "W0002"]


def parallel_starts(url: str, token: str, n: int) -> list[int]:
    """``n`` simultaneous /api/start requests for one link: their statuses."""
    import urllib.error
    import urllib.request
    from concurrent.futures import ThreadPoolExecutor

    body = json.dumps({"token": token, "environment": {"audio_confirmed": True, "user_agent": "parallel"}}).encode()

    def one(_):
        req = urllib.request.Request(url + "/api/start", data=body, headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return r.status
        except urllib.error.HTTPError as e:
            return e.code

    with ThreadPoolExecutor(max_workers=50) as pool:
        return list(pool.map(one, range(n)))


@pytest.fixture(scope="module")
def online(tmp_path_factory, tiny_build):
    need_tool("chromium", "chromedriver")
    from analysis.simulation.observers import ObserverModel, PhaseModel, write_plans
    from stimuli.bundle.key import read_key
    from study_app.online.browser import BrowserParticipant, chromium
    from study_app.protocol.input_plan import read_input_plan

    root = tmp_path_factory.mktemp("online")
    logs = root / "logs"
    links = write_links(logs, 2, root / "links.csv")
    assert sorted(links) == CODES
    key = read_key(tiny_build / "key")
    model = ObserverModel(first=PhaseModel(hit_prob=1.0, false_alarms_per_min=0.0, lag_median_s=0.5, lag_sd_log=0.2,
                                           hold_median_s=0.6, hold_sd_log=0.2, catch_hit_prob=1.0),
                          repeated=PhaseModel(hit_prob=1.0, false_alarms_per_min=0.0, lag_median_s=0.3,
                                              lag_sd_log=0.2, hold_median_s=0.6, hold_sd_log=0.2, catch_hit_prob=1.0))
    write_plans(key, root / "plans", CODES, model, seed=9)
    from study_app.online.server import ServerProcess

    server = ServerProcess(tiny_build / "bundle", logs).start()
    driver = chromium()
    try:
        def page(code):
            url = links[code].replace("http://127.0.0.1:0", server.url)
            plan = read_input_plan(root / "plans" / f"{code}.json")
            return BrowserParticipant(driver, url, plan["marks"], plan.get("live", {}))

        first = page(CODES[0])
        starts = parallel_starts(server.url, links[CODES[0]].rsplit("/", 1)[1], 200)  # a script, or many tabs
        assert set(starts) <= {200, 429} and starts.count(200) >= 1, starts  # no 5xx; past the rate: slow down
        time.sleep(2.5)  # the link's rate limit (20 a second, bursts of 40) refills
        first.run()  # then the real page on the same link: the same start
        # the second participant: the server dies while a clip plays, and comes back
        second = page(CODES[1])
        # audio, heard, consent, instructions, the practice's two viewings, then the first clip playing
        second.run(stop_at=7)
        assert second.seen[-1][0] == "first"
        cut = second.seen[-1][1]
        time.sleep(1.0)
        server.kill()
        time.sleep(1.0)
        server.start()
        second.run(open_page=False)
    finally:
        driver.quit()
        server.stop()
    r = subprocess.run([sys.executable, "-m", "analysis", "report", "--key", str(tiny_build / "key"), "--logs",
                        str(logs), "--pb-sims", "0", "--out", str(root / "report"), "--bootstrap", "100"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    return root, key, first, second, cut


def test_a_browser_session_is_scored_as_its_planned_marks(online):
    from analysis.scoring.viewings import rates
    from study_app.protocol.input_plan import read_input_plan

    root, key, first, second, cut = online
    assert first.completion and first.seen[-1][0] == "end"
    (log,) = (root / "logs" / CODES[0]).glob("*.jsonl")  # 200 parallel starts and the page: one start, one log
    stats = json.loads((root / "report" / "stats.json").read_text())
    scores = pd.read_csv(root / "report" / "tables" / "scores.csv").fillna({"excluded": ""})
    lag, tol_s = stats["settings"]["lag_s"], stats["settings"]["tolerance_s"]
    checked = 0
    for row in scores.itertuples():
        if row.excluded:
            continue
        e = key.entries[row.stimulus]
        planned = read_input_plan(root / "plans" / f"{row.participant}.json")["marks"][row.stimulus][row.phase]
        exclude = [(i.start_s, i.end_s) for i in e.transitions]
        exclude += [(i.start_s, min(e.duration_s, i.end_s + tol_s)) for i in e.catch]
        want = rates([tuple(m) for m in planned], [(i.start_s, i.end_s) for i in e.predicted], e.duration_s,
                     lag=lag if row.phase == "first" else 0.0, exclude=exclude)
        tol = 1e-5 if row.phase == "repeated" else 2 / e.fps / min(want.predicted_s, want.captured_s) + 1e-6
        assert row.detection == pytest.approx(want.detection, abs=tol), (row.participant, row.stimulus, row.phase)
        assert row.ambiguity == pytest.approx(want.ambiguity, abs=tol), (row.participant, row.stimulus, row.phase)
        checked += 1
    assert checked == 2 * 2 * 2 - 1  # the second participant's interrupted first viewing is not scored
    # each mark is logged at the frame on screen when its key arrived: never before the frame the
    # driver waited for, and within 3 frames of it (the key takes a few ms through the browser's
    # input pipeline, more on a loaded 2-core machine: once 100 ms; the timing itself is measured
    # by bench/browser_timing.py, BENCHMARKS.md)
    from study_app.protocol.log import read_log

    recs = [r for p in sorted((root / "logs" / CODES[0]).glob("*.jsonl")) for r in read_log(p).records
            if r["event"] in ("mark_press", "mark_release")]
    assert len(recs) == len(first.sent) > 0
    for r, (clip, event, waited) in zip(recs, first.sent, strict=True):
        assert (r["clip"], r["event"], r["data"]["timing"]) == (clip, event, "frame")
        assert 0 <= r["media_time_us"] / 1e6 - waited <= 3 / 30 + 1e-3, (r, waited)


def test_a_killed_server_resumes_the_session_and_loses_nothing(online):
    from study_app.protocol.log import read_log

    root, key, first, second, cut = online
    assert second.seen[-1][0] == "end" and ("continue", None) in second.seen[7:]
    kinds_after = [s for s in second.seen[second.seen.index(("continue", None)):]]
    assert ("first", cut) not in kinds_after and ("repeated", cut) in kinds_after
    paths = sorted((root / "logs" / CODES[1]).glob("*.jsonl"))
    assert len(paths) == 2
    a, b = (read_log(p).records for p in paths)  # both chains verify: nothing edited or lost
    assert [r["event"] for r in a][:2] == ["session_start", "consent"]
    assert any(r["event"] == "clip_start" and r["clip"] == cut and r["phase"] == "first" for r in a)
    assert b[0]["data"]["resumes"] == [f"{CODES[1]}/{paths[0].name}"]
    assert b[1]["event"] == "clip_interrupted" and b[1]["clip"] == cut
    assert b[-1]["event"] == "session_end" and b[-1]["data"]["reason"] == "completed"
    stats = json.loads((root / "report" / "stats.json").read_text())
    assert stats["data"]["participants"] == 2 and not stats["data"]["incomplete"]


def test_a_first_viewing_the_server_refused_is_said_in_the_log_and_the_report(online, tiny_build, tmp_path):
    """A third participant (plain requests, the server's own code in this process) ends a first
    viewing at once: refused; the next start records it as interrupted with why, and the report
    over all three lists it as refused and does not score it."""
    import shutil

    from stimuli.bundle.manifest import read_manifest
    from study_app.online.participants import ParticipantStore
    from study_app.online.sessions import OnlineStudy, SessionError

    root = online[0]
    logs = tmp_path / "logs"
    shutil.copytree(root / "logs", logs)
    ((token, code),) = ParticipantStore.in_logs(logs).new_tokens(1)
    study = OnlineStudy(read_manifest(tiny_build / "bundle"), logs)
    env = {"audio_confirmed": True}
    plan = study.start(code, env)
    seq = 0

    def send(*events):
        nonlocal seq
        out = study.events(code, plan["start"], [{"seq": seq + k, **e} for k, e in enumerate(events)])
        seq += len(events)
        return out

    def view(step):
        clip, dur = step["clip"], plan["clips"][step["clip"]]["duration_s"]
        assert study.serve_clip(code, clip)
        send({"event": "clip_start", "clip": clip, "phase": step["kind"], "media_time_us": 0})
        if step["kind"] == "first":
            time.sleep(dur)
            return send({"event": "clip_end", "clip": clip, "phase": "first", "media_time_us": int(dur * 1e6)})
        return send({"event": "intervals_final", "clip": clip, "phase": "repeated", "data": {"intervals_us": []}})

    send({"event": "consent", "data": {"accepted": True}}, {"event": "instructions"})
    for step in plan["steps"][2:4]:  # the practice
        view(step)
    cut = plan["steps"][4]
    assert cut["kind"] == "first" and not cut["practice"]
    assert study.serve_clip(code, cut["clip"])
    send({"event": "clip_start", "clip": cut["clip"], "phase": "first", "media_time_us": 0})
    with pytest.raises(SessionError, match="cannot have played that far") as err:
        send({"event": "clip_end", "clip": cut["clip"], "phase": "first", "media_time_us": 7_000_000})
    assert err.value.extra["restart"] is True
    plan, seq = study.start(code, env), 0  # the page starts again
    for step in plan["steps"]:
        if step["kind"] in ("first", "repeated"):
            last = view(step)
        elif step["kind"] == "break":
            send({"event": "break_start"}, {"event": "break_end"})
        elif step["kind"] == "end":
            last = send({"event": "session_end", "data": {"reason": "completed"}})
    study.close()
    assert last["completion"]
    r = subprocess.run([sys.executable, "-m", "analysis", "report", "--key", str(tiny_build / "key"), "--logs",
                        str(logs), "--pb-sims", "0", "--out", str(tmp_path / "report"), "--bootstrap", "100"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    stats = json.loads((tmp_path / "report" / "stats.json").read_text())
    (refused,) = stats["data"]["refused_viewings"]
    assert (refused["participant"], refused["stimulus"]) == (code, cut["clip"])
    assert "cannot have played that far" in refused["reason"]
    scores = pd.read_csv(tmp_path / "report" / "tables" / "scores.csv").fillna({"excluded": ""})
    row = scores[(scores.participant == code) & (scores.stimulus == cut["clip"]) & (scores.phase == "first")]
    assert row["excluded"].tolist() == ["interrupted"]
    assert "first viewing refused by the online server" in (tmp_path / "report" / "report.html").read_text()
