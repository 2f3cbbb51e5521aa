"""The analysis of a study, as one results object: :func:`analyse` loads the key and the logs,
scores every viewing, applies the exclusion rule and runs every statistic; it writes nothing.
Writers of its HTML, JSON and CSV forms are in :mod:`analysis.report.write` (as statsmodels keeps its
results classes apart from their summaries).

Settings are :class:`ReportSettings`, whose defaults are the command line's
(``python -m analysis report``).
"""

from __future__ import annotations

import gc
import logging
import math
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.scoring.load import load_sessions
from analysis.scoring.table import DEFAULT_LAG_S
from conventions.errors import InputError

log = logging.getLogger(__name__)

#: How the p-values of each test family are adjusted (not a setting: the only method offered).
MULTIPLE_COMPARISONS = "Holm (1979) step-down"
#: The tests Holm adjusts, each on its own within a family (analysis.stats.HOLM_COLUMNS).
ADJUSTED_TESTS = "paired t, Wilcoxon, TOST, non-inferiority and minimum-effect tests, each adjusted on its own"


def holm_families(n_conditions: int, n_contrasts: int = 3) -> list[dict]:
    """The test families Holm's adjustment runs within, with their sizes, for a study of
    ``n_conditions`` conditions (the report's settings line, stats.json and the analysis plan)."""
    pairs = n_conditions * (n_conditions - 1) // 2
    out = [{"family": "pooled contrasts", "size": n_contrasts,
            "members": "first viewing, repeated viewing, repeated - first (all predicted intervals)"},
           {"family": "conditions", "size": n_conditions * n_contrasts,
            "members": f"{n_conditions} condition(s) x {n_contrasts} contrasts, each condition against the ambiguity"}]
    if pairs:
        out.append({"family": "pairs of conditions", "size": pairs * 2,
                    "members": f"{pairs} pair(s) x 2 viewings, detection of one condition against another "
                               "(t and Wilcoxon)"})
    return [f | {"method": MULTIPLE_COMPARISONS} for f in out]


def families_text(families: list[dict]) -> str:
    """The families in one sentence."""
    parts = [f"the {f['size']} {f['family']} ({f['members']})" for f in families]
    return (f"{MULTIPLE_COMPARISONS} within each family, {ADJUSTED_TESTS}: " + "; ".join(parts)
            + ". The likelihood-ratio tests of the mixed models are not adjusted (each answers its own question).")


GLMM_INFERENCE = ("cluster-robust", "model")
LAG_RULES = ("fixed", "practice-median")


class ReportError(InputError):
    """Inputs that cannot be reported (e.g. no scored sessions) or an output folder that is not a report."""


