"""Benchmark: the full report for 200 participants x 40 clips x 2 phases of simulated logs
(target: <= 60 s on 2 cores), and the mixed-model fit the report uses (analysis.lmm: lme4's
penalized least squares on sufficient statistics, random slopes included) vs statsmodels' MixedLM
(sparse variance components, Powell then L-BFGS: the report's fit before), side by side in one
process on the same data.

    .venv/bin/python -m bench.report_speed [--participants 200] [--clips 40] [--runs 3]
        [--conditions 3 --duration 24]   (three conditions, one interval of each per version)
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
    a = p.parse_args()
    logging.basicConfig(level=logging.WARNING)
    from analysis.observers import ObserverModel, write_logs
    from analysis.report import ReportSettings, build_report
    from stimuli.schedule import ScheduleParams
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
            stats = build_report(tmp / "key.json", tmp / "logs", tmp / f"report{k}", ReportSettings())
            totals.append(time.perf_counter() - t)
            print(f"run {k + 1}: report in {totals[-1]:.1f} s; stages: " +
                  ", ".join(f"{n} {v:.1f} s" for n, v in stats["timings_s"].items()))
        med = statistics.median(totals)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"report ({a.conditions} condition(s)): median {med:.1f} s over {a.runs} runs (target <= 60 s: "
              f"{med / 60:.2f} of it); "
              f"peak RSS {rss:.0f} MB; {stats['data']['rows_scored']} scored rows")
        if a.no_baseline:
            return
        import pandas as pd

        from analysis.mixed import fit_model, long_rates

        def table(name):
            return pd.read_csv(tmp / "report0" / "tables" / f"{name}.csv", keep_default_na=False,
                               na_values=[""], dtype={"excluded": str}).fillna({"excluded": ""})

        scores, cond = table("scores"), table("condition_scores")
        conditions = list(dict.fromkeys(cond["condition"]))
        data = long_rates(scores, cond)
        t = time.perf_counter()
        cand = fit_model(data, conditions)
        t_cand = time.perf_counter() - t
        t = time.perf_counter()
        base = statsmodels_fit(data, conditions)
        t_base = time.perf_counter() - t
        print(f"mixed model with {len(conditions)} slope(s), {len(data)} observations: analysis.lmm {t_cand:.1f} s "
              f"(REML criterion {cand.reml_criterion:.4f}), statsmodels MixedLM (sparse variance components, "
              f"Powell then L-BFGS) {t_base:.1f} s ({-2 * base.llf:.4f}); baseline / candidate = "
              f"{t_base / t_cand:.2f}x")


def statsmodels_fit(data, conditions):
    """The baseline: the same model as statsmodels variance components of one all-covering group
    (its idiom for crossed factors), sparse, Powell polished by L-BFGS (the report's fit before
    analysis.lmm)."""
    import statsmodels.formula.api as smf

    from analysis.mixed import FORMULA

    terms = {"participant": "0 + C(participant)", "item": "0 + C(item)"}
    data = data.assign(_all=1, **{f"_s{k}": (data["type"] == c).astype(float) for k, c in enumerate(conditions)})
    terms |= {f"slope{k}": f"0 + C(participant):_s{k}" for k in range(len(conditions))}
    model = smf.mixedlm(FORMULA, data, groups="_all", re_formula="0", vc_formula=terms, use_sparse=True)
    rough = model.fit(reml=True, method="powell")
    return model.fit(reml=True, start_params=rough.params_object, method="lbfgs")


if __name__ == "__main__":
    main()
