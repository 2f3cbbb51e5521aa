"""The judged tests' rules, as the online server enforces them whatever a page sends (the plan of
study_app.protocol.machine; the server fills in what the page does not say), and the analysis of logs
written through them: known answers in, the same numbers out (tests/tiny_study.py's judged build)."""

from __future__ import annotations

import json

import pytest

from stimuli.bundle.key import read_key
from stimuli.bundle.manifest import read_manifest
from study_app.online.sessions import OnlineSettings, OnlineStudy, SessionError
from study_app.protocol.log import read_log


class Page:
    """A page's side of one online start: numbered events, sent one batch at a time."""

    def __init__(self, study: OnlineStudy, code: str):
        self.study, self.code = study, code
        self.reply = study.start(code)
        self.seq = 0

    def send(self, event: str, **fields) -> dict:
        ev = {"seq": self.seq, "event": event, **fields}
        out = self.study.events(self.code, self.reply["start"], [ev], page="p1")
        self.seq += 1
        return out

    def refused(self, event: str, **fields) -> SessionError:
        with pytest.raises(SessionError) as exc:
            self.send(event, **fields)  # nothing recorded: the number stays the next one
        return exc.value

    def trial_clip(self, step, plays: int = 1) -> None:
        assert self.study.serve_clip(self.code, step["clip"])
        duration = self.reply["clips"][step["clip"]]["duration_s"]
        for _ in range(plays):
            self.send("clip_start", clip=step["clip"], phase="trial", media_time_us=0)
            self.send("clip_end", clip=step["clip"], phase="trial", media_time_us=int(duration * 1e6))


@pytest.fixture
def study(judged_build, tmp_path):
    s = OnlineStudy(read_manifest(judged_build / "bundle"), tmp_path / "logs",
                    settings=OnlineSettings(watch_tolerance_s=10.0))  # no waiting for 4-s clips here
    assert [c for _, c in s.store.new_tokens(4)] == ["W0001", "W0002", "W0003", "W0004"]  # their links
    yield s
    s.close()


def test_the_server_enforces_each_judged_trials_rules(study):
    page = Page(study, "W0001")
    steps = page.reply["steps"]
    assert [s["kind"] for s in steps[:3]] == ["consent", "instructions", "test_intro"]
    assert [t["type"] for t in page.reply["tests"]] == ["ab", "rating", "real_or_generated", "mushra"]
    assert "conditions" not in json.dumps(page.reply["tests"])  # blinded: no condition, no slot's system
    page.send("consent", data={"accepted": True})
    page.send("instructions")
    page.send("test_start")
    ab = steps[3]
    assert ab["kind"] == "trial" and ab["type"] == "ab"
    page.send("clip_start", clip=ab["clip"], phase="trial", media_time_us=0)
    # an answer while the clip plays is out of turn
    assert page.refused("ab_choice", clip=ab["clip"], phase="trial", data={"choice": "a", "rt_ms": 5}).rule == "plan"
    duration_us = int(page.reply["clips"][ab["clip"]]["duration_s"] * 1e6)
    e = page.refused("clip_end", clip=ab["clip"], phase="trial", media_time_us=duration_us)
    assert e.rule == "watch" and "never downloaded" in str(e), str(e)  # the clip was never fetched: the start closes
    page = Page(study, "W0001")  # the page starts again; the trial was not answered, so it comes again
    assert page.reply["steps"][0]["kind"] == "continue"
    again = next(s for s in page.reply["steps"] if s["kind"] == "trial")
    assert (again["test"], again["trial"], again["clip"]) == (ab["test"], ab["trial"], ab["clip"])
    page.send("test_start")
    page.trial_clip(again)
    # the page says only the answer: stimuli, trial or plays of its own are refused, and so are
    # another test's fields and values the test does not offer
    for data, why in (({"choice": "a", "rt_ms": 5, "stimulus_a": "sX"}, "unexpected data"),
                      ({"score": 3, "rt_ms": 5}, "unexpected data"),
                      ({"choice": "none", "rt_ms": 5}, "does not offer no preference"),
                      ({"choice": "b", "rt_ms": -1}, "rt_ms")):
        assert why in str(page.refused("ab_choice", clip=again["clip"], phase="trial", data=data))
    assert page.refused("rating", clip=again["clip"], phase="trial", data={"score": 3, "rt_ms": 5}).rule == "plan"
    page.send("ab_choice", clip=again["clip"], phase="trial", data={"choice": "b", "rt_ms": 812.5})
    rec = read_log(sorted((study.logs / "W0001").glob("*.jsonl"))[-1]).records[-1]
    assert rec["event"] == "ab_choice" and rec["phase"] == "trial"
    assert rec["data"] == {"choice": "b", "rt_ms": 812.5, "test": 0, "trial": again["trial"], "plays": 1,
                           "stimulus_a": read_manifest_pair(study, again["clip"])[0],
                           "stimulus_b": read_manifest_pair(study, again["clip"])[1]}
    # the other A/B trial, then the ratings: two plays allowed, a third refused; the slider's range
    page.trial_clip(page.reply["steps"][page.reply["steps"].index(again) + 1])
    page.send("ab_choice", clip=page.reply["steps"][page.reply["steps"].index(again) + 1]["clip"], phase="trial",
              data={"choice": "a", "rt_ms": 400})
    page.send("test_start")
    rating = next(s for s in page.reply["steps"] if s["kind"] == "trial" and s["type"] == "rating")
    page.trial_clip(rating, plays=2)
    assert page.refused("clip_start", clip=rating["clip"], phase="trial", media_time_us=0).rule == "plays"
    assert "score = 150" in str(page.refused("rating", clip=rating["clip"], phase="trial",
                                             data={"score": 150, "rt_ms": 10}))
    page.send("rating", clip=rating["clip"], phase="trial", data={"score": 62.5, "rt_ms": 10})
    rec = read_log(sorted((study.logs / "W0001").glob("*.jsonl"))[-1]).records[-1]
    assert rec["data"]["plays"] == 2 and rec["data"]["stimulus"] == rating["clip"]


