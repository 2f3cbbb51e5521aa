"""Benchmark: the full report for 200 participants x 40 clips x 2 phases of simulated logs
(target: <= 60 s on 2 cores); side by side in one process on the same data: the scoring the
report uses (analysis.scoring.table.score_tables: each clip version's sets prepared once) vs the public
per-viewing functions (rates, segment_counts, events, dprime for every viewing and condition: the
report's scoring before), with their tables checked equal; and the mixed-model fit the report
uses (analysis.models.lmm: lme4's penalized least squares on sufficient statistics, random slopes
included) vs statsmodels' MixedLM (sparse variance components, Powell then L-BFGS: the report's
fit before; with one condition only: statsmodels takes too long with more slopes); and the
binomial GLMM's Laplace fit (analysis.models.glmm: L-BFGS-B on the exact gradient of the deviance) vs
the same optimizer from the same start on finite-difference gradients of the same deviance.

The report runs with ``--pb-sims`` parametric-bootstrap simulations per GLMM test (default 0: the
60 s target is for the report without them); the bootstrap's cost per simulation is measured
apart (``--pb-cost`` simulations of the type x phase test, analysis.models.pboot on the machine's cores),
on the benchmark's data and on a study of the demo's size (14 participants, 3 items x 2
versions, 2 conditions), with the demo report's bootstrap time at the default number of
simulations.

    .venv/bin/python -m bench.report_speed [--participants 200] [--clips 40] [--runs 3]
        [--conditions 3 --duration 24]   (three conditions, one interval of each per version)
        [--pb-sims 0] [--pb-cost 20]
"""

from __future__ import annotations