@dataclass(frozen=True)
class ReportSettings:
    lag_s: float = DEFAULT_LAG_S  # first viewing: marks moved earlier by this reaction lag (s)
    lag_repeated_s: float = DEFAULT_LAG_S  # repeated viewing: edges set while the clip played moved earlier (s)
    margin: float = 0.05  # equivalence margin on detection - ambiguity (rate units, [0, 1])
    alpha: float = 0.05
    tolerance_s: float = 1.5  # event view and catch checks: marks up to this long after an interval (s)
    segment_s: float = 1.0  # segment length of the detection-theory view (s)
    exclude_transitions: bool = True
    exclude_catch: bool = True
    # the attention rule: participants who mark fewer than this fraction of the catch intervals are
    # left out ([0, 1]; None: no one is); preregistered in the plan, listed in the report
    min_catch_hit_rate: float | None = 0.5
    n_boot: int = 2000  # bootstrap resamples
    seed: int = 0  # seed of every resampling
    power_target: float = 0.8
    strict: bool = False  # refuse the whole study for one bad log, instead of excluding it (analysis.scoring.load)
    include_silent: bool = False  # score sessions recorded without sound (simulations, demos)
    # which standard errors the GLMM's tests of coefficients use: "cluster-robust" (CR1 by participant,
    # t on participants - 1 df: holds under overdispersion) or "model" (the Laplace Hessian, Wald z)
    glmm_inference: str = "cluster-robust"
    n_pb: int = 200  # parametric-bootstrap simulations of each GLMM likelihood-ratio test (0: none)
    # how the first viewing's lag is set: "fixed" (lag_s) or "practice-median" (the median hit
    # latency of the practice clips, which are never scored: a rule applied before the scoring)
    lag_rule: str = "fixed"

    def check(self) -> None:
        """Raise ReportError naming every setting out of its range."""
        bad = [f"{name} = {value!r}: {rule}" for name, value, ok, rule in (
            ("lag_s", self.lag_s, self.lag_s >= 0, "must be >= 0 (marks are moved earlier)"),
            ("lag_repeated_s", self.lag_repeated_s, self.lag_repeated_s >= 0, "must be >= 0 (edges are moved earlier)"),
            ("margin", self.margin, 0 < self.margin < 1, "must be in (0, 1) (rate units)"),
            ("alpha", self.alpha, 0 < self.alpha < 0.5, "must be in (0, 0.5)"),
            ("tolerance_s", self.tolerance_s, self.tolerance_s >= 0, "must be >= 0"),
            ("segment_s", self.segment_s, self.segment_s > 0, "must be > 0"),
            ("min_catch_hit_rate", self.min_catch_hit_rate,
             self.min_catch_hit_rate is None or 0 <= self.min_catch_hit_rate <= 1, "must be in [0, 1]"),
            ("n_boot", self.n_boot, self.n_boot >= 100, "must be >= 100"),
            ("power_target", self.power_target, 0 < self.power_target < 1, "must be in (0, 1)"),
            ("glmm_inference", self.glmm_inference, self.glmm_inference in GLMM_INFERENCE,
             f"must be one of {', '.join(GLMM_INFERENCE)}"),
            ("n_pb", self.n_pb, isinstance(self.n_pb, int) and (self.n_pb == 0 or self.n_pb >= 20),
             "must be 0 (none) or >= 20"),
            ("lag_rule", self.lag_rule, self.lag_rule in LAG_RULES, f"must be one of {', '.join(LAG_RULES)}"),
            ) if not ok]
        if bad:
            raise ReportError("report settings: " + "; ".join(bad))


@dataclass
class StudyResults:
    """Everything a report shows, as numbers and tables (pandas DataFrames)."""

    settings: ReportSettings
    key_file: Path
    sessions: object  # analysis.scoring.load.Sessions: the key and the logs as loaded
    scores: object  # participant x clip x phase (analysis.scoring.table.score_table)
    catches: object
    participants: object  # participant x phase aggregates
    excluded: dict[str, str]  # participant -> why left out
    tests: object  # analysis.stats.compare
    mixed: object | None  # analysis.models.mixed.MixedResult (the LMM), or None when not fitted
    mixed_not_fitted: str | None
    bootstrap: object
    lag_sweep: object
    marks: object
    estimates: object  # observer parameters estimated (and known ones, for simulated sessions)
    simulated: dict  # {"count": sessions that say they are simulated, "models": [...]}
    power: dict  # analytic participants needed
    power_curve: dict | None = None  # a simulated power curve, when one is attached
    timings: dict[str, float] = field(default_factory=dict)
    condition_scores: object = None  # participant x clip x phase x condition (analysis.scoring.table.condition_scores)
    conditions: object = None  # participant x phase x condition (analysis.scoring.table.condition_participant_table)
    condition_tests: object = None  # each condition vs ambiguity (analysis.stats.compare_conditions)
    condition_pairs: object = None  # every pair of conditions (analysis.stats.condition_pairs)
    condition_bootstrap: object = None  # per condition (models.bootstrap.condition_bootstrap); None: one condition
    glmm: object | None = None  # analysis.models.mixed.MixedResult (the binomial GLMM, the primary model), or None
    glmm_not_fitted: str | None = None
    lrt: object = None  # analysis.models.lrt.likelihood_ratio_tests
    criteria: dict = field(default_factory=dict)  # analysis.models.lrt.criteria
    lag_table: object = None  # the main results at reaction lags 0.3-0.9 s (analysis.scoring.table.lag_table)
    items: object = None  # per item x phase x type rates (analysis.scoring.table.item_rates)
    judged: list = field(default_factory=list)  # analysis.judged.analyse.JudgedResult per judged test
    sensitivity: object = None  # each planned test under every model and lag (analysis.sensitivity)
    lag_choice: object = None  # analysis.scoring.latency.LagChoice: the lag used, its rule, the latencies measured
    exclusions: object = None  # the planned tests with and without the excluded and duplicates (analysis.robustness)
    speech_states: object = None  # detection per condition, speech state and viewing (analysis.models.speech_state)
    glmm_state: object = None  # the GLMM with speech state as a fixed effect, where both states occur
    glmm_state_why: str | None = None  # why it was not fitted

    @property
    def detection(self) -> bool:
        """Whether the study ran the detection test (a study of judged tests alone did not)."""
        return self.scores is not None

    @property
    def key(self):
        return self.sessions.key

    @property
    def all_participants(self) -> list[str]:
        return sorted(self.scores["participant"].unique())


