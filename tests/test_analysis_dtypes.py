"""The analysis' data construction does not depend on the pandas version (issue 35): its tables'
dtypes are pinned here, written out by hand; the mixed models' fits give the same bits whatever
the memory order of their design (pandas 3's ``to_numpy`` returns Fortran order, pandas 2's C
order); and a model that cannot be fitted is reported as not computed while the report goes on."""

from __future__ import annotations

import json

import numpy as np
import pytest

TEXT = "object"


@pytest.fixture(scope="module")
def scored(three):
    from analysis.scoring.load import Sessions
    from analysis.scoring.table import condition_participant_table, condition_scores, participant_table, score_table
    from analysis.simulation.observers import ObserverModel, simulate

    sessions = Sessions(three, simulate(three, 6, ObserverModel(), seed=5))
    scores, cond = score_table(sessions), condition_scores(sessions)
    return scores, cond, participant_table(scores), condition_participant_table(cond, scores)


def _dtypes(df) -> dict[str, str]:
    return {c: str(t) for c, t in df.dtypes.items()}


def test_score_tables_have_fixed_dtypes(scored):
    scores, cond, parts, cond_parts = scored
    f, i = "float64", "int64"
    assert _dtypes(scores) == {
        "participant": TEXT, "stimulus": TEXT, "item": TEXT, "clip": TEXT, "version": i, "phase": TEXT,
        "detection": f, "ambiguity": f, "predicted_s": f, "captured_s": f, "marked_s": f, "predicted_marked_s": f,
        "captured_marked_s": f, "hits": f, "signals": f, "false_alarms": f, "noises": f, "dprime": f, "criterion": f,
        "event_hits": f, "event_predicted": f, "event_false_alarms": f, "exposure_min": f,
        "false_alarms_per_min": f, "latency_median_s": f, "latencies_s": "object", "excluded": TEXT}
    assert _dtypes(cond) == {
        "participant": TEXT, "stimulus": TEXT, "item": TEXT, "clip": TEXT, "version": i, "phase": TEXT,
        "condition": TEXT, "detection": f, "predicted_s": f, "predicted_marked_s": f, "hits": i, "signals": i,
        "event_hits": i, "event_predicted": i}
    assert _dtypes(parts) == {
        "participant": TEXT, "phase": TEXT, "n_clips": i, "detection": f, "ambiguity": f, "difference": f,
        "dprime": f, "criterion": f, "event_hit_rate": f, "false_alarms_per_min": f, "latency_median_s": f}
    assert _dtypes(cond_parts) == {
        "participant": TEXT, "phase": TEXT, "condition": TEXT, "n_clips": i, "detection": f, "event_hit_rate": f,
        "hits": i, "signals": i, "ambiguity": f, "difference": f, "dprime": f, "criterion": f}
    assert isinstance(scores["participant"].iloc[0], str) and isinstance(scores["latencies_s"].iloc[0], list)


def test_long_rates_have_fixed_dtypes(scored, three):
    from analysis.models.mixed import long_rates

    scores, cond, _, _ = scored
    data = long_rates(scores, cond)
    assert _dtypes(data) == {"participant": TEXT, "item": TEXT, "stimulus": TEXT, "phase": TEXT,
                             "type": "category", "rate": "float64", "k": "float64", "n": "float64"}
    assert list(data["type"].cat.categories) == ["captured", "lstm", "ridge", "control"]  # the key's order
    assert list(long_rates(scores)["type"].cat.categories) == ["captured", "predicted"]


def test_fits_do_not_depend_on_the_designs_memory_order(scored):
    """The same numbers in C and Fortran order give the same fit to the bit (pandas 3's
    DataFrame.to_numpy returns Fortran order, pandas 2's C order; a last-bit difference once sent
    the likelihood-ratio tests' optimizer to a relative sd of 1e8 and a failed Cholesky)."""
    from analysis.models.lmm import fit_reml
    from analysis.models.mixed import design, long_rates, random_terms

    scores, cond, _, _ = scored
    data = long_rates(scores, cond)
    X = design(data).to_numpy()
    y = data["rate"].to_numpy(float)
    terms = random_terms(data, ["lstm", "ridge"])
    fits = [fit_reml(y, arr, [str(k) for k in range(X.shape[1])], terms, reml=False)
            for arr in (np.ascontiguousarray(X), np.asfortranarray(X))]
    assert fits[0].reml_criterion == fits[1].reml_criterion
    assert fits[0].theta == fits[1].theta
    np.testing.assert_array_equal(fits[0].beta, fits[1].beta)


