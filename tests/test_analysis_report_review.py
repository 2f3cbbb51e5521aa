"""What a reviewer checks in a report (issue 36), on one simulated study with everything a real one
can hold: two conditions (the model and a positive control), an inattentive participant whom the
preregistered attention rule leaves out, two participants from one network address, a session
recorded without sound that is included, practice clips from which the lag rule sets the lag, 4
items, and speaking time in the key. The report must show the sensitivity table, per-condition
headlines with their firmness, the exclusions with and without, the silent sessions at the top,
detection by speech state, pooled numbers labelled as pooled, and parse as valid HTML."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import pandas as pd
import pytest
from conftest import log_of, need_module, rewrite

LAG_MEDIAN_S = 0.7  # the simulated observers' first-viewing reaction lag (analysis.simulation.observers' default)
SPEAKING = ((0.0, 14.0),)  # the avatar speaks in the first 14 s of each 30 s clip


@pytest.fixture(scope="module")
def review(tmp_path_factory):
    from analysis.report.write import build_report
    from analysis.results import ReportSettings
    from analysis.simulation.observers import ObserverModel, write_logs
    from stimuli.design.schedule import ScheduleParams
    from stimuli.synthetic import write_key

    root = tmp_path_factory.mktemp("review")
    key = write_key(root / "key" / "key.json", n_items=4, versions=2, duration_s=30.0,
                    params=ScheduleParams(count=4, catch=2, min_duration=1.5, max_duration=3.0, min_gap=1.5),
                    conditions=("model", "control"), speaking=SPEAKING)
    m = ObserverModel()
    assert m.first.lag_median_s == LAG_MEDIAN_S
    hits = (("model", 0.3), ("control", 0.9))
    model = replace(m, first=replace(m.first, condition_hit_prob=hits),
                    repeated=replace(m.repeated, condition_hit_prob=hits))
    logs = root / "logs"
    write_logs(key, logs, 10, model, seed=5)
    careless = replace(model, first=replace(model.first, catch_hit_prob=0.0),
                       repeated=replace(model.repeated, catch_hit_prob=0.0))
    write_logs(key, logs, 1, careless, seed=6, codes=["S011"])

    def address(recs):
        recs[0]["data"]["address"] = "5be1c0ffee5be1c0"
        return recs

    def silent(recs):
        recs[0]["data"]["audio"] = {"required": False, "device": None}
        return recs

    for code in ("S001", "S002"):
        rewrite(log_of(logs, code), address)
    rewrite(log_of(logs, "S003"), silent)
    settings = ReportSettings(n_pb=0, n_boot=200, include_silent=True, lag_rule="practice-median")
    stats = build_report(root / "key", [logs], root / "report", settings)
    return root / "report", stats


def test_the_report_is_valid_html(review):
    html5lib = need_module("html5lib")  # in the test extra
    folder, _ = review
    parser = html5lib.HTMLParser(strict=True)
    parser.parse((folder / "report.html").read_bytes())  # raises ParseError on the first error
    with pytest.raises(html5lib.html5parser.ParseError):  # the parser does catch what issue 36 found
        html5lib.HTMLParser(strict=True).parse("<!DOCTYPE html><html><head><title>t</title></head>"
                                               "<body><table><tr><td>p < .001</td></tr></table></body></html>")


def test_silent_sessions_attention_rule_and_duplicates_are_stated_before_any_number(review):
    folder, stats = review
    html = (folder / "report.html").read_text()
    top = html[:html.index("<h2>Summary</h2>")]
    assert "1 session(s) recorded without sound are included" in top and "S003 session 1" in top
    assert "Attention rule (preregistered in the plan)" in top and "S011" in top
    assert "Possible duplicates" in top and "S001, S002" in top
    left = stats["data"]["excluded_participants"]
    assert list(left) == ["S011"] and "catch" in left["S011"]


def test_results_with_and_without_the_exclusions(review):
    _, stats = review
    rows = pd.DataFrame(stats["exclusions"]["rows"])
    n = rows.groupby("variant")["participants"].first().to_dict()
    assert n == {"as planned": 10, "without the attention rule": 11, "without possible duplicates": 9}
    assert set(rows["condition"]) == {"model", "control"}
    back = rows[rows["variant"] == "without the attention rule"]["change"].iloc[0]
    out = rows[rows["variant"] == "without possible duplicates"]["change"].iloc[0]
    assert "S011" in back and "S002" in out and "S001" not in out


def test_the_sensitivity_table_holds_each_planned_test_under_every_method(review):
    folder, stats = review
    sens = pd.DataFrame(stats["sensitivity"]["rows"])
    assert set(zip(sens["condition"], sens["contrast"], strict=True)) == {
        (c, k) for c in ("model", "control") for k in ("first", "repeated", "repeated - first")}
    for method in ("t", "boot", "lmm"):
        assert sens[f"{method}_verdict"].notna().all(), method
    control = sens.set_index(["condition", "contrast"]).loc[("control", "first")]
    # control intervals noticed 0.9 of the time: every method puts the difference far above the margin
    assert control["t_ci90_low"] > 0.1 and control["boot_ci90_low"] > 0.1 and control["lmm_ci90_low"] > 0.1
    assert control["glmm_p"] < 0.001 and control["glmm_estimate"] > 0
    html = (folder / "report.html").read_text()
    assert "Sensitivity: the planned tests under every model" in html
    for name in ("t test: verdict", "bootstrap: verdict", "LMM: verdict", "GLMM: segment difference"):
        assert f"<th>{name}</th>" in html, name


def test_headlines_are_per_condition_and_say_how_firm_they_are(review):
    folder, _ = review
    html = (folder / "report.html").read_text()
    summary = html[html.index("<h2>Summary</h2>"):html.index("<h2>Settings</h2>")]
    for cond in ("model", "control"):
        for phase in ("first", "repeated"):
            head = f"<strong>{cond}, {phase} viewing</strong>"
            assert head in summary, head
            bullet = summary[summary.index(head):].split("</li>")[0]
            assert "Firmness" in bullet or "Firm: every method and lag agree" in bullet, bullet


def test_pooled_numbers_name_the_conditions_they_pool(review):
    folder, stats = review
    html = (folder / "report.html").read_text()
    assert "<h3>Tests (all predicted intervals, pooled over model, control)</h3>" in html
    pooled = [t for t in stats["text"] if "detection (M =" in t]
    assert pooled and all(t.startswith("All predicted intervals, pooled over model and control: ") for t in pooled)
    for fig in ("paired", "distributions"):
        caption = re.search(rf'<figure id="{fig}">.*?<figcaption>(.*?)</figcaption>', html, re.S)
        assert caption and "pools the predicted intervals of model and control" in caption.group(1), fig


def test_the_lag_is_set_by_the_rule_from_the_practice_clips(review):
    folder, stats = review
    lag = stats["lag"]
    assert lag["rule"] == "practice-median" and lag["practice_hits"] >= 5
    assert abs(lag["practice_median_s"] - LAG_MEDIAN_S) < 0.2  # the simulated observers' reaction lag
    assert stats["settings"]["lag_s"] == pytest.approx(lag["lag_s"])
    assert "set by the plan's rule: the median first-viewing hit latency of the practice clips" in \
        (folder / "report.html").read_text()


def test_detection_by_speech_state_adds_up_to_the_whole(review):
    """Each state's scored time per condition and viewing sums to that condition's predicted time
    in condition_scores.csv (scored apart, by analysis.scoring.table) over the participants analysed; both
    states hold predicted time, so the GLMM with speech state is fitted."""
    folder, stats = review
    states = pd.DataFrame(stats["speech_states"]["rows"])
    assert set(states["state"]) == {"speaking", "listening"}
    cond = pd.read_csv(folder / "tables" / "condition_scores.csv")
    cond = cond[~cond["participant"].isin(list(stats["data"]["excluded_participants"]))]
    whole = cond.groupby(["condition", "phase"])["predicted_s"].sum()
    parts = states[states["type"] != "captured"].groupby(["type", "phase"])["time_s"].sum()
    for (c, phase), total in whole.items():
        assert parts[(c, phase)] == pytest.approx(total, abs=1e-6), (c, phase)
    html = (folder / "report.html").read_text()
    assert "The GLMM with speech state" in html and "listening - speaking" in html


def test_the_form_a_reviewer_expects(review):
    folder, stats = review
    html = (folder / "report.html").read_text()
    assert "chi2(" not in html and "χ²(" in html
    assert "95% CI of the OR" in html and "||" not in html
    assert "<th>t_t</th>" not in html and "<th>w_V</th>" not in html and "<th>Wilcoxon V</th>" in html
    assert "<th>TOST p (Holm)</th>" in html and "<th>minimum-effect p (Holm)</th>" in html
    assert "Only 4 items" in html and "poorly determined" in html
    assert "cluster-robust" in html
    json.dumps(stats)  # the numbers document is plain JSON


def test_a_verdict_that_turns_with_the_lag_or_the_method_says_so():
    """The issue's case: model, first viewing, 'not equivalent' at 0.5 s and undecided from 0.6 s;
    the bootstrap's 95% CI includes 0 where the t test rejects."""
    from analysis.results import ReportSettings
    from analysis.sensitivity import _judge

    s = ReportSettings(lag_s=0.5, margin=0.05)
    lags = pd.DataFrame({"lag_s": [0.3, 0.4, 0.5, 0.6, 0.7], "phase": "first", "condition": "model",
                         "verdict": ["not equivalent"] * 3 + ["undecided"] * 2, "side": ["above"] * 3 + [""] * 2})
    row = {"condition": "model", "contrast": "first", "t_ci90_low": 0.06, "t_ci90_high": 0.2, "t_p": 0.01,
           "boot_ci90_low": 0.06, "boot_ci90_high": 0.2, "boot_excludes_0": False}
    out = _judge(dict(row), s, lags)
    assert out["lags"] == "undecided at 0.6 s, undecided at 0.7 s"
    assert not out["agree"] and "bootstrap: no" in out["note"] and "t test: yes" in out["note"]
    steady = _judge({**row, "boot_excludes_0": True}, s, lags.assign(verdict="not equivalent", side="above"))
    assert steady["agree"] and steady["lags"] == "" and steady["note"] == ""