class _Laps:
    def __init__(self):
        self.timings: dict[str, float] = {}
        self._t = time.perf_counter()

    def __call__(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[name] = round(now - self._t, 3)
        self._t = now


def key_file(key_path) -> Path:
    """``OUT/key/key.json`` from the key folder or the file itself."""
    return Path(key_path) / "key.json" if Path(key_path).is_dir() else Path(key_path)


def analyse(key_path, logs_dirs, settings: ReportSettings = ReportSettings(), *, bundle=None,
            power_curve: dict | None = None) -> StudyResults:
    """Load, score and test (module docstring). With ``bundle``, its manifest must belong to the key's build."""
    s = settings
    s.check()
    lap = _Laps()
    sessions = _load(key_file(key_path), logs_dirs, bundle, s)
    lap("load and check logs")
    from analysis.judged.analyse import analyse_judged

    with _heap_frozen():
        judged = analyse_judged(sessions, seed=s.seed, n_boot=s.n_boot)
        lap("judged tests")
        from conventions.paradigms import detection

        tests = [t.spec.type for t in sessions.key.tests]
        if tests and detection.NAME not in tests:  # judged tests alone
            if not any(len(j.responses) for j in judged):
                raise ReportError("no answers of any test in these logs")
            return StudyResults(s, key_file(key_path), sessions, None, None, None, {}, None, None, None, None, None,
                                None, None, {"count": 0, "models": []}, {}, power_curve, lap.timings, judged=judged)
        results = _analyse(sessions, key_path, s, lap, power_curve)
        results.judged = judged
        return results


@contextmanager
def _heap_frozen():
    """Keep the objects alive now (the loaded logs) out of the garbage collector's passes until
    the end (:func:`gc.freeze`): statsmodels' ``multipletests`` runs a full collection on every
    call, which walks them all (0.25 s a call for 200 logs, about 20 calls in a report)."""
    if gc.get_freeze_count():  # a caller froze the heap already: theirs to undo
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _score(sessions, s: ReportSettings):
    """(the settings with the lag rule's lag, the lag choice, scores, condition scores): the lag
    rule applied before any scored clip is scored, then every viewing scored."""
    from dataclasses import replace

    from analysis.scoring.latency import choose_lag
    from analysis.scoring.table import score_tables, single_condition_scores

    lag_choice = choose_lag(sessions, s)
    if lag_choice.lag_s != s.lag_s:
        s = replace(s, lag_s=lag_choice.lag_s)
    several = len(sessions.key.conditions) > 1
    scores, cond_scores = score_tables(sessions, lag=s.lag_s, segment_s=s.segment_s, tolerance_s=s.tolerance_s,
                                       lag_repeated=s.lag_repeated_s, by_condition=several,
                                       exclude_transitions=s.exclude_transitions, exclude_catch=s.exclude_catch)
    if scores.empty or (scores["excluded"] == "").sum() == 0:
        raise ReportError("no scored clip viewings in these logs (every session incomplete or practice only)")
    if not several:  # the same numbers as scoring again, from the pooled rows
        cond_scores = single_condition_scores(scores, sessions.key.conditions[0])
    return s, lag_choice, scores, cond_scores


def _analyse(sessions, key_path, s: ReportSettings, lap, power_curve) -> StudyResults:
    import pandas as pd

    from analysis.models.bootstrap import cluster_bootstrap
    from analysis.scoring.table import (
        SWEEP_LAGS,
        TABLE_LAGS,
        catch_table,
        condition_participant_table,
        item_rates,
        lag_rows,
        lag_sweep,
        lag_table,
        marks_table,
        participant_table,
    )
    from analysis.stats import compare, compare_conditions, condition_pairs

    s, lag_choice, scores, cond_scores = _score(sessions, s)
    kw = {"exclude_transitions": s.exclude_transitions, "exclude_catch": s.exclude_catch}
    several = len(sessions.key.conditions) > 1
    lap("score")
    catches = catch_table(sessions, tolerance_s=s.tolerance_s)
    excluded = _excluded(scores, catches, s)
    kept = scores[~scores["participant"].isin(list(excluded))]
    participants = participant_table(scores, excluded)
    if participants["participant"].nunique() < 2:
        raise ReportError(f"{participants['participant'].nunique()} participant(s) left to analyse; at least 2 "
                          "are needed (see the exclusion rule)")
    tests = compare(participants, margin=s.margin, alpha=s.alpha, seed=s.seed, n_boot=s.n_boot)
    lap("paired tests")
    kept_cond = cond_scores[~cond_scores["participant"].isin(list(excluded))]
    models = _models(kept, kept_cond, s)
    lap("mixed models")
    boot = pd.concat([cluster_bootstrap(kept, by=by, n_boot=s.n_boot, seed=s.seed, alpha=s.alpha)
                      for by in ("participant", "participant+item")], ignore_index=True)
    lags = lag_rows(sessions, SWEEP_LAGS, condition_lags=TABLE_LAGS, exclude_participants=excluded,
                    tolerance_s=s.tolerance_s, **kw)
    sweep = lag_sweep(sessions, rows=lags)
    lag_results = _ordered(lag_table(lags, margin=s.margin, alpha=s.alpha), sessions.key.conditions)
    conditions = condition_participant_table(cond_scores, scores, excluded, sessions.key.conditions)
    simulated = simulated_models(sessions.logs)
    estimates = _estimates(kept, sessions, excluded, simulated, s, kept_cond)
    lap("bootstrap, lag sweep, estimates")
    cond_tests = compare_conditions(conditions, margin=s.margin, alpha=s.alpha, seed=s.seed, n_boot=s.n_boot)
    pairs = condition_pairs(conditions, seed=s.seed, n_boot=s.n_boot)
    cond_boot = None
    if several:
        from analysis.models.bootstrap import condition_bootstrap

        cond_boot = condition_bootstrap(kept_cond, kept, sessions.key.conditions, n_boot=s.n_boot, seed=s.seed,
                                        alpha=s.alpha)
    power = _power(participants, s, conditions)
    items = item_rates(scores, cond_scores, excluded, sessions.key.conditions)
    lap("conditions")
    out = StudyResults(s, key_file(key_path), sessions, scores, catches, participants, excluded, tests,
                       models["lmm"], models["lmm_why"], boot, sweep, marks_table(sessions), estimates, simulated,
                       power, power_curve, lap.timings, cond_scores, conditions, cond_tests, pairs, cond_boot,
                       models["glmm"], models["glmm_why"], models["lrt"], models["criteria"], lag_results, items)
    _firmness(out, lag_choice)
    lap("sensitivity, exclusions, speech states")
    return out


def _firmness(out: StudyResults, lag_choice) -> None:
    """How firm the results are: the lag beside the latencies, the sensitivity table, the
    exclusions with and without, detection by speech state (with its GLMM)."""
    from analysis.models.speech_state import state_glmm, state_rows, state_table
    from analysis.robustness import exclusion_table
    from analysis.scoring.latency import with_scored
    from analysis.sensitivity import sensitivity_table

    s = out.settings
    out.lag_choice = with_scored(lag_choice, out.scores)
    out.sensitivity = sensitivity_table(out)
    out.exclusions = exclusion_table(out)
    rows = state_rows(out.sessions, lag=s.lag_s, lag_repeated=s.lag_repeated_s, segment_s=s.segment_s,
                      tolerance_s=s.tolerance_s, exclude_participants=out.excluded,
                      exclude_transitions=s.exclude_transitions, exclude_catch=s.exclude_catch)
    if len(rows):
        from threadpoolctl import threadpool_limits

        out.speech_states = state_table(rows)
        with threadpool_limits(limits=1, user_api="blas"):
            out.glmm_state, out.glmm_state_why = state_glmm(rows)


def summary_table(r: StudyResults):
    """The report's first table: per viewing, the ambiguity and each condition's detection (mean
    over participants, 95% t CI), and for each condition its difference from the ambiguity with
    the TOST's 90% CI, the equivalence verdict (:func:`analysis.stats.tost_verdict`) and the
    Holm-adjusted p-values of the planned tests (the condition family). Columns: phase, type, n,
    mean, ci_low, ci_high, diff, diff_low, diff_high, verdict, side, t_p_holm, equivalence_p_holm
    (the test that decides the verdict: TOST when equivalent or undecided, the minimum-effect test
    when not equivalent), tost_p_holm, min_effect_p_holm (each test's own)."""
    import pandas as pd
    from scipy import stats as st

    def mean_ci(x):
        x = np.asarray(x, float)
        x = x[np.isfinite(x)]
        n, m = len(x), float(x.mean()) if len(x) else math.nan
        half = float(st.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n)) if n >= 2 else math.nan
        return n, m, m - half, m + half

    rows = []
    tests = r.condition_tests.set_index(["condition", "contrast"]) if len(r.condition_tests) else None
    for phase in ("first", "repeated"):
        amb = r.participants.loc[r.participants["phase"] == phase, "ambiguity"]
        if amb.notna().sum() == 0:
            continue
        n, m, lo, hi = mean_ci(amb)
        rows.append({"phase": phase, "type": "captured", "n": n, "mean": m, "ci_low": lo, "ci_high": hi})
        for cond in r.key.conditions:
            t = r.conditions[(r.conditions["condition"] == cond) & (r.conditions["phase"] == phase)]
            if t["detection"].notna().sum() == 0:
                continue
            n, m, lo, hi = mean_ci(t["detection"])
            row = {"phase": phase, "type": cond, "n": n, "mean": m, "ci_low": lo, "ci_high": hi}
            if tests is not None and (cond, phase) in tests.index:
                x = tests.loc[(cond, phase)]
                decided = x.get("tost_verdict") == "not equivalent"
                row |= {"diff": x.get("t_mean_diff"), "diff_low": x.get("tost_ci90_low"),
                        "diff_high": x.get("tost_ci90_high"), "verdict": x.get("tost_verdict"),
                        "side": x.get("tost_side"), "t_p_holm": x.get("t_p_holm"),
                        "equivalence_p_holm": x.get("min_effect_p_holm") if decided else x.get("tost_p_holm"),
                        "tost_p_holm": x.get("tost_p_holm"), "min_effect_p_holm": x.get("min_effect_p_holm")}
            rows.append(row)
    cols = ["phase", "type", "n", "mean", "ci_low", "ci_high", "diff", "diff_low", "diff_high", "verdict", "side",
            "t_p_holm", "equivalence_p_holm", "tost_p_holm", "min_effect_p_holm"]
    return pd.DataFrame(rows).reindex(columns=cols)


