"""The whole chain, reduced: a tiny real study built from FACEGOOD takes and a LibriSpeech voice
with the bundled model and the ICT rig, simulated observers run through the real app (offscreen,
clips at 8x speed), and the report, whose numbers are checked against the observers' known
parameters and against eqs. 7-8 computed directly on what the observers were told to mark."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

CODES = [f"P{k:03d}" for k in range(1, 9)]


@pytest.fixture(scope="module")
def chain(tmp_path_factory, tiny_build):
    from analysis.simulation.observers import ObserverModel, PhaseModel, write_plans
    from stimuli.bundle.key import read_key
    from stimuli.bundle.manifest import read_manifest
    from study_app.desktop.simulated import run_session
    from study_app.protocol.input_plan import read_input_plan

    root = tmp_path_factory.mktemp("e2e")
    (root / "out").symlink_to(tiny_build, target_is_directory=True)
    key = read_key(root / "out" / "key")
    manifest = read_manifest(root / "out" / "bundle")
    # every predicted and catch interval noticed; no spontaneous marks: the report must find exactly that
    model = ObserverModel(first=PhaseModel(hit_prob=1.0, false_alarms_per_min=0.0, lag_median_s=0.5, lag_sd_log=0.2,
                                           hold_median_s=0.6, hold_sd_log=0.2, catch_hit_prob=1.0),
                          repeated=PhaseModel(hit_prob=1.0, false_alarms_per_min=0.0, lag_median_s=0.3,
                                              lag_sd_log=0.2, hold_median_s=0.6, hold_sd_log=0.2, catch_hit_prob=1.0))
    write_plans(key, root / "plans", CODES, model, seed=9)
    for code in CODES:
        run_session(manifest, root / "logs", code, plan=read_input_plan(root / "plans" / f"{code}.json"), rate=8.0,
                    timeout_s=120)
    from analysis.report.write import ReportSettings, build_report

    stats = build_report(root / "out" / "key", root / "logs", root / "report",
                         ReportSettings(n_pb=0, n_boot=200, include_silent=True),  # the app's simulations run silent
                         bundle=root / "out" / "bundle")
    return root, key, model, stats


def test_report_recovers_the_observers_parameters(chain):
    root, key, model, stats = chain
    assert stats["data"]["participants"] == len(CODES) and not stats["data"]["incomplete"]
    assert stats["data"]["simulated_sessions"] == len(CODES) and stats["data"]["simulation_models"] == [model.as_dict()]
    est = {r["phase"]: r for r in stats["observer_estimates"]}
    assert est["first"]["known_lag_median_s"] == model.first.lag_median_s  # the truth shown beside
    for phase in ("first", "repeated"):
        m = model.phase(phase)
        assert est[phase]["hit_rate"] == 1.0 and est[phase]["false_alarms_per_min"] == 0.0, phase
        if phase == "first":
            # 16 sampled lags (sd_log 0.2): the median within 0.15 s; a first-viewing press comes on
            # the first frame at or after the planned time (+ up to 1/30 s)
            assert est[phase]["lag_median_s"] == pytest.approx(m.lag_median_s, abs=0.15), phase
        else:  # every repeated-viewing edge set while paused (live_share 0): no reaction to time
            assert est[phase]["lag_median_s"] is None
        assert est[phase]["hold_median_s"] == pytest.approx(m.hold_median_s, abs=0.15), phase
    first = next(r for r in stats["tests"] if r["contrast"] == "first")
    assert first["mean_x"] > first["mean_y"] and first["t_p"] < 0.05  # predicted intervals marked more


def test_reported_rates_equal_eqs_7_and_8_on_the_planned_marks(chain):
    """The app's timing and logging, then the scoring, reproduce the rates of the marks the
    observers were told to make: exactly in the repeated viewing (entered on the timeline while
    paused, so not moved by the lag; the log says so), within a frame per mark edge in the first
    viewing (keys pressed on the first frame at the planned time)."""
    from analysis.scoring.viewings import rates
    from study_app.protocol.input_plan import read_input_plan

    root, key, model, stats = chain
    scores = pd.read_csv(root / "report" / "tables" / "scores.csv", keep_default_na=False)
    lag, tol_s = stats["settings"]["lag_s"], stats["settings"]["tolerance_s"]
    checked = 0
    for row in scores.itertuples():
        e = key.entries[row.stimulus]
        planned = read_input_plan(root / "plans" / f"{row.participant}.json")["marks"][row.stimulus][row.phase]
        # excluded: the crossfades, and each catch interval with the tolerance after it
        exclude = [(i.start_s, i.end_s) for i in e.transitions]
        exclude += [(i.start_s, min(e.duration_s, i.end_s + tol_s)) for i in e.catch]
        # the simulated participant enters the repeated viewing's stretches while paused: no edge was
        # set while the clip played, so none is moved by the reaction lag
        phase_lag = lag if row.phase == "first" else 0.0
        want = rates([tuple(m) for m in planned], [(i.start_s, i.end_s) for i in e.predicted], e.duration_s,
                     lag=phase_lag, exclude=exclude)
        tol = 1e-5 if row.phase == "repeated" else 2 / e.fps / min(want.predicted_s, want.captured_s) + 1e-6
        assert row.detection == pytest.approx(want.detection, abs=tol), (row.participant, row.stimulus, row.phase)
        assert row.ambiguity == pytest.approx(want.ambiguity, abs=tol), (row.participant, row.stimulus, row.phase)
        checked += 1
    assert checked == len(CODES) * 2 * 2
    finals = [json.loads(line) for p in (root / "logs").rglob("*.jsonl") for line in p.read_text().splitlines()]
    finals = [r["data"] for r in finals if r["event"] == "intervals_final"]
    assert finals and all(f["edges_live"] == [[False, False]] * len(f["intervals_us"]) for f in finals)


def test_report_files_and_logs_say_they_are_simulated(chain):
    root, key, model, stats = chain
    html = (root / "report" / "report.html").read_text()
    # the summary, 6 figures of the results, the per-item rates and the 2 clips' timelines
    assert html.count("data:image/png;base64,") == 1 + 6 + 1 + 2
    log = next((root / "logs" / CODES[0]).glob("*.jsonl"))
    start = json.loads(log.read_text().splitlines()[0])
    assert start["event"] == "session_start" and start["data"]["simulated_input"]["rate"] == 8.0
    assert start["data"]["simulated_input"]["plan"]["simulated_observer"]["seed"] == 9
    assert np.isfinite([r["t_t"] for r in stats["tests"] if r["contrast"] != "repeated - first"]).all()
