"""The analysis report: writers of a :class:`~analysis.results.StudyResults` as ``OUT/report.html``
(self-contained, figures embedded), ``OUT/tables/*.csv`` (tidy) and ``OUT/stats.json`` (every
number, the settings and the library versions). :func:`build_report` is
:func:`analysis.results.analyse` followed by :func:`write_report`.

**stats.json** (``format = "facestudy.report"``, ``schema_version = 1``)::

    created, versions {python, facestudy, numpy, scipy, pandas, statsmodels, matplotlib},
    inputs {key {path, sha256, stimulus_set}, logs [{path, sha256, participant}]},
    settings {lag_s (the lag used: the rule's where lag_rule is practice-median), lag_repeated_s, margin,
              alpha, tolerance_s, segment_s, exclude_transitions, exclude_catch, min_catch_hit_rate, n_boot,
              seed, power_target, strict, include_silent, glmm_inference, n_pb, lag_rule},
    multiple_comparisons {method (Holm within each family), families [{family, size, members, method}], text}
              (reports before the families were named carry the method in settings),
    data {participants, sessions (scored), log_files, excluded_participants {id: reason},
          excluded_sessions [{session, files, reason}] (sessions and logs left out: analysis.scoring.load),
          silent_sessions (scored with --include-silent), refused_viewings [{participant, stimulus,
          reason}] (first viewings the online server refused as not watched), shared_addresses
          [{address (salted hash), participants}], simulated_sessions (sessions, not files),
          simulation_models, incomplete (sessions), truncated (files), unchained (files written
          before the hash chain), invalid_viewings [{participant, stimulus, phase, reason}],
          clamped_marks, rows_scored, rows_excluded {reason: count}},
    tests [rows of analysis.stats.compare: t, Wilcoxon, TOST with its verdict and minimum-effect test],
    models {primary (which model is primary, and why)},
    glmm, mixed_model {family, formula, method, fixed [...], variance, n_obs, n_participants, n_items,
          converged, random_slopes, fallback, singular (every variance at 0), variances_at_zero,
          warnings, loglik, aic, bic, dispersion, se_method, starts [each start's deviance],
          starts_disagree, maximal_criterion}   (null with why: not fitted; the GLMM's fixed rows
          add se_robust, df_robust, t_robust, p_robust, ci_low_robust, ci_high_robust),
    model_comparison {tests [likelihood-ratio tests: model, term, hypothesis, df, reference, lr, p,
          p_naive, loglik_/aic_/bic_ full and reduced, converged, note ("not computed: why"), starts
          (whether the starts agree), p_pb, pb_sims (the parametric bootstrap)], criteria {GLMM, LMM:
          {fit, loglik, deviance, aic, bic, n_obs}}},
    bootstrap [rows], lag_sweep [rows], lag_table [the main results at lags 0.3-0.9 s],
    observer_estimates [rows, with *_ci_low / *_ci_high], power {method, rows (per condition)},
    items [per item, phase and type: rate, viewings, marked_s, scored_s], text [APA sentences],
    conditions {names, summary, tests, pairs, bootstrap, text},
    lag {rule, lag_s, planned_s, practice_median_s, practice_hits, scored_median_s, scored_hits, note},
    sensitivity {rows [per condition x contrast: each method's estimate, 90% CI, verdict, p; agree;
          lags (where the t test's verdict changes with the lag); note], text},
    exclusions {rows [per variant (as planned, without the attention rule, without possible
          duplicates) x condition x contrast: participants, change, n, diff, ci90, verdict,
          t_p_holm, differs], text},
    speech_states {rows [per type x phase x state: time_s, share, rate, participants], glmm (the
          GLMM with speech state, or null with why)},
    plan {path, sha256, created, deviations [{what, planned, actual, note}]}   (with --plan; else null),
    perceptual_tests [per judged test (analysis.judged.analyse): test (1-based place), type, params,
          conditions, participants, trials, notes, text, values {side_bias, bradley_terry,
          choice_glmm, rating_lmm, rating_clmm}, and its tables: preferences, bradley_terry,
          choice_glmm | mos, contrasts, rating_lmm, rating_clmm | sdt],
    timings_s {stage: seconds}

A study of judged tests alone (no detection test) has none of the detection test's fields: its
stats.json holds created, versions, inputs, settings, data (participants, sessions, log files,
exclusions), perceptual_tests and plan.

**tables/**: ``scores.csv`` (participant x clip x phase), ``participants.csv`` (participant x
phase), ``tests.csv``, ``glmm.csv`` and ``mixed_model.csv`` (fixed effects), ``model_comparison.csv``,
``bootstrap.csv``, ``lag_sweep.csv``, ``lag_table.csv``, ``catch.csv``, ``marks.csv``,
``observer_estimates.csv``, ``power.csv``, ``items.csv``, ``sensitivity.csv``, ``exclusions.csv``,
``speech_states.csv`` and ``glmm_speech_state.csv`` (where fitted); per condition (the key's conditions;
one, ``model``, for a study that names none): ``condition_scores.csv`` (participant x clip x
phase x condition), ``conditions.csv`` (participant x phase x condition), ``condition_tests.csv``
(each condition vs ambiguity, Holm over the family), ``condition_pairs.csv`` (every pair of
conditions on detection, per phase) and, with more than one condition, ``condition_bootstrap.csv``
(each condition's detection - ambiguity, both resampling schemes). Judged tests: ``<type>-<k>.csv``
(the responses) and ``<type>-<k>-<table>.csv`` (their analyses; :mod:`analysis.judged.analyse`).

A report folder is rewritten as a whole; a non-empty folder that holds no earlier report is
refused, so a mistyped ``--out`` cannot overwrite other files. Every file is written atomically.
"""

