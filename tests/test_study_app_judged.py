"""The judged tests (A/B, ratings on the slider, real-or-generated with a confidence) in the
participant app: a real window on a virtual screen, real key events (xdotool), the real tiny build
(tests/tiny_study.py). Every answer reaches the log as its test's record, checked by the plan; Enter
and Space never answer; a clip is answered only after it has played to its end; replays stop at
the test's limit."""

from __future__ import annotations

import time

from conftest import need_module

need_module("PyQt6.QtMultimedia")

from xwindow import newest_log, wait_for  # noqa: E402

from conventions.paradigms import record_problems  # noqa: E402
from stimuli.bundle.key import read_key  # noqa: E402
from stimuli.bundle.manifest import read_manifest  # noqa: E402
from study_app.protocol.log import read_log  # noqa: E402

RESPONSES = ("ab_choice", "rating", "real_or_generated", "mushra_ratings")


def spec_reference(manifest) -> set[str]:
    return set(next(t for t in manifest.tests if t.type == "mushra").reference.values())


def _records(logs, code):
    path = newest_log(logs, code)
    return read_log(path).records if path else []


def _last(logs, code):
    recs = _records(logs, code)
    return recs[-1] if recs else None


def _wait_event(logs, code, after, events, what):
    """Wait for a record of ``events`` with a seq of at least ``after``; the record."""
    try:
        return wait_for(lambda: next((r for r in _records(logs, code)[after:] if r["event"] in events), None),
                        timeout=40, what=what)
    except AssertionError:
        raise AssertionError(f"timed out waiting for {what}; the log: "
                             f"{[(r['event'], r['data']) for r in _records(logs, code)][-6:]}") from None


def _mushra_screens(xscreen, logs, code, pos, spec) -> int:
    """Each MUSHRA screen: S before every sample has played answers nothing; R plays the
    reference; each sample played to its end with its digit, then Up five times (score 55)."""
    for screen in range(len({c.item for c in spec.clips})):
        for k in (1, 2):
            xscreen.key(str(k))
            pos = _wait_event(logs, code, pos, ("clip_end",), f"sample {k} to end")["seq"] + 1
            xscreen.key(*["Up"] * 5)
            if screen == 0 and k == 1:
                xscreen.key("s")  # one sample still unplayed: nothing is recorded
                time.sleep(0.5)
                assert _last(logs, code)["event"] == "clip_end"
                xscreen.key("r")  # the reference, played to its end
                pos = _wait_event(logs, code, pos, ("clip_end",), "the reference to end")["seq"] + 1
        xscreen.key("s")
        pos = _wait_event(logs, code, pos, ("mushra_ratings",), "the screen's ratings")["seq"] + 1
    return pos


