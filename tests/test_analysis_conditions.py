"""Scoring per condition: detection (eq. 7) with P = one condition's intervals, checked against an
independent sampling count; simulated observers with a hit probability per condition and its
recovery; per-condition tests; one condition gives today's numbers."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.design.schedule import ScheduleParams
from stimuli.synthetic import write_key

PARAMS = ScheduleParams(count=2, catch=1, min_duration=1.5, max_duration=3.0, min_gap=1.5)


def _sampled(marks, intervals, excluded, lag, duration, step=1e-3):
    """|P ∩ U| and |P| by sampling every millisecond (independent of analysis.scoring.intervals)."""
    t = np.arange(0, duration, step) + step / 2

    def inside(ivs):
        m = np.zeros(len(t), bool)
        for a, b in ivs:
            m |= (t >= a) & (t < b)
        return m
    p = inside(intervals) & ~inside(excluded)
    u = inside([(a - lag, b - lag) for a, b in marks])
    return (p & u).sum() * step, p.sum() * step


def test_detection_per_condition_equals_a_sampling_count(three):
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import condition_scores, score_table
    from analysis.simulation.observers import ObserverModel, simulate

    assert three.conditions == ("lstm", "ridge", "control")
    logs = simulate(three, 4, ObserverModel(), seed=3)
    sessions = Sessions(three, logs)
    lag = 0.5
    cs = condition_scores(sessions, lag=lag)
    scores = score_table(sessions, lag=lag)
    assert set(cs["condition"]) == {"lstm", "ridge", "control"}
    from analysis.scoring.viewings import first_viewing_marks

    checked = 0
    for log in logs[:2]:
        for row in cs[(cs["participant"] == log.participant) & (cs["phase"] == "first")].itertuples():
            e = three.entries[row.stimulus]
            recs = [r for r in log.records if r.get("clip") == row.stimulus]
            marks = first_viewing_marks(recs, row.stimulus)
            mine = [(i.start_s, i.end_s) for i in e.predicted if i.condition == row.condition]
            others = [(i.start_s, i.end_s) for i in e.predicted if i.condition != row.condition]
            excluded = [(i.start_s, i.end_s) for i in e.transitions] + others + \
                [(c.start_s, min(e.duration_s, c.end_s + 1.5)) for c in e.catch]
            pm, p = _sampled(marks, mine, excluded, lag, e.duration_s)
            assert row.predicted_s == pytest.approx(p, abs=5e-3)
            assert row.predicted_marked_s == pytest.approx(pm, abs=5e-3)
            checked += 1
    assert checked >= 20
    # P of the conditions together is the pooled P: the per-condition times add up
    a = cs.groupby(["participant", "stimulus", "phase"])["predicted_s"].sum()
    b = scores[scores["excluded"] == ""].set_index(["participant", "stimulus", "phase"])["predicted_s"]
    np.testing.assert_allclose(a.sort_index().to_numpy(), b.sort_index().to_numpy(), atol=1e-9)


def test_hit_probability_per_condition_is_recovered(three):
    """60 observers; each condition's hit probability within +-0.05 of the model's."""
    from dataclasses import replace

    from analysis.models.estimates import estimate_parameters
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import condition_scores, score_table
    from analysis.simulation.observers import ObserverModel, simulate

    m = ObserverModel()
    hits = (("lstm", 0.3), ("ridge", 0.5), ("control", 0.9))
    model = replace(m, first=replace(m.first, condition_hit_prob=hits),
                    repeated=replace(m.repeated, condition_hit_prob=hits))
    logs = simulate(three, 60, model, seed=8)
    s = Sessions(three, logs)
    est = estimate_parameters(score_table(s), logs, three, cond_scores=condition_scores(s))
    for phase in ("first", "repeated"):
        for cond, p in hits:
            row = est[(est["phase"] == phase) & (est["condition"] == cond)].iloc[0]
            assert row["hit_prob"] == pytest.approx(p, abs=0.05), (phase, cond)


def test_report_tests_each_condition_and_pair_and_shows_the_figure(three, three_path, tmp_path):
    from dataclasses import replace

    from analysis.report.write import build_report
    from analysis.results import ReportSettings
    from analysis.simulation.observers import ObserverModel, write_logs

    m = ObserverModel()
    hits = (("lstm", 0.2), ("ridge", 0.2), ("control", 0.95))
    model = replace(m, first=replace(m.first, condition_hit_prob=hits),
                    repeated=replace(m.repeated, condition_hit_prob=hits))
    write_logs(three, tmp_path / "logs", 12, model, seed=2)
    stats = build_report(three_path, [tmp_path / "logs"], tmp_path / "report", ReportSettings(n_pb=0, n_boot=200))
    c = stats["conditions"]
    assert c["names"] == ["lstm", "ridge", "control"]
    summary = {(r["condition"], r["phase"]): r for r in c["summary"]}
    # hit probabilities 0.95 against 0.2, a mark covering about half its interval: a difference in
    # detection of about 0.35 expected; 12 observers' sampling leaves it above 0.2
    assert summary[("control", "first")]["detection"] > summary[("lstm", "first")]["detection"] + 0.2
    pairs = {(r["condition_x"], r["condition_y"], r["phase"]): r for r in c["pairs"]}
    assert pairs[("lstm", "control", "first")]["t_p_holm"] < 0.01
    assert len(pairs) == 6  # 3 pairs x 2 phases
    tests = [r for r in c["tests"] if r["contrast"] == "first"]
    assert [r["condition"] for r in tests] == ["lstm", "ridge", "control"]
    assert any("control vs" in t or "vs control" in t for t in c["text"])
    html = (tmp_path / "report" / "report.html").read_text()
    assert 'id="summary"' in html and "<h3>Conditions</h3>" in html
    import pandas as pd

    tidy = pd.read_csv(tmp_path / "report" / "tables" / "condition_scores.csv")
    assert set(tidy["condition"]) == {"lstm", "ridge", "control"}


def test_one_condition_gives_the_numbers_of_the_pooled_analysis(tmp_path):
    import pandas as pd

    from analysis.scoring.load import Sessions
    from analysis.scoring.table import (
        condition_participant_table,
        condition_scores,
        participant_table,
        score_table,
        single_condition_scores,
    )
    from analysis.simulation.observers import ObserverModel, simulate
    from analysis.stats import compare, compare_conditions

    key = write_key(tmp_path / "key.json", n_items=6, params=PARAMS)
    assert key.conditions == ("model",)
    logs = simulate(key, 8, ObserverModel(), seed=4)
    s = Sessions(key, logs)
    scores = score_table(s)
    parts = participant_table(scores)
    computed = condition_scores(s)
    derived = single_condition_scores(scores, "model")  # what the report uses with one condition
    pd.testing.assert_frame_equal(derived, computed.astype(derived.dtypes.to_dict()), check_exact=False, rtol=1e-12)
    conds = condition_participant_table(computed, scores, conditions=key.conditions)
    a = parts.set_index(["participant", "phase"]).sort_index()
    b = conds.set_index(["participant", "phase"]).sort_index()
    for col in ("detection", "ambiguity", "difference", "dprime", "event_hit_rate"):
        np.testing.assert_allclose(b[col].to_numpy(), a[col].to_numpy(), rtol=1e-12, err_msg=col)
    t1 = compare(parts, margin=0.1)
    t2 = compare_conditions(conds, margin=0.1)
    for col in ("t_t", "t_p", "t_p_holm", "w_p", "tost_p", "tost_p_holm"):
        np.testing.assert_allclose(t2[col].to_numpy(), t1[col].to_numpy(), rtol=1e-12, err_msg=col)


def test_bootstrap_per_condition(three, tmp_path):
    """Each condition's point estimate is the mean over participants of its detection minus the
    ambiguity on the viewings that show it (summed here from the per-viewing rows); the CIs hold
    it and the control's lies above the model's; one condition of a one-condition key reproduces
    the pooled bootstrap."""
    from dataclasses import replace

    import pandas as pd

    from analysis.models.bootstrap import cluster_bootstrap, condition_bootstrap
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import condition_scores, score_table
    from analysis.simulation.observers import ObserverModel, simulate

    m = ObserverModel()
    hits = (("lstm", 0.2), ("ridge", 0.4), ("control", 0.95))
    model = replace(m, first=replace(m.first, condition_hit_prob=hits),
                    repeated=replace(m.repeated, condition_hit_prob=hits))
    s = Sessions(three, simulate(three, 15, model, seed=6))
    scores, cs = score_table(s), condition_scores(s)
    boot = condition_bootstrap(cs, scores, three.conditions, n_boot=300, seed=1)
    assert set(boot["condition"]) == {"lstm", "ridge", "control"}
    for cond in three.conditions:
        for phase in ("first", "repeated"):
            c = cs[(cs["condition"] == cond) & (cs["phase"] == phase)]
            sc = scores[(scores["phase"] == phase) & (scores["excluded"] == "")].set_index(["participant", "stimulus"])
            per = []
            for pid, g in c.groupby("participant"):
                cap = sc.loc[[(pid, sid) for sid in g["stimulus"]]]
                per.append(g["predicted_marked_s"].sum() / g["predicted_s"].sum()
                           - cap["captured_marked_s"].sum() / cap["captured_s"].sum())
            row = boot[(boot["condition"] == cond) & (boot["statistic"] == phase)
                       & (boot["resampled"] == "participants")].iloc[0]
            assert row["estimate"] == pytest.approx(np.mean(per), abs=1e-12)
            assert row["ci_low"] <= row["estimate"] <= row["ci_high"]
    first = boot[(boot["statistic"] == "first") & (boot["resampled"] == "participants")].set_index("condition")
    assert first.loc["control", "ci_low"] > first.loc["lstm", "ci_high"]
    # one condition: the pooled bootstrap, number for number
    from analysis.scoring.table import single_condition_scores

    (tmp_path / "one").mkdir()
    one = write_key(tmp_path / "one" / "key.json", n_items=6, params=PARAMS)
    s1 = Sessions(one, simulate(one, 10, ObserverModel(), seed=2))
    sc1 = score_table(s1)
    a = condition_bootstrap(single_condition_scores(sc1, "model"), sc1, ("model",), n_boot=300, seed=1)
    b = pd.concat([cluster_bootstrap(sc1, by=by, n_boot=300, seed=1) for by in ("participant", "participant+item")],
                  ignore_index=True)
    np.testing.assert_allclose(a[["estimate", "ci_low", "ci_high"]].to_numpy(),
                               b[["estimate", "ci_low", "ci_high"]].to_numpy(), rtol=1e-12)


def _rates_frames(slope_sd: dict, n_participants=30, n_items=8, seed=0):
    """Score and condition-score frames (the columns analysis.models.mixed reads) drawn from the model
    rate = base + condition effect + participant intercept + participant x condition slope
    + clip intercept + noise; a slope sd of 0 makes that condition's per-participant mean
    difference from the captured time the same for everyone (exactly, per phase)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    effect = {"lstm": 0.10, "control": 0.35}
    rows, cond = [], []
    item_fx = rng.normal(0, 0.03, n_items)
    for p in range(n_participants):
        u = rng.normal(0, 0.05)
        slope = {c: rng.normal(0, sd) for c, sd in slope_sd.items()}
        for i in range(n_items):
            for phase, rep in (("first", 0.0), ("repeated", 0.05)):
                base = 0.10 + u + item_fx[i] + rep
                rows.append({"participant": f"P{p:03d}", "item": f"i{i}", "stimulus": f"s{i}", "phase": phase,
                             "excluded": "", "ambiguity": base + rng.normal(0, 0.05), "detection": np.nan})
                for c in slope_sd:
                    cond.append({"participant": f"P{p:03d}", "item": f"i{i}", "stimulus": f"s{i}", "phase": phase,
                                 "condition": c, "detection": base + effect[c] + slope[c] + rng.normal(0, 0.05)})
    scores, cs = pd.DataFrame(rows), pd.DataFrame(cond)
    for c, sd in slope_sd.items():
        if sd == 0:  # remove every participant's own mean difference: nothing left for a slope
            amb = scores.groupby(["participant", "phase"])["ambiguity"].mean()
            sel = cs["condition"] == c
            diff = cs[sel].groupby(["participant", "phase"])["detection"].mean() - amb
            centre = diff - diff.groupby("phase").transform("mean")
            cs.loc[sel, "detection"] -= centre.loc[list(zip(cs.loc[sel, "participant"], cs.loc[sel, "phase"],
                                                                strict=True))].to_numpy()
    return scores, cs


