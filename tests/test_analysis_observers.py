"""Simulated observers: logs in the app's format, parameters recovered by the analysis, power,
and the cluster bootstrap on data with known structure."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.synthetic import write_key


@pytest.fixture(scope="module")
def key(tmp_path_factory):
    return write_key(tmp_path_factory.mktemp("key") / "key.json", n_items=10)


def test_written_logs_read_back_and_pass_the_loader(tmp_path):
    from analysis.scoring.load import load_sessions
    from analysis.simulation.observers import ObserverModel, simulate, write_logs
    from study_app.protocol.log import read_log

    key = write_key(tmp_path / "key.json", n_items=10)
    paths = write_logs(key, tmp_path / "logs", 3, ObserverModel(), seed=5)
    assert len(paths) == 3 and all(p.parent.name == p.name.split("-")[0] for p in paths)
    logs = [read_log(p) for p in paths]  # the app's reader validates every record
    s = load_sessions(tmp_path / "key.json", tmp_path / "logs")
    assert not s.incomplete and len(s.logs) == 3
    events = [r["event"] for r in logs[0].records]
    assert events[:3] == ["session_start", "consent", "instructions"] and events[-1] == "session_end"
    assert logs[0].records[0]["data"]["simulated_observer"]["seed"] == 5
    # the same seed gives the same marks in memory and on disk
    mem = simulate(key, 3, ObserverModel(), seed=5)
    strip = lambda recs: [(r["event"], r["clip"], r["media_time_us"], r["data"]) for r in recs]  # noqa: E731
    assert strip(mem[0].records) == strip(logs[0].records)
    # first-viewing presses are at frame times, releases after presses
    fps = next(iter(key.entries.values())).fps
    for r in logs[0].records:
        if r["event"] == "mark_press":
            assert r["media_time_us"] == pytest.approx(round(round(r["media_time_us"] * fps / 1e6) / fps * 1e6), abs=1)


def test_known_parameters_are_recovered(key):
    """60 observers x 10 clips x 2 phases; tolerances: hit probability +-0.04, false alarms per
    minute +-15%, median lag +-0.05 s (frames are 1/30 s; in the repeated viewing from the half of
    the stretches set while the clip played), median hold +-10%."""
    from analysis.models.estimates import estimate_parameters
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import score_table
    from analysis.simulation.observers import ObserverModel, PhaseModel, simulate

    model = ObserverModel(first=PhaseModel(hit_prob=0.55, false_alarms_per_min=2.0, lag_median_s=0.8,
                                           hold_median_s=1.0),
                          repeated=PhaseModel(hit_prob=0.8, false_alarms_per_min=0.8, lag_median_s=0.35,
                                              hold_median_s=0.7, live_share=0.5))
    logs = simulate(key, 60, model, seed=11)
    scores = score_table(Sessions(key, logs))
    est = estimate_parameters(scores, logs, key).set_index("phase")
    for phase in ("first", "repeated"):
        m, e = model.phase(phase), est.loc[phase]
        assert e["hit_prob"] == pytest.approx(m.hit_prob, abs=0.04), phase
        assert e["false_alarms_per_min"] == pytest.approx(m.false_alarms_per_min, rel=0.15), phase
        assert e["lag_median_s"] == pytest.approx(m.lag_median_s, abs=0.05), phase
        assert e["hold_median_s"] == pytest.approx(m.hold_median_s, rel=0.10), phase
        # the raw hit rate is inflated by chance marks; the correction brings it down to the truth
        assert e["hit_rate"] > e["hit_prob"]


def test_null_observers_mark_predicted_and_captured_time_alike(key):
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import participant_table, score_table
    from analysis.simulation.observers import ObserverModel, PhaseModel, simulate
    from analysis.stats import compare

    null = ObserverModel(first=PhaseModel(hit_prob=0.0, catch_hit_prob=0.9),
                         repeated=PhaseModel(hit_prob=0.0, false_alarms_per_min=1.0))
    parts = participant_table(score_table(Sessions(key, simulate(key, 80, null, seed=2))))
    t = compare(parts, margin=0.05).set_index("contrast")
    diff = t.loc["first", "t_mean_diff"]
    assert bool(t.loc["first", "tost_equivalent"]) and abs(diff) < 0.01, diff


def test_vectorised_tost_equals_the_reports_tost():
    from analysis.simulation.power import tost_reject
    from analysis.stats import tost_paired

    rng = np.random.default_rng(0)
    samples = rng.normal(0.01, 0.05, size=(200, 12))
    fast = tost_reject(samples, 0.04)
    slow = np.array([tost_paired(s, np.zeros_like(s), 0.04).equivalent for s in samples])
    assert (fast == slow).all() and 0 < fast.mean() < 1


def test_simulated_power_agrees_with_the_analytic_formula():
    from analysis.simulation.power import participants_needed, tost_power_analytic, tost_power_simulated

    pool = np.random.default_rng(1).normal(0.0, 0.06, 20000)  # a large normal pool
    sim = tost_power_simulated(pool, [8, 16, 32], 0.05, n_sim=4000, seed=3)
    for row in sim.itertuples():
        assert row.power == pytest.approx(tost_power_analytic(row.n, 0.06, 0.05), abs=0.05)
    n = participants_needed(0.06, 0.05)
    assert tost_power_analytic(n, 0.06, 0.05) >= 0.8 > tost_power_analytic(n - 1, 0.06, 0.05)
    assert tost_power_analytic(50, 0.06, 0.05, true_diff=0.06) == 0.0  # outside the margin


def test_power_analysis_of_a_study(key):
    from analysis.simulation.observers import ObserverModel, PhaseModel
    from analysis.simulation.power import power_analysis

    null = ObserverModel(first=PhaseModel(hit_prob=0.0), repeated=PhaseModel(hit_prob=0.0))
    r = power_analysis(key, null, margin=0.05, ns=(4, 12, 24), pool=120, n_sim=1000, seed=0)
    curve = r["curve"]
    assert list(curve["n"]) == [4, 12, 24] and curve["power"].is_monotonic_increasing
    assert r["n_needed_analytic"] is not None and r["pool_sd_difference"] > 0


def test_two_way_bootstrap_is_wider_when_clips_differ(key):
    from analysis.models.bootstrap import cluster_bootstrap
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import participant_table, score_table
    from analysis.simulation.observers import ObserverModel, simulate

    scores = score_table(Sessions(key, simulate(key, 30, ObserverModel(item_sd=1.2), seed=4)))
    by_p = cluster_bootstrap(scores, by="participant", n_boot=1000, seed=1).set_index("statistic")
    by_pi = cluster_bootstrap(scores, by="participant+item", n_boot=1000, seed=1).set_index("statistic")
    parts = participant_table(scores)
    mean_first = parts.loc[parts["phase"] == "first", "difference"].mean()
    assert by_p.loc["first", "estimate"] == pytest.approx(mean_first)
    for s in ("first", "repeated"):
        assert by_p.loc[s, "ci_low"] < by_p.loc[s, "estimate"] < by_p.loc[s, "ci_high"]
        assert (by_pi.loc[s, "ci_high"] - by_pi.loc[s, "ci_low"]) > (by_p.loc[s, "ci_high"] - by_p.loc[s, "ci_low"])
    with pytest.raises(ValueError, match="by must be"):
        cluster_bootstrap(scores, by="clip")


def test_input_plans_match_the_simulated_logs_and_bad_plans_are_refused(tmp_path, key):
    import json
    import math

    from analysis.scoring.intervals import normalize
    from analysis.scoring.viewings import first_viewing_marks, repeated_viewing_marks
    from analysis.simulation.observers import ObserverModel, simulate, write_plans
    from study_app.protocol.input_plan import read_input_plan

    (path,) = write_plans(key, tmp_path, ["P003"], ObserverModel(), seed=4)
    plan = read_input_plan(path)
    (log,) = simulate(key, 1, ObserverModel(), seed=4, codes=["P003"])  # the same observer, as a log
    for sid, phases in plan["marks"].items():
        if key.entries[sid].practice:
            continue
        fps, dur = key.entries[sid].fps, key.entries[sid].duration_s
        # the log holds frame times (the frame on screen); marks a frame apart or less merge there
        quantised = normalize((math.floor(a * fps + 1e-9) / fps, dur if b >= dur else math.floor(b * fps + 1e-9) / fps)
                              for a, b in phases["first"])
        assert np.allclose(first_viewing_marks(log.records, sid), quantised, atol=1e-6)
        assert np.allclose(repeated_viewing_marks(log.records, sid), phases["repeated"], atol=1e-6)
    doc = json.loads(path.read_text())
    doc["marks"][next(iter(doc["marks"]))]["first"] = [[3.0, 2.0]]
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="start < end"):
        read_input_plan(path)
    path.write_text("{}")
    with pytest.raises(ValueError, match="not an input plan"):
        read_input_plan(path)