from __future__ import annotations

import datetime
import json
import logging
import math
import platform
import shutil
from dataclasses import asdict
from pathlib import Path

from analysis import apa
from analysis.models.mixed import PRIMARY_MODEL
from analysis.report import page
from analysis.results import ReportError, ReportSettings, StudyResults, analyse, families_text, holm_families
from conventions.files import atomic_path, sha256_file, write_json_atomic, write_text_atomic

log = logging.getLogger(__name__)
REPORT_FORMAT = "facestudy.report"
REPORT_VERSION = 1

__all__ = ["ReportError", "ReportSettings", "build_report", "write_report", "REPORT_FORMAT"]


def build_report(key_path, logs_dirs, out, settings: ReportSettings = ReportSettings(), *,
                 bundle=None, power_curve=None, plan=None) -> dict:
    """Analyse and write the report (module docstring); returns what stats.json holds. With
    ``bundle``, its manifest must belong to the key's build; with ``plan`` (a plan file's path,
    :mod:`analysis.report.analysis_plan`), the report states its SHA-256 and every deviation from it."""
    from analysis.report.analysis_plan import read_analysis_plan

    plan_doc = read_analysis_plan(plan) if plan is not None else None  # a bad plan is refused before any work
    return write_report(analyse(key_path, logs_dirs, settings, bundle=bundle, power_curve=power_curve), out, plan_doc)