def _ordered(table, conditions):
    """``table``'s rows with condition "all" first, then the key's conditions in its order."""
    order = {c: k for k, c in enumerate(["all", *conditions])}
    return table.sort_values("condition", key=lambda c: c.map(order), kind="stable").reset_index(drop=True)


def _load(key_file_: Path, logs_dirs, bundle, s: ReportSettings):
    sessions = load_sessions(key_file_, logs_dirs, strict=s.strict, include_silent=s.include_silent)
    for x in sessions.excluded:
        log.warning("excluded: %s: %s", x.session, x.reason)
    if bundle is not None:
        from stimuli.bundle.manifest import read_manifest

        manifest = read_manifest(bundle)
        if manifest.stimulus_set != sessions.key.stimulus_set:
            raise ReportError(f"{Path(bundle) / 'manifest.json'}: stimulus set {manifest.stimulus_set[:12]}... is not "
                              f"the key's ({sessions.key.stimulus_set[:12]}...): the bundle and the key come from "
                              "different builds")
    log.info("scoring %d session logs of %d participants", len(sessions.logs),
             len({lg.participant for lg in sessions.logs}))
    return sessions


def _excluded(scores, catches, s: ReportSettings) -> dict[str, str]:
    """Participants left out by the exclusion rule (catch-interval hit rate), with the reason."""
    from analysis.scoring.table import attentive

    if s.min_catch_hit_rate is None:
        return {}
    if catches.empty:
        log.warning("the exclusion rule needs catch intervals; this study has none, nobody is excluded")
        return {}
    keep = attentive(catches, s.min_catch_hit_rate)
    rate = catches.groupby("participant")["hit"].mean()
    return {p: f"catch hit rate {rate.get(p, 0):.2f} < {s.min_catch_hit_rate:g}"
            for p in sorted(scores["participant"].unique()) if p not in keep}