def read_manifest_pair(study, clip):
    t = next(t for t in study.manifest.tests if t.type == "ab")
    c = next(c for c in t.clips if c.clip == clip)
    return c.stimulus_a, c.stimulus_b


def run_session(study, code, answer) -> None:
    """A whole session through the server; ``answer(kind, step, code) -> data`` gives each answer."""
    page = Page(study, code)
    page.send("consent", data={"accepted": True})
    page.send("instructions")
    for step in page.reply["steps"][2:]:
        if step["kind"] == "test_intro":
            page.send("test_start")
        elif step["kind"] == "trial":
            page.trial_clip(step)
            page.send({"ab": "ab_choice"}.get(step["type"], step["type"]), clip=step["clip"], phase="trial",
                      data=answer(step["type"], step, code))
        elif step["kind"] == "screen":
            for i, clip in enumerate(step["samples"]):
                page.trial_clip({**step, "clip": clip})
                if i == 0:  # a sample still to play: the ratings are refused
                    e = page.refused("mushra_ratings", clip=step["clip"], phase="trial",
                                     data={"scores": [50] * len(step["samples"]), "rt_ms": 9})
                    assert "not played to their end" in str(e)
            page.send("mushra_ratings", clip=step["clip"], phase="trial", data=answer("mushra", step, code))
        elif step["kind"] == "end":
            assert page.send("session_end", data={"reason": "completed"})["completion"]


def test_known_answers_come_out_of_the_report(study, judged_build, tmp_path):
    """Four participants who always prefer captured motion, rate it 80 and the model 40 (on the
    slider), always tell captured from generated, and score it 95 and the model 40 in MUSHRA (but
    W0004 scores the hidden reference 20): the report says exactly that."""
    from analysis.report.write import build_report
    from analysis.results import ReportSettings

    key = read_key(judged_build / "key")

    def condition(clip):
        return key.renderings[clip].condition

    def answer(kind, step, code):
        if kind == "ab":
            a, _ = read_manifest_pair(study, step["clip"])
            return {"choice": "a" if condition(a) == "captured" else "b", "rt_ms": 500}
        if kind == "rating":
            return {"score": 80 if condition(step["clip"]) == "captured" else 40, "rt_ms": 700}
        if kind == "mushra":  # W0004 misses the hidden reference: the post-screening flags them
            return {"scores": [(20 if code == "W0004" else 95) if condition(c) == "captured" else 40
                               for c in step["samples"]], "rt_ms": 20000}
        return {"answer": condition(step["clip"]) if condition(step["clip"]) == "captured" else "generated",
                "confidence": 5, "rt_ms": 900}

    for code in ("W0001", "W0002", "W0003", "W0004"):
        run_session(study, code, answer)
    stats = build_report(judged_build / "key", [study.logs], tmp_path / "report",
                         ReportSettings(n_pb=0, n_boot=200, include_silent=True))
    tests = {t["type"]: t for t in stats["perceptual_tests"]}
    [pref] = tests["ab"]["preferences"]
    assert (pref["condition_x"], pref["condition_y"], pref["wins_x"], pref["n"]) == ("captured", "model", 8, 8)
    assert pref["ci_low"] == pytest.approx(0.6306, abs=1e-4)  # exact Clopper-Pearson lower bound of 8/8
    assert tests["ab"]["values"]["side_bias"]["share_a"] == 0.5  # counterbalanced: captured left half the time
    mos = {m["condition"]: m["mos"] for m in tests["rating"]["mos"]}
    assert mos == {"captured": 80, "model": 40}
    [con] = tests["rating"]["contrasts"]
    assert con["mean_diff"] == 40 and con["n"] == 4
    [sdt] = tests["real_or_generated"]["sdt"]
    assert (sdt["condition"], sdt["hits"], sdt["signals"], sdt["false_alarms"], sdt["noises"]) == (
        "model", 8, 8, 0, 8)
    assert sdt["share_captured"] == 0
    mushra = tests["mushra"]
    assert mushra["values"]["screening"]["excluded"] == ["W0004"]  # rated the hidden reference 20, not >= 90
    med = {m["condition"]: (m["median"], m["participants"]) for m in mushra["summary"]}
    assert med == {"captured": (95, 3), "model": (40, 3)}
    html = (tmp_path / "report" / "report.html").read_text()
    assert "captured was preferred to model in 8 of 8 comparisons" in html
    for name in ("ab-1", "rating-2", "real_or_generated-3", "ab-1-preferences", "rating-2-mos"):
        assert (tmp_path / "report" / "tables" / f"{name}.csv").is_file()
