"""The consent rule and the practice restart, in a real window on a virtual screen, with real key
events (xdotool), as the ethics rule must hold for a participant at a real keyboard: no clip before
an accepted consent is recorded for that participant and session. Also the repeated viewing's
edges, set at a real keyboard while the clip plays and while it is paused."""

from __future__ import annotations

import time

import pytest
from conftest import need_module

need_module("PyQt6.QtMultimedia")

from tiny_bundle import make_bundle  # noqa: E402
from xwindow import events, newest_log, wait_for  # noqa: E402

from study_app.protocol.log import read_log  # noqa: E402


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    return make_bundle(tmp_path_factory.mktemp("consent") / "bundle", seconds=(1.5, 1.5), practice=6.0)


def _start(xscreen, bundle, logs, code, known=()):
    xscreen.start_app(bundle.root, logs)
    xscreen.type(code)
    xscreen.key("Return")
    return wait_for(lambda: newest_log(logs, code, set(known)), what=f"a new log of {code}")


def test_a_kill_at_the_consent_screen_asks_for_consent_again(xscreen, bundle, tmp_path):
    logs = tmp_path / "logs"
    first = _start(xscreen, bundle, logs, "P017")
    wait_for(lambda: events(first) == ["session_start"], what="the consent screen")
    xscreen.kill_app()
    second = _start(xscreen, bundle, logs, "P017", {first})
    xscreen.key("Return", "space", "space")  # the keys that went on to the clips before: nothing may happen
    time.sleep(1.0)
    assert events(second) == ["session_start"]  # still at the consent screen: no clip, no consent recorded
    xscreen.key("y", "Return")
    recs = wait_for(lambda: [r for r in read_log(second).records if r["event"] == "clip_start"] and
                    read_log(second).records, what="the practice clip")
    kinds = [r["event"] for r in recs]
    assert kinds.index("consent") < kinds.index("clip_start") and recs[kinds.index("consent")]["data"] == {
        "accepted": True}
    assert recs[kinds.index("clip_start")]["clip"] == bundle.practice.id
    assert recs[0]["data"]["resumes"] == [f"P017/{first.name}"]


def test_a_decline_ends_the_session_and_a_later_start_asks_again(xscreen, bundle, tmp_path):
    logs = tmp_path / "logs"
    first = _start(xscreen, bundle, logs, "P018")
    xscreen.key("n")
    wait_for(lambda: events(first)[-1:] == ["session_end"], what="the end of the declined session")
    recs = read_log(first).records
    assert [r["event"] for r in recs] == ["session_start", "consent", "session_end"]
    assert recs[1]["data"] == {"accepted": False} and recs[2]["data"] == {"reason": "consent declined"}
    xscreen.key("space", "Return")  # the end screen: nothing more is recorded
    time.sleep(0.5)
    assert len(read_log(first).records) == 3
    xscreen.kill_app()
    second = _start(xscreen, bundle, logs, "P018", {first})
    time.sleep(0.5)
    assert events(second) == ["session_start"]  # asked again
    xscreen.key("y")
    wait_for(lambda: events(second) == ["session_start", "consent"], what="the new answer")
    assert read_log(second).records[1]["data"] == {"accepted": True}


def test_a_kill_during_the_practice_shows_the_practice_again(xscreen, bundle, tmp_path):
    logs = tmp_path / "logs"
    first = _start(xscreen, bundle, logs, "P019")
    xscreen.key("y", "Return")
    wait_for(lambda: "clip_start" in events(first), what="the practice clip")
    time.sleep(0.5)
    xscreen.kill_app()  # during the 6 s practice clip
    assert "clip_end" not in events(first)
    second = _start(xscreen, bundle, logs, "P019", {first})
    xscreen.key("Return")  # "the session continues": then the instructions again
    time.sleep(0.3)
    assert events(second) == ["session_start"]
    xscreen.key("Return")
    recs = wait_for(lambda: [r for r in read_log(second).records if r["event"] == "clip_start"],
                    what="the practice again")
    assert recs[0]["clip"] == bundle.practice.id and recs[0]["phase"] == "first"
    assert "consent" not in events(second)  # consent was given before the kill: not asked twice
    assert [r["event"] for r in read_log(second).records][:2] == ["session_start", "instructions"]


def test_repeated_viewing_edges_set_at_the_keyboard_are_recorded_live_or_placed(xscreen, bundle, tmp_path):
    logs = tmp_path / "logs"
    log = _start(xscreen, bundle, logs, "P020")
    xscreen.key("y", "Return")

    def repeated_started():
        return any(r["event"] == "clip_start" and r.get("phase") == "repeated" for r in read_log(log).records)
    wait_for(repeated_started, timeout=40, what="the practice's repeated viewing")
    time.sleep(1.0)
    xscreen.key("bracketleft")  # playing: both edges are reactions
    time.sleep(0.6)
    xscreen.key("bracketright")
    xscreen.key("space", "End", "bracketleft", "Left", "bracketright")  # paused: placed at 6 s and 5 s
    time.sleep(0.3)
    xscreen.key("Return")
    final = wait_for(lambda: [r for r in read_log(log).records if r["event"] == "intervals_final"],
                     what="the confirmed intervals")[0]["data"]
    (a, b), placed = final["intervals_us"]
    assert 500_000 < a < b < 4_000_000 and b - a > 300_000
    assert placed == [5_000_000, 6_000_000]
    assert final["edges_live"] == [[True, True], [False, False]]