def _models(kept, kept_cond, s: ReportSettings) -> dict:
    """The LMM and the GLMM (:mod:`analysis.models.mixed`), their likelihood-ratio tests and criteria
    (:mod:`analysis.models.lrt`); a model that cannot be fitted (too few participants or items, or its
    fit fails) is None with the reason."""
    import pandas as pd

    from analysis.models.lrt import criteria, likelihood_ratio_tests
    from analysis.models.mixed import check_data, design, long_rates

    try:
        data = long_rates(kept, kept_cond)
        check_data(data)
        X = design(data)
    except ValueError as exc:
        log.warning("mixed models not fitted: %s", exc)
        why = str(exc)
        return {"lmm": None, "lmm_why": why, "glmm": None, "glmm_why": why, "lrt": pd.DataFrame(), "criteria": {}}
    # Thousands of small factorizations: BLAS threads cost more in start-up than they save
    # (bench/report_speed.py: 30 s on two OpenBLAS threads, 18 s on one).
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        glmm, fit, glmm_why = _fit_glmm(data, X)
        lmm, lmm_why = _fit_lmm(data, X)
        lrt = likelihood_ratio_tests(data, lmm, glmm, fit, X, pb_sims=s.n_pb, seed=s.seed)  # on the machine's cores
    return {"lmm": lmm, "lmm_why": lmm_why, "glmm": glmm, "glmm_why": glmm_why, "lrt": lrt,
            "criteria": criteria(lmm, glmm, lrt)}