import argparse
import logging
import resource
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--participants", type=int, default=200)
    p.add_argument("--clips", type=int, default=40)
    p.add_argument("--duration", type=float, default=20.0, help="clip length (s)")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--no-baseline", action="store_true")
    p.add_argument("--conditions", type=int, default=1, help="conditions (each version gets one interval of each)")
    p.add_argument("--pb-sims", type=int, default=0, help="the report's parametric-bootstrap simulations per test")
    p.add_argument("--pb-cost", type=int, default=20, help="simulations timed for the bootstrap's cost (0: none)")
    a = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    from analysis.report.write import ReportSettings, build_report
    from analysis.simulation.observers import ObserverModel, write_logs
    from stimuli.design.schedule import ScheduleParams
    from stimuli.synthetic import write_key

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        kw = {}
        if a.conditions > 1:
            params = ScheduleParams(count=a.conditions, catch=1, min_duration=1.5, max_duration=3.0, min_gap=1.5)
            kw = {"params": params,
                  "conditions": ("model", "ridge", "control", *(f"c{k}" for k in range(4, a.conditions + 1)))[
                      :a.conditions]}
        key = write_key(tmp / "key.json", n_items=a.clips, duration_s=a.duration, **kw)
        t = time.perf_counter()
        write_logs(key, tmp / "logs", a.participants, ObserverModel(item_sd=0.5), seed=1)
        print(f"setup: {a.participants} simulated logs of {a.clips} clips x {a.duration:g} s written in "
              f"{time.perf_counter() - t:.1f} s")
        totals = []
        for k in range(a.runs):
            t = time.perf_counter()
            stats = build_report(tmp / "key.json", tmp / "logs", tmp / f"report{k}", ReportSettings(n_pb=a.pb_sims))
            totals.append(time.perf_counter() - t)
            print(f"run {k + 1}: report in {totals[-1]:.1f} s; stages: " +
                  ", ".join(f"{n} {v:.1f} s" for n, v in stats["timings_s"].items()))
        med = statistics.median(totals)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"report ({a.conditions} condition(s), {a.pb_sims} bootstrap simulations): median {med:.1f} s over "
              f"{a.runs} runs (target <= 60 s: {med / 60:.2f} of it); "
              f"peak RSS {rss:.0f} MB; {stats['data']['rows_scored']} scored rows")
        if a.pb_cost > 0:
            pb_cost(tmp / "report0", a.pb_cost, "the benchmark's study")
            demo_pb_cost(tmp, a.pb_cost)
        if a.no_baseline:
            return
        import pandas as pd

        from analysis.scoring.load import load_sessions
        from analysis.scoring.table import score_tables

        sessions = load_sessions(tmp / "key.json", [tmp / "logs"])
        t = time.perf_counter()
        cand_scores, cand_cond = score_tables(sessions)
        t_cand = time.perf_counter() - t
        t = time.perf_counter()
        base_scores, base_cond = score_per_viewing(sessions)
        t_base = time.perf_counter() - t
        pd.testing.assert_frame_equal(cand_scores.drop(columns="latencies_s"),
                                      base_scores.drop(columns="latencies_s"), check_exact=True)
        assert cand_scores["latencies_s"].astype(str).equals(base_scores["latencies_s"].astype(str))
        pd.testing.assert_frame_equal(cand_cond, base_cond, check_exact=True)
        print(f"scoring {len(cand_scores)} viewings x ({len(sessions.key.conditions)} condition(s) + pooled): "
              f"score_tables {t_cand:.1f} s, per-viewing functions {t_base:.1f} s; tables identical; "
              f"baseline / candidate = {t_base / t_cand:.2f}x")

        from analysis.models.mixed import fit_model, long_rates

        scores, cond = _tables(tmp / "report0")
        conditions = list(dict.fromkeys(cond["condition"]))
        glmm_side_by_side(long_rates(scores, cond), conditions)
        if len(conditions) > 1:  # statsmodels had not finished 3 slopes in 12 minutes (BENCHMARKS.md)
            print("mixed model: the statsmodels baseline is run with one condition only (--conditions 1)")
            return
        data = long_rates(scores, cond)
        t = time.perf_counter()
        cand = fit_model(data, conditions)
        t_cand = time.perf_counter() - t
        t = time.perf_counter()
        base = statsmodels_fit(data, conditions)
        t_base = time.perf_counter() - t
        print(f"mixed model with {len(conditions)} slope(s), {len(data)} observations: analysis.models.lmm "
              f"{t_cand:.1f} s "
              f"(REML criterion {cand.reml_criterion:.4f}), statsmodels MixedLM (sparse variance components, "
              f"Powell then L-BFGS) {t_base:.1f} s ({-2 * base.llf:.4f}); baseline / candidate = "
              f"{t_base / t_cand:.2f}x")


def _tables(report):
    import pandas as pd

    def table(name):
        return pd.read_csv(report / "tables" / f"{name}.csv", keep_default_na=False, na_values=[""],
                           dtype={"excluded": str}).fillna({"excluded": ""})

    return table("scores"), table("condition_scores")


def pb_cost(report, nsim: int, what: str) -> float:
    """Seconds per parametric-bootstrap simulation of the type x phase test on a report's tables
    (the GLMM and its reduced model fitted first, as the report does; one BLAS thread)."""
    from threadpoolctl import threadpool_limits

    from analysis.models.mixed import binomial_model, conditions_of, design, fit_binomial, long_rates, reduced_design
    from analysis.models.parallel import cores
    from analysis.models.pboot import pb_pvalues

    scores, cond = _tables(report)
    data = long_rates(scores, cond)
    counted = data[data["n"] > 0].reset_index(drop=True)
    with threadpool_limits(limits=1, user_api="blas"):
        glmm, fit = binomial_model(None, None, counted, design(counted))
        X = design(counted)
        Xr = reduced_design(X, conditions_of(counted), "type x phase")
        red = fit_binomial(counted, glmm.slopes, X=Xr)
        test = {"term": "type x phase", "lr": 2 * (fit.loglik - red.loglik), "X_red": Xr, "beta": red.beta,
                "theta": red.theta}
        t = time.perf_counter()
        res = pb_pvalues([test], counted, glmm.slopes, X, nsim, seed=1)["type x phase"]
        took = time.perf_counter() - t
    per = took / nsim
    print(f"parametric bootstrap on {what} ({len(counted)} GLMM rows, {len(glmm.slopes)} slope(s)): {nsim} "
          f"simulations in {took:.1f} s on {min(cores(), 4)} worker(s) = {per:.3f} s per simulation "
          f"(p_pb {res['p_pb']:.3f}, {res['pb_failed']} failed)")
    return per