def test_mixed_model_fits_a_random_slope_per_condition():
    from analysis.models.mixed import mixed_model

    scores, cs = _rates_frames({"lstm": 0.08, "control": 0.15})
    m = mixed_model(scores, cs)
    assert m.slopes == ["lstm", "control"] and m.fallback is None and m.converged
    assert m.formula == ('rate ~ type * phase + (1 | participant) + (0 + dummy(type, "lstm") | participant) + '
                         '(0 + dummy(type, "control") | participant) + (1 | item)')
    # drawn: slope sd 0.08 and 0.15 over 30 participants; the estimates lie near them
    assert np.sqrt(m.variance["slope: lstm - captured"]) == pytest.approx(0.08, rel=0.35)
    assert np.sqrt(m.variance["slope: control - captured"]) == pytest.approx(0.15, rel=0.35)
    fixed = m.fixed.set_index("term")["coef"]
    assert fixed["lstm - captured (first viewing)"] == pytest.approx(0.10, abs=0.05)
    assert fixed["control - captured (first viewing)"] == pytest.approx(0.35, abs=0.07)
    assert abs(fixed["interaction: change of control - captured in the repeated viewing"]) < 0.03


def test_mixed_model_drops_a_singular_slope_and_says_so():
    from analysis.models.mixed import mixed_model

    scores, cs = _rates_frames({"lstm": 0.0, "control": 0.15}, seed=3)
    m = mixed_model(scores, cs)
    assert m.slopes == ["control"]
    assert m.fallback.startswith("singular fit: the by-participant slope variance of lstm is at 0")
    assert "slope: lstm - captured" not in m.variance and m.variance["slope: control - captured"] > 0.01
    assert '(1 | participant) + (0 + dummy(type, "control") | participant) + (1 | item)' in m.formula


