"""``python -m analysis simulate`` and ``report`` end to end on a synthetic key."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pandas as pd
import pytest

from stimuli.synthetic import write_key


def run(*args):
    return subprocess.run([sys.executable, "-m", "analysis", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    write_key(root / "key" / "key.json", n_items=6)
    out = run("simulate", "--key", root / "key", "--participants", 10, "--out", root / "logs", "--seed", 2, "-q")
    assert out.returncode == 0, out.stderr
    return root


def test_report_writes_html_tables_and_stats(study, tmp_path):
    from scipy.stats import ttest_rel

    # one more participant whose session was cut short in the middle of a record
    out = run("simulate", "--key", study / "key", "--participants", 1, "--first", 11, "--out", tmp_path / "more", "-q")
    assert out.returncode == 0, out.stderr
    log = next((tmp_path / "more").rglob("*.jsonl"))
    text = log.read_text()
    log.write_text(text[: text.index('"event":"clip_start"', len(text) // 2) + 30])
    rep = tmp_path / "report"
    out = run("report", "--key", study / "key", "--logs", study / "logs", tmp_path / "more", "--out", rep,
              "--pb-sims", 0, "--bootstrap", 200, "--min-catch-hit-rate", 0.5)
    assert out.returncode == 0, out.stderr
    stats = json.loads((rep / "stats.json").read_text())
    assert stats["format"] == "facestudy.report" and stats["settings"]["margin"] == 0.05
    import statsmodels

    assert stats["versions"]["statsmodels"] == statsmodels.__version__
    assert stats["data"]["participants"] == 11 and len(stats["data"]["truncated"]) == 1
    assert stats["data"]["incomplete"] == ["S011 session 1"]
    assert stats["data"]["sessions"] == 11 and stats["data"]["log_files"] == 11
    scores = pd.read_csv(rep / "tables" / "scores.csv", keep_default_na=False)
    complete = scores[scores["participant"] != "S011"]
    assert len(complete) == 10 * 6 * 2 and (complete["excluded"] == "").all()
    assert set(complete.groupby(["participant", "stimulus", "phase"]).size()) == {1}
    # the reported first-viewing t test, recomputed from the participant table
    parts = pd.read_csv(rep / "tables" / "participants.csv")
    first = parts[parts["phase"] == "first"]
    ref = ttest_rel(first["detection"], first["ambiguity"])
    row = next(r for r in stats["tests"] if r["contrast"] == "first")
    assert row["t_t"] == pytest.approx(ref.statistic) and row["t_p"] == pytest.approx(ref.pvalue)
    assert row["n"] == len(first)
    assert re.search(r"t\(\d+\) = \S+, p [<=] \.\d{3}", " ".join(stats["text"]))
    assert "90% CI" in " ".join(stats["text"])
    mm = stats["mixed_model"]
    assert mm["n_participants"] == len(set(first["participant"])) and mm["n_items"] == 6
    slopes = {f"slope: {c} - captured" for c in mm["random_slopes"]}
    assert {"participant", "item", "residual"} | slopes == set(mm["variance"])
    # these participants' detection varies (hit probabilities Beta-distributed, concentration 20): the
    # fit at its maximum keeps the slope (a fit stuck at a bound would drop it as singular)
    assert mm["random_slopes"] == ["model"] and mm["fallback"] is None
    assert mm["variance"]["slope: model - captured"] > 1e-3 and stats["glmm"]["random_slopes"] == ["model"]
    assert {r["resampled"] for r in stats["bootstrap"]} == {"participants", "participants and clips"}
    html = (rep / "report.html").read_text()
    # the summary, six figures of the whole study, the per-item rates, and one timeline per clip
    assert html.count('src="data:image/png;base64,') == 1 + 6 + 1 + 6
    assert "Holm" in html and "statsmodels" in html
    assert "in 11 scored sessions" in html and "(11 log files)" in html and "incomplete sessions:\n1;" in html
    assert "Clip viewings not scored: " in html and "{" not in html.split("Clip viewings not scored: ")[1][:80]
    for name in ("tests", "participants", "bootstrap", "lag_sweep", "catch", "marks", "mixed_model", "power",
                 "observer_estimates"):
        assert (rep / "tables" / f"{name}.csv").is_file(), name
    # a second report into the same folder replaces the first
    assert run("report", "--key", study / "key", "--logs", study / "logs", "--out", rep, "--bootstrap", 100,
               "--pb-sims", 0).returncode == 0
    assert json.loads((rep / "stats.json").read_text())["data"]["participants"] == 10


def test_report_refuses_a_folder_that_is_not_a_report(study, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    out = run("report", "--pb-sims", 0, "--key", study / "key", "--logs", study / "logs", "--out", tmp_path,
              "--bootstrap", 100)
    assert out.returncode == 1 and "holds no earlier report" in out.stderr
    assert (tmp_path / "notes.txt").read_text() == "mine" and not (tmp_path / "report.html").exists()


def test_a_log_of_another_build_is_excluded_or_refused_when_strict(study, tmp_path):
    write_key(tmp_path / "other" / "key.json", n_items=6, seed=99)
    assert run("simulate", "--key", tmp_path / "other", "--participants", 1, "--out", tmp_path / "logs",
               "-q").returncode == 0
    out = run("report", "--pb-sims", 0, "--key", study / "key", "--logs", study / "logs", tmp_path / "logs", "--out",
              tmp_path / "rep", "--strict")
    assert out.returncode == 1 and "another build" in out.stderr and "S001" in out.stderr
    assert not (tmp_path / "rep").exists()
    out = run("report", "--pb-sims", 0, "--key", study / "key", "--logs", study / "logs", tmp_path / "logs", "--out",
              tmp_path / "rep", "--bootstrap", 100)
    assert out.returncode == 0, out.stderr
    stats = json.loads((tmp_path / "rep" / "stats.json").read_text())
    (x,) = stats["data"]["excluded_sessions"]
    assert x["files"] == [str(next((tmp_path / "logs" / "S001").glob("*.jsonl")))] and "another build" in x["reason"]
    assert "another build" in (tmp_path / "rep" / "report.html").read_text()


def test_a_study_with_only_a_first_viewing_is_reported(tmp_path):
    from analysis.report.write import ReportSettings, build_report
    from analysis.simulation.observers import ObserverModel, write_logs

    key = write_key(tmp_path / "key.json", n_items=3)
    write_logs(key, tmp_path / "logs", 6, ObserverModel(), seed=1, phases=("first",))
    stats = build_report(tmp_path / "key.json", tmp_path / "logs", tmp_path / "rep", ReportSettings(n_pb=0, n_boot=100))
    assert [r["contrast"] for r in stats["tests"]] == ["first"]
    assert "needs at least 2 participants, 2 items and both phases" in stats["mixed_model"]["not_fitted"]
    assert "needs at least 2 participants, 2 items and both phases" in stats["glmm"]["not_fitted"]
    scores = pd.read_csv(tmp_path / "rep" / "tables" / "scores.csv", keep_default_na=False)
    assert set(scores["phase"]) == {"first"} and (scores["excluded"] == "").all()  # no "repeated" rows at all
    assert json.loads((tmp_path / "rep" / "stats.json").read_text())["bootstrap"][0]["estimate"] is not None


def test_a_bundle_of_another_build_is_refused(study, tmp_path):
    from stimuli.bundle.manifest import Stimulus, manifest_document, write_manifest

    (tmp_path / "bundle").mkdir()
    clip = Stimulus("sx", "c01", "clips/sx.mp4", 10.0, 300, 30.0, "0" * 64, 1000)
    write_manifest(tmp_path / "bundle", manifest_document("synthetic", [clip], [{"group": 1, "stimuli": ["sx"]}]))
    out = run("report", "--key", study / "key", "--logs", study / "logs", "--bundle", tmp_path / "bundle",
              "--pb-sims", 0, "--out", tmp_path / "rep")
    assert out.returncode == 1 and "different builds" in out.stderr and not (tmp_path / "rep").exists()


def test_settings_out_of_range_are_named(study, tmp_path):
    out = run("report", "--key", study / "key", "--logs", study / "logs", "--out", tmp_path / "rep", "--lag", -0.5,
              "--pb-sims", 0, "--margin", 0, "--min-catch-hit-rate", 1.5)
    assert out.returncode == 1 and not (tmp_path / "rep").exists()
    for name in ("lag_s = -0.5", "margin = 0.0", "min_catch_hit_rate = 1.5"):
        assert name in out.stderr, name