def demo_pb_cost(tmp, nsim: int) -> None:
    """The bootstrap's cost on a study of the demo's size, and the demo report's bootstrap time at
    the default number of simulations (every GLMM test bootstrapped: its worst case)."""
    from dataclasses import replace

    from analysis.report.write import ReportSettings, build_report
    from analysis.simulation.observers import ObserverModel, write_logs
    from stimuli.design.schedule import ScheduleParams
    from stimuli.synthetic import write_key

    key = write_key(tmp / "demo" / "key.json", n_items=3, versions=2, duration_s=30.0,
                    params=ScheduleParams(count=4, catch=2, min_duration=1.5, max_duration=3.0, min_gap=1.5),
                    conditions=("model", "control"))
    m = ObserverModel()
    hits = (("model", 0.3), ("control", 0.8))
    write_logs(key, tmp / "demo" / "logs", 14, replace(m, first=replace(m.first, condition_hit_prob=hits),
                                                      repeated=replace(m.repeated, condition_hit_prob=hits)), seed=2)
    t = time.perf_counter()
    build_report(tmp / "demo" / "key.json", tmp / "demo" / "logs", tmp / "demo" / "report", ReportSettings(n_pb=0))
    without = time.perf_counter() - t
    per = pb_cost(tmp / "demo" / "report", nsim, "a study of the demo's size")
    n = ReportSettings().n_pb
    tests = 3  # the GLMM's planned fixed-effect tests: type, condition, type x phase
    print(f"demo-sized report: {without:.1f} s without the bootstrap; with the default {n} simulations of each "
          f"of the {tests} GLMM tests (worst case) about {without + tests * n * per:.1f} s (target < 60 s)")


def glmm_side_by_side(data, conditions) -> None:
    """The GLMM's fit with the exact gradient against finite-difference gradients (one BLAS thread
    for both, as the report runs it); the two must reach the same deviance."""
    import numpy as np
    from scipy.optimize import minimize
    from threadpoolctl import threadpool_limits

    from analysis.models.glmm import _glm_start, _Model
    from analysis.models.mixed import design, fit_binomial, random_terms

    data = data[data["n"] > 0]
    X = design(data)
    with threadpool_limits(limits=1, user_api="blas"):
        t = time.perf_counter()
        cand = fit_binomial(data, conditions, X=X)
        t_cand = time.perf_counter() - t
        terms = random_terms(data, conditions)
        model = _Model(data["k"].to_numpy(float), data["n"].to_numpy(float), X.to_numpy(float), terms)
        nt = len(terms)
        scale = max(1.0, float(model.n.sum()) / 1e3)
        t = time.perf_counter()
        x0 = np.concatenate([np.ones(nt), _glm_start(model, X.shape[1])])
        res = minimize(lambda x: model.deviance(x[:nt], x[nt:]) / scale, x0, method="L-BFGS-B",
                       bounds=[(0.0, None)] * nt + [(None, None)] * X.shape[1],
                       options={"maxiter": 1000, "ftol": 1e-12, "gtol": 1e-6, "maxcor": 20})
        t_base = time.perf_counter() - t
    print(f"GLMM (Laplace) with {len(conditions)} slope(s), {len(data)} rows: exact gradient {t_cand:.1f} s "
          f"(deviance {cand.deviance:.4f}, Hessian and standard errors included), finite-difference "
          f"gradient {t_base:.1f} s (deviance {res.fun * scale:.4f}, {res.nfev} evaluations, no standard "
          f"errors); baseline / candidate = {t_base / t_cand:.2f}x")