_FIT_ERRORS = (ValueError, ArithmeticError, np.linalg.LinAlgError)


def _fit_glmm(data, X):
    """(the GLMM, its final fit, None) or (None, None, why it was not fitted)."""
    from analysis.models.mixed import binomial_model

    try:
        glmm, fit = binomial_model(None, None, data, X)
    except _FIT_ERRORS as exc:
        log.warning("GLMM not fitted: %s", exc)
        return None, None, str(exc)
    return glmm, fit, None


def _fit_lmm(data, X):
    """(the LMM, None) or (None, why it was not fitted)."""
    from analysis.models.mixed import mixed_model

    try:
        return mixed_model(None, None, data, X), None
    except _FIT_ERRORS as exc:
        log.warning("LMM not fitted: %s", exc)
        return None, str(exc)


def _estimates(kept, sessions, excluded: dict, simulated: dict, s: ReportSettings, cond_scores=None):
    """Observer parameters as the data show them; beside them the known ones when every simulated
    session came from one model."""
    from analysis.models.estimates import estimate_parameters

    kept_logs = [lg for lg in sessions.logs if lg.participant not in excluded]
    estimates = estimate_parameters(kept, kept_logs, sessions.key, tolerance_s=s.tolerance_s, cond_scores=cond_scores,
                                    n_boot=s.n_boot, seed=s.seed)
    if len(simulated["models"]) == 1:
        model = simulated["models"][0]

        def number(v):
            return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None

        def known(ph, cond, col):
            """The model's value (a log's own word, so anything not a number is no value)."""
            m = model.get(ph) if isinstance(model, dict) else None
            if not isinstance(m, dict):
                return None
            if not cond and col == "hit_prob" and len(sessions.key.conditions) > 1:
                return None  # pooled over conditions with different hit probabilities: no one known value
            if cond and col == "hit_prob":
                pairs = m.get("condition_hit_prob") or []
                per = {p[0]: p[1] for p in pairs if isinstance(p, list) and len(p) == 2 and isinstance(p[0], str)} \
                    if isinstance(pairs, list) else {}
                return number(per.get(cond, m.get(col)))
            return None if cond else number(m.get(col))

        for col in ("hit_prob", "false_alarms_per_min", "lag_median_s", "hold_median_s"):
            estimates[f"known_{col}"] = [known(ph, c, col) for ph, c in zip(estimates["phase"], estimates["condition"],
                                                                             strict=True)]
    return estimates