def test_every_judged_test_runs_in_the_app_with_real_keys(xscreen, judged_build, tmp_path):
    manifest = read_manifest(judged_build / "bundle")
    key = read_key(judged_build / "key")
    logs = tmp_path / "logs"
    code = "P002"
    xscreen.start_app(judged_build / "bundle", logs)
    xscreen.type(code)
    xscreen.key("Return")
    wait_for(lambda: _records(logs, code), what="the session's log")
    xscreen.key("y")  # consent
    xscreen.key("Return")  # instructions (no practice: no detection test)
    tested_enter = tested_replay = tested_early = False
    pos = 0  # the records up to here are dealt with
    for spec in manifest.tests:
        xscreen.key("Return")  # the test's opening screen
        start = _wait_event(logs, code, pos, ("test_start",), "a test's opening screen")
        assert start["data"]["type"] == spec.type
        pos = start["seq"] + 1
        if spec.type == "mushra":
            pos = _mushra_screens(xscreen, logs, code, pos, spec)
            continue
        for _ in range(len(spec.clips) // 2 if spec.type == "ab" else len(spec.clips)):  # ab: both orders
            pos = _wait_event(logs, code, pos, ("clip_start",), "a trial's clip")["seq"] + 1
            if not tested_early:  # an answer key while the clip plays answers nothing
                xscreen.key("a", "1", "c", "s")
                tested_early = True
            pos = _wait_event(logs, code, pos, ("clip_end",), "the trial's clip to end")["seq"] + 1
            if not tested_enter:  # Enter and Space never answer
                xscreen.key("Return", "space")
                time.sleep(0.5)
                assert _last(logs, code)["event"] == "clip_end"
                tested_enter = True
            if spec.type == "rating" and not tested_replay:  # R plays it again (max_plays = 2), then no more
                xscreen.key("r")
                pos = _wait_event(logs, code, pos, ("clip_end",), "the replay to end")["seq"] + 1
                xscreen.key("r")
                time.sleep(0.8)
                assert _last(logs, code)["event"] == "clip_end"  # a third play is not offered
                tested_replay = True
            if spec.type == "ab":
                xscreen.key("b")
            elif spec.type == "rating":
                xscreen.key("s")  # the slider untouched: its middle is no answer
                time.sleep(0.4)
                assert _last(logs, code)["event"] == "clip_end"
                xscreen.key("Right", "Right", "Right", "s")
            else:
                xscreen.key("g")
                time.sleep(0.4)
                assert _last(logs, code)["event"] == "clip_end"  # the confidence comes next
                xscreen.key("4")
            pos = _wait_event(logs, code, pos, RESPONSES, "the trial's answer")["seq"] + 1
    end = _wait_event(logs, code, 0, ("session_end",), "the session's end")
    assert end["data"]["reason"] == "completed"
    recs = _records(logs, code)
    answers = [r for r in recs if r["event"] in RESPONSES]
    assert [r["event"] for r in answers] == ["ab_choice"] * 2 + ["rating"] * 4 + ["real_or_generated"] * 4 + [
        "mushra_ratings"] * 2
    screens = answers[10:]
    began = next(r["seq"] for r in recs if r["event"] == "test_start" and r["data"]["type"] == "mushra")
    ref_plays = [r for r in recs[began:] if r["event"] == "clip_start" and r["clip"] in spec_reference(manifest)]
    assert len(ref_plays) == 3  # R once, and the hidden reference (the same clip) as a sample on each screen
    for r in screens:  # every sample of the item, the hidden reference (captured) among them
        assert r["data"]["scores"] == [55, 55]
        assert sorted(key.renderings[c].condition for c in r["data"]["stimuli"]) == ["captured", "model"]
        assert len({key.renderings[c].item for c in r["data"]["stimuli"]}) == 1
    for r in answers:
        spec = manifest.tests[r["data"]["test"]]
        assert record_problems(spec.type, r["data"], spec.params) == []
        assert r["phase"] == "trial" and r["data"]["rt_ms"] >= 0
    answers = answers[:10]
    assert {r["data"]["choice"] for r in answers[:2]} == {"b"}
    assert [r["data"]["score"] for r in answers[2:6]] == [53, 53, 53, 53]
    assert [r["data"]["plays"] for r in answers[2:6]] == [2, 1, 1, 1]
    assert all(r["data"]["answer"] == "generated" and r["data"]["confidence"] == 4 for r in answers[6:])
    # every item by every system once in the ratings; the A/B pairs name renderings of one item
    rated = [key.renderings[r["data"]["stimulus"]] for r in answers[2:6]]
    assert sorted((x.item, x.condition) for x in rated) == [("c01", "captured"), ("c01", "model"),
                                                            ("c02", "captured"), ("c02", "model")]
    for r in answers[:2]:
        a, b = key.renderings[r["data"]["stimulus_a"]], key.renderings[r["data"]["stimulus_b"]]
        assert a.item == b.item and {a.condition, b.condition} == {"captured", "model"}
        assert key.pairs[r["clip"]].a == r["data"]["stimulus_a"]


def test_a_simulated_participant_answers_every_judged_test_in_the_app(judged_build, tmp_path):
    """A simulated participant without a plan (study_app.desktop.simulated: each type's plugin draws its
    answer and presses the keys that give it) answers every trial of every judged test, and each
    record passes its type's own check with the test's parameters."""
    from study_app.desktop.simulated import run_session

    manifest = read_manifest(judged_build / "bundle")
    path = run_session(manifest, tmp_path / "logs", "P005", seed=4, rate=8.0)
    recs = read_log(path).records
    answers = [r for r in recs if r["event"] in RESPONSES]
    assert recs[-1]["event"] == "session_end" and recs[-1]["data"]["reason"] == "completed"
    per_test = {}
    for r in answers:
        t = manifest.tests[r["data"]["test"]]
        assert record_problems(t.type, r["data"], t.params) == [], (t.type, r["data"])
        per_test[t.type] = per_test.get(t.type, 0) + 1
    assert per_test == {"ab": 2, "rating": 4, "real_or_generated": 4, "mushra": 2}