def score_per_viewing(sessions):
    """The baseline scoring: the public functions of analysis.scoring.viewings and analysis.scoring.sdt called per
    viewing and condition (every set rebuilt each time), as analysis.scoring.table scored before."""
    import numpy as np
    import pandas as pd

    from analysis.scoring.sdt import dprime, segment_counts
    from analysis.scoring.table import CONDITION_COLUMNS, DEFAULT_LAG_S, SCORE_COLUMNS, _excluded_zones, _viewings
    from analysis.scoring.viewings import events, lagged, rates

    rows, cond_rows = [], []
    for participant, sid, e, phase, raw, reason in _viewings(sessions):
        row = {"participant": participant, "stimulus": sid, "item": e.item, "clip": e.clip, "version": e.version,
               "phase": phase, "excluded": reason}
        if raw is None:
            rows.append(row)
            continue
        marks, shift = lagged(raw, phase, DEFAULT_LAG_S)
        exclude = _excluded_zones(e, True, True, 1.5)
        catch, transitions = [(i.start_s, i.end_s) for i in e.catch], [(i.start_s, i.end_s) for i in e.transitions]
        for cond in (None, *sessions.key.conditions):
            mine = [(i.start_s, i.end_s) for i in e.predicted if cond is None or i.condition == cond]
            if not mine:
                continue
            others = [(i.start_s, i.end_s) for i in e.predicted if cond is not None and i.condition != cond]
            r = rates(marks, mine, e.duration_s, lag=shift, exclude=exclude + others)
            k = segment_counts(marks, mine, e.duration_s, lag=shift, exclude=exclude + others)
            ev = events(raw, mine, e.duration_s, tolerance=1.5, catch=catch + others, exclude=transitions)
            if cond is None:
                sdt = dprime(k.hits, k.signals, k.false_alarms, k.noises)
                rows.append(row | {
                    "detection": r.detection, "ambiguity": r.ambiguity, "predicted_s": r.predicted_s,
                    "captured_s": r.captured_s, "marked_s": r.marked_s, "predicted_marked_s": r.predicted_marked_s,
                    "captured_marked_s": r.captured_marked_s, "hits": k.hits, "signals": k.signals,
                    "false_alarms": k.false_alarms, "noises": k.noises, "dprime": sdt.d, "criterion": sdt.c,
                    "event_hits": ev.hits, "event_predicted": ev.predicted, "event_false_alarms": ev.false_alarms,
                    "exposure_min": ev.exposure_min, "false_alarms_per_min": ev.false_alarms_per_min,
                    "latency_median_s": float(np.median(ev.latencies)) if ev.latencies else np.nan,
                    "latencies_s": list(ev.latencies)})
            else:
                cond_rows.append((participant, sid, e.item, e.clip, e.version, phase, cond, r.detection,
                                  r.predicted_s, r.predicted_marked_s, k.hits, k.signals, ev.hits, ev.predicted))
    return pd.DataFrame(rows, columns=SCORE_COLUMNS), pd.DataFrame(cond_rows, columns=CONDITION_COLUMNS)


def statsmodels_fit(data, conditions):
    """The baseline: the same model as statsmodels variance components of one all-covering group
    (its idiom for crossed factors), sparse, Powell polished by L-BFGS (the report's fit before
    analysis.models.lmm)."""
    import statsmodels.formula.api as smf

    from analysis.models.mixed import FORMULA

    terms = {"participant": "0 + C(participant)", "item": "0 + C(item)"}
    data = data.assign(_all=1, **{f"_s{k}": (data["type"] == c).astype(float) for k, c in enumerate(conditions)})
    terms |= {f"slope{k}": f"0 + C(participant):_s{k}" for k in range(len(conditions))}
    model = smf.mixedlm(FORMULA, data, groups="_all", re_formula="0", vc_formula=terms, use_sparse=True)
    rough = model.fit(reml=True, method="powell")
    return model.fit(reml=True, start_params=rough.params_object, method="lbfgs")


if __name__ == "__main__":
    main()