def simulated_models(logs) -> dict:
    """How many sessions say they are simulated (a session's logs all say so), and the distinct
    observer models they name."""
    sessions, models = set(), []
    for lg in logs:
        start = next((r for r in lg.records if r["event"] == "session_start"), None)
        data = start["data"] if start else {}
        plan = (data.get("simulated_input") or {}).get("plan") or {}
        sim = data.get("simulated_observer") or plan.get("simulated_observer")
        if sim is not None or "simulated_input" in data:
            sessions.add((lg.participant, lg.records[0]["session"]))
        if isinstance(sim, dict) and sim.get("model") not in models:
            models.append(sim.get("model"))
    return {"count": len(sessions), "models": models}


def _power(participants, s: ReportSettings, conditions=None) -> dict:
    """Participants needed for the TOST to show equivalence within the margin (analytic), with the
    sd of differences this study observed, assuming a true difference of 0 and the observed one:
    for all predicted intervals (condition "all") and, with several conditions, for each
    condition with its own sd (its detection - the ambiguity, per participant)."""
    from analysis.simulation.power import participants_needed

    groups = [("all", participants)]
    if conditions is not None and conditions["condition"].nunique() > 1:
        groups += list(conditions.groupby("condition", sort=False))
    rows = []
    for cond, table in groups:
        for phase in ("first", "repeated"):
            d = table.loc[table["phase"] == phase, "difference"].dropna()
            if len(d) < 2:
                continue
            sd, mean = float(d.std(ddof=1)), float(d.mean())
            for assumed, true in (("zero", 0.0), ("observed", mean)):
                rows.append({"condition": cond, "phase": phase, "n_observed": len(d), "sd_difference": sd,
                             "assumed_true_difference": assumed, "true_difference": true, "margin": s.margin,
                             "alpha": s.alpha, "power": s.power_target,
                             "n_needed": participants_needed(sd, s.margin, true_diff=true, alpha=s.alpha,
                                                             power=s.power_target)})
    return {"method": "analytic TOST power (statsmodels TTestPower, one-sided tests combined)", "rows": rows}
