"""Benchmark: the full report for 200 participants x 40 clips x 2 phases of simulated logs
(target: <= 60 s on 2 cores), and the mixed-model fit the report uses (sparse design, Powell then
L-BFGS: analysis.mixed.fit_crossed) vs statsmodels' default fit (dense design, L-BFGS), side by
side in one process on the same data.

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
        import statsmodels.formula.api as smf

        from analysis.mixed import FORMULA, fit_crossed, long_rates

        scores = pd.read_csv(tmp / "report0" / "tables" / "scores.csv", keep_default_na=False,
                             na_values=[""], dtype={"excluded": str}).fillna({"excluded": ""})
        data = long_rates(scores)
        vc = {"participant": "0 + C(participant)", "item": "0 + C(item)"}
        t = time.perf_counter()
        cand, _ = fit_crossed(data, FORMULA, vc)
        t_cand = time.perf_counter() - t
        t = time.perf_counter()
        base = smf.mixedlm(FORMULA, data.assign(_all=1), groups="_all", re_formula="0",
                           vc_formula=vc).fit(reml=True)
        t_base = time.perf_counter() - t
        print(f"mixed model, {len(data)} observations: fit_crossed {t_cand:.1f} s (REML log-likelihood "
              f"{cand.llf:.4f}), statsmodels default dense fit {t_base:.1f} s ({base.llf:.4f}); "
              f"baseline / candidate = {t_base / t_cand:.2f}x")


if __name__ == "__main__":
    main()