def write_report(results: StudyResults, out, plan=None) -> dict:
    """Write ``out/report.html``, ``out/tables/*.csv`` and ``out/stats.json``; return the stats
    document. ``plan``: the analysis plan (:func:`analysis.report.analysis_plan.read_analysis_plan`), whose SHA-256 and
    every deviation from it the report states."""
    import time

    out = Path(out)
    timings = dict(results.timings)
    t = time.perf_counter()
    _prepare_out(out)
    write_tables(results, out / "tables")
    timings["tables"] = round(time.perf_counter() - t, 3)
    t = time.perf_counter()
    stats = stats_document(results, plan)
    figs = (page.figures_of(results) if results.detection else []) + page.judged_figures(results)
    render = page.render if results.detection else page.render_judged
    write_text_atomic(out / "report.html", render(stats, results, figs))
    timings["figures and html"] = round(time.perf_counter() - t, 3)
    doc = _jsonable(stats | {"timings_s": timings})
    write_json_atomic(out / "stats.json", doc)
    log.info("stages: %s", ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    log.info("report written to %s", out / "report.html")
    return doc


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("facestudy", "numpy", "scipy", "pandas", "statsmodels", "matplotlib"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _prepare_out(out: Path) -> None:
    stats = out / "stats.json"
    if out.exists() and any(out.iterdir()):
        try:
            ok = json.loads(stats.read_text()).get("format") == REPORT_FORMAT
        except (OSError, ValueError):
            ok = False
        if not ok:
            raise ReportError(f"{out} is not empty and holds no earlier report (stats.json); choose another --out")
        for p in ("report.html", "stats.json"):
            (out / p).unlink(missing_ok=True)
        shutil.rmtree(out / "tables", ignore_errors=True)
    (out / "tables").mkdir(parents=True, exist_ok=True)


def _jsonable(obj):
    """NaN and infinities as null, numpy scalars as Python numbers (JSON has neither)."""
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _records(df) -> list[dict]:
    return _jsonable(df.to_dict(orient="records"))


def tables(r: StudyResults) -> dict:
    """The tidy tables (module docstring), name -> DataFrame."""
    import pandas as pd

    judged = {j.name: j.responses for j in r.judged}
    judged |= {f"{j.name}-{name}": t for j in r.judged for name, t in j.tables.items()}
    if not r.detection:
        return judged
    out = judged | {"scores": r.scores.assign(latencies_s=r.scores["latencies_s"].map(
        lambda v: " ".join(f"{x:.3f}" for x in v) if isinstance(v, list) else "")),
        "participants": r.participants, "tests": r.tests, "bootstrap": r.bootstrap, "lag_sweep": r.lag_sweep,
        "catch": r.catches, "marks": r.marks, "observer_estimates": r.estimates,
        "power": pd.DataFrame(r.power["rows"])}
    if r.conditions is not None:
        out |= {"condition_scores": r.condition_scores, "conditions": r.conditions,
                "condition_tests": r.condition_tests, "condition_pairs": r.condition_pairs}
        if r.condition_bootstrap is not None:
            out["condition_bootstrap"] = r.condition_bootstrap
    if r.mixed is not None:
        out["mixed_model"] = r.mixed.fixed
    if r.glmm is not None:
        out["glmm"] = r.glmm.fixed
    if r.lrt is not None:
        out["model_comparison"] = r.lrt
    if r.lag_table is not None:
        out["lag_table"] = r.lag_table
    if r.items is not None:
        out["items"] = r.items
    for name, t in (("sensitivity", r.sensitivity), ("exclusions", r.exclusions), ("speech_states", r.speech_states)):
        if t is not None and len(t):
            out[name] = t
    if r.glmm_state is not None:
        out["glmm_speech_state"] = r.glmm_state.fixed
    if r.power_curve is not None:
        out["power_simulated"] = r.power_curve["curve"]
    return out


def write_tables(r: StudyResults, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, df in tables(r).items():
        with atomic_path(folder / f"{name}.csv") as tmp:
            df.to_csv(tmp, index=False)


def _model_summary(mm, why: str | None) -> dict:
    """One mixed model (:class:`analysis.models.mixed.MixedResult`) as stats.json holds it."""
    if mm is None:
        return {"not_fitted": why}
    return {"family": mm.family, "formula": mm.formula, "method": mm.method, "fixed": _records(mm.fixed),
            "variance": mm.variance, "n_obs": mm.n_obs, "n_participants": mm.n_participants, "n_items": mm.n_items,
            "converged": mm.converged, "random_slopes": mm.slopes, "fallback": mm.fallback,
            "singular": mm.singular, "variances_at_zero": mm.at_zero, "warnings": mm.warnings,
            "loglik": mm.loglik, "aic": mm.aic, "bic": mm.bic, "dispersion": mm.dispersion, "se_method": mm.se_method,
            "starts": mm.starts, "starts_disagree": mm.disagreement, "maximal_criterion": mm.maximal_criterion}


def _section_doc(table, module: str) -> dict:
    """A section's rows and its sentences (``module``'s :func:`sentences`) for stats.json."""
    import importlib

    if table is None or not len(table):
        return {"rows": [], "text": []}
    return {"rows": _records(table), "text": importlib.import_module(module).sentences(table)}


def _judged_stats(r: StudyResults, plan=None) -> dict:
    """stats.json of a study of judged tests alone (no detection test)."""
    from analysis.judged.analyse import stats_records

    sessions = r.sessions
    participants = sorted({lg.participant for lg in sessions.logs})
    stats = {"format": REPORT_FORMAT, "schema_version": REPORT_VERSION,
             "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"), "versions": _versions(),
             "inputs": {"key": {"path": str(r.key_file), "sha256": sha256_file(r.key_file),
                                "stimulus_set": r.key.stimulus_set},
                        "logs": [{"path": str(lg.path), "sha256": sha256_file(lg.path), "participant": lg.participant}
                                 for lg in sessions.logs]},
             "settings": asdict(r.settings),
             "data": {"participants": len(participants), "sessions": len(sessions.sessions),
                      "log_files": sessions.files, "excluded_participants": {},
                      "excluded_sessions": [{"session": str(sid), "files": [str(p) for p in paths], "reason": why}
                                            for sid, paths, why in sessions.excluded],
                      "incomplete": [str(x) for x in sessions.incomplete],
                      "truncated": [str(p) for p in sessions.truncated],
                      "unchained": [str(p) for p in sessions.unchained],
                      "silent_sessions": [str(x) for x in sessions.silent], "refused_viewings": [],
                      "shared_addresses": [{"address": a, "participants": list(ps)}
                                           for a, ps in sessions.shared_addresses],
                      "invalid_viewings": [], "clamped_marks": 0},
             "perceptual_tests": stats_records(r.judged)}
    if plan is not None:
        from analysis.report.analysis_plan import deviations

        stats["plan"] = {"path": str(plan.path), "sha256": plan.sha256, "created": plan.doc.get("created", ""),
                         "deviations": deviations(plan.doc, r)}
    return stats


def stats_document(r: StudyResults, plan=None) -> dict:
    """What stats.json holds (module docstring), before the timings; ``plan``: as for :func:`write_report`."""
    if not r.detection:
        return _judged_stats(r, plan)
    from analysis.judged.analyse import stats_records

    scores, sessions = r.scores, r.sessions
    stats = {"format": REPORT_FORMAT, "schema_version": REPORT_VERSION,
             "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
             "versions": _versions(),
             "inputs": {"key": {"path": str(r.key_file), "sha256": sha256_file(r.key_file),
                                "stimulus_set": r.key.stimulus_set},
                        "logs": [{"path": str(lg.path), "sha256": sha256_file(lg.path), "participant": lg.participant}
                                 for lg in sessions.logs]},
             "settings": asdict(r.settings), "multiple_comparisons": _families(r),
             "data": {"participants": len(r.all_participants), "sessions": len(sessions.sessions),
                      "log_files": sessions.files, "excluded_participants": r.excluded,
                      "excluded_sessions": [{"session": str(sid), "files": [str(p) for p in paths], "reason": why}
                                            for sid, paths, why in sessions.excluded],
                      "simulated_sessions": r.simulated["count"], "simulation_models": r.simulated["models"],
                      "incomplete": [str(s) for s in sessions.incomplete],
                      "truncated": [str(p) for p in sessions.truncated],
                      "unchained": [str(p) for p in sessions.unchained],
                      "silent_sessions": [str(x) for x in sessions.silent],
                      "refused_viewings": [{"participant": p, "stimulus": c, "reason": why}
                                           for p, c, why in sessions.refused],
                      "shared_addresses": [{"address": a, "participants": list(ps)}
                                           for a, ps in sessions.shared_addresses],
                      "invalid_viewings": [{"participant": p, "stimulus": c, "phase": ph, "reason": why}
                                           for (p, c, ph), why in sorted(sessions.invalid.items())],
                      "clamped_marks": sessions.clamped,
                      "rows_scored": int((scores["excluded"] == "").sum()),
                      "rows_excluded": {k: int(v) for k, v in scores.loc[scores["excluded"] != "", "excluded"]
                                        .value_counts().items()}},
             "tests": _records(r.tests), "models": {"primary": PRIMARY_MODEL},
             "glmm": _model_summary(r.glmm, r.glmm_not_fitted),
             "mixed_model": _model_summary(r.mixed, r.mixed_not_fitted),
             "model_comparison": {"tests": _records(r.lrt) if r.lrt is not None else [],
                                  "criteria": _jsonable(r.criteria)},
             "bootstrap": _records(r.bootstrap), "lag_sweep": _records(r.lag_sweep),
             "lag_table": _records(r.lag_table) if r.lag_table is not None else [],
             "observer_estimates": _records(r.estimates), "power": r.power,
             "items": _records(r.items) if r.items is not None else [],
             "text": apa.sentences(r.tests, r.bootstrap, r.mixed, r.glmm, r.lrt, pooled=list(r.key.conditions),
                                   robust=r.settings.glmm_inference == "cluster-robust"),
             "lag": r.lag_choice.as_dict() if r.lag_choice is not None else None,
             "sensitivity": _section_doc(r.sensitivity, "analysis.sensitivity"),
             "exclusions": _section_doc(r.exclusions, "analysis.robustness"),
             "speech_states": {"rows": _records(r.speech_states) if r.speech_states is not None else [],
                               "glmm": _model_summary(r.glmm_state, r.glmm_state_why)}}
    if r.conditions is not None:
        from analysis.stats import condition_summary

        stats["conditions"] = {"names": list(r.key.conditions), "summary": _records(condition_summary(r.conditions)),
                               "tests": _records(r.condition_tests), "pairs": _records(r.condition_pairs),
                               "bootstrap": _records(r.condition_bootstrap) if r.condition_bootstrap is not None
                               else [],
                               "text": apa.condition_sentences(r.condition_tests, r.condition_pairs)}
    if r.judged:
        stats["perceptual_tests"] = stats_records(r.judged)
    if r.power_curve is not None:
        stats["power_simulated"] = {k: v for k, v in r.power_curve.items() if k != "curve"} | {
            "curve": _records(r.power_curve["curve"])}
    if plan is not None:
        from analysis.report.analysis_plan import deviations

        stats["plan"] = {"path": str(plan.path), "sha256": plan.sha256, "created": plan.doc.get("created", ""),
                         "deviations": deviations(plan.doc, r)}
    return stats


def _families(r: StudyResults) -> dict:
    """The multiple-comparison method and its families with their sizes (as run here)."""
    fams = holm_families(len(r.key.conditions))
    sizes = {"pooled contrasts": len(r.tests), "conditions": len(r.condition_tests) if r.condition_tests is not None
             else 0, "pairs of conditions": len(r.condition_pairs) if r.condition_pairs is not None else 0}
    for f in fams:
        f["size"] = sizes.get(f["family"], f["size"])
    return {"method": "Holm (1979) step-down", "families": fams, "text": families_text(fams)}