def stats_doc(tmp_path):
    import json

    return json.loads((tmp_path / "report" / "stats.json").read_text())


def test_report_states_the_random_slopes(three, three_path, tmp_path):
    import json

    from analysis.report.write import build_report
    from analysis.results import ReportSettings
    from analysis.simulation.observers import ObserverModel, write_logs

    # participants' hit probabilities vary widely (Beta, concentration 2)
    write_logs(three, tmp_path / "logs", 8, ObserverModel(hit_concentration=2.0), seed=5)
    build_report(three_path, [tmp_path / "logs"], tmp_path / "report", ReportSettings(n_pb=0, n_boot=100))
    mm = json.loads((tmp_path / "report" / "stats.json").read_text())["mixed_model"]
    terms = [f["term"] for f in mm["fixed"]]
    assert terms[1:4] == ["lstm - captured (first viewing)", "ridge - captured (first viewing)",
                          "control - captured (first viewing)"]
    # the maximal model's REML fit is the maximum an independent dense fit finds (its slopes at 0
    # are then really at 0), and the slopes kept are exactly those above 0
    from test_analysis_fit_property import independent_lmm

    from analysis.models.lmm import random_design
    from analysis.models.mixed import design, long_rates, random_terms
    from analysis.scoring.load import load_sessions
    from analysis.scoring.table import score_tables

    data = long_rates(*score_tables(load_sessions(three_path, [tmp_path / "logs"])))
    terms_ = random_terms(data, ["lstm", "ridge", "control"])
    Z, owner = random_design(terms_, len(data))
    groups = np.array([list(terms_).index(o) for o in owner])
    best = independent_lmm(data["rate"].to_numpy(float), design(data).to_numpy(), Z.toarray(), groups, reml=True)
    maximal = -0.5 * mm["maximal_criterion"]
    assert maximal == pytest.approx(best, abs=1e-6)
    at_zero = [c for c in ("lstm", "ridge", "control") if f"slope: {c} - captured" in mm["singular"]]
    assert mm["random_slopes"] == [c for c in ("lstm", "ridge", "control") if c not in at_zero]
    assert (mm["fallback"] is None) == (not at_zero)
    html = (tmp_path / "report" / "report.html").read_text()
    lmm_text = html.split("Linear mixed model of the rates")[1].split("</p>")[0]
    assert ("The maximal model was fitted" in lmm_text) == (not at_zero)
    assert ("Fallback: " in lmm_text) == bool(at_zero)
    assert set(mm["variances_at_zero"]) <= set(mm["variance"])
    # a variance at 0 anywhere (an intercept too) is a singular fit, and named as one
    assert ("<strong>Singular fit</strong>: variance at 0" in html) == bool(mm["singular"] or
                                                                          stats_doc(tmp_path)["glmm"]["singular"])
    for name in mm["singular"]:
        assert name in html.split("Linear mixed model of the rates")[1].split("</p>")[0]