def test_the_lmm_criterion_steps_back_from_a_factor_that_fails():
    """Where the factor is not positive definite (far from the optimum, at a relative sd of 1e8,
    say) the criterion is +inf, so the line search steps back: the fit ends where the factor works,
    lower than its start, instead of raising (the LinAlgError that ended the report, issue 35)."""
    from analysis.models import lmm

    rng = np.random.default_rng(0)
    g = np.repeat(np.arange(8), 6)
    y = 0.5 + rng.normal(0, 0.3, 8)[g] + rng.normal(0, 0.1, len(g))
    X = np.ones((len(g), 1))
    calls = {"failed": 0}
    real = lmm._Profiled.criterion_at

    def failing_far_out(self, T, theta_d, reml=True):
        if float(theta_d.max(initial=0.0)) > 2.0:  # the optimum (2.75) lies where the factor "fails"
            calls["failed"] += 1
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real(self, T, theta_d, reml)

    start = real(lmm._Profiled(y, X, *lmm.random_design({"g": (g, None)}, len(y)), ["g"], []),
                 np.zeros((0, 0)), np.array([0.2]))
    lmm._Profiled.criterion_at = failing_far_out
    try:
        fit = lmm.fit_reml(y, X, ["Intercept"], {"g": (g, None)}, start=0.2)
    finally:
        lmm._Profiled.criterion_at = real
    assert calls["failed"] > 0
    assert 0.2 < fit.theta["g"] <= 2.0
    assert np.isfinite(fit.reml_criterion) and fit.reml_criterion < start


def test_a_reduced_model_that_cannot_be_fitted_is_reported_not_computed(three, three_path, tmp_path, monkeypatch):
    """The likelihood-ratio test whose reduced model fails says so, with the reason; the other tests
    and the rest of the report are there."""
    import analysis.models.lrt as lrt
    from analysis.report.write import build_report
    from analysis.results import ReportSettings
    from analysis.simulation.observers import ObserverModel, write_logs

    real = lrt.fit_model

    def fit_model(data, slopes, *, X=None, reml=True, start=1.0):
        if not reml and X is not None and X.shape[1] == 2:  # the reduced model of the "type" test: phase alone
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real(data, slopes, X=X, reml=reml, start=start)

    monkeypatch.setattr(lrt, "fit_model", fit_model)
    monkeypatch.setattr("analysis.models.parallel.MAX_WORKERS", 1)  # the fits in this process, where the patch is
    write_logs(three, tmp_path / "logs", 6, ObserverModel(), seed=5)
    build_report(three_path, [tmp_path / "logs"], tmp_path / "report", ReportSettings(n_pb=0, n_boot=100))
    stats = json.loads((tmp_path / "report" / "stats.json").read_text())
    rows = {(r["model"], r["term"]): r for r in stats["model_comparison"]["tests"]}
    bad = rows[("LMM", "type")]
    assert bad["lr"] is None and bad["p"] is None
    assert bad["note"] == "not computed: the reduced model: LinAlgError: Matrix is not positive definite"
    assert rows[("LMM", "type x phase")]["note"] == "" and rows[("LMM", "type x phase")]["p"] is not None
    assert rows[("GLMM", "type")]["note"] == "" and rows[("GLMM", "type")]["p"] is not None
    assert "loglik" in stats["model_comparison"]["criteria"]["LMM"]
    html = (tmp_path / "report" / "report.html").read_text()
    assert "Likelihood-ratio test (LMM), type (H0:" in html
    assert "not computed: the reduced model: LinAlgError: Matrix is not positive definite" in html
    assert stats["mixed_model"]["fixed"]
