"""The analysis report: ``OUT/report.html`` (self-contained, figures embedded), ``OUT/tables/*.csv``
(tidy) and ``OUT/stats.json`` (every number, the settings and the library versions).

**stats.json** (``format = "facestudy.report"``, ``schema_version = 1``)::

    created, versions {python, facestudy, numpy, scipy, pandas, statsmodels, matplotlib},
    inputs {key {path, sha256, stimulus_set}, logs [{path, sha256, participant}]},
    settings {lag_s, margin, alpha, tolerance_s, segment_s, exclude_transitions, exclude_catch,
              min_catch_hit_rate, n_boot, seed, multiple_comparisons},
    data {participants, excluded_participants {id: reason}, simulated_sessions, simulation_models,
          incomplete, truncated, rows_scored, rows_excluded {reason: count}},
    tests [rows of analysis.stats.compare], mixed_model {formula, fixed [...], variance, ...},
    bootstrap [rows], lag_sweep [rows], observer_estimates [rows], power {...}, text [APA sentences],
    timings_s {stage: seconds}

**tables/**: ``scores.csv`` (participant x clip x phase), ``participants.csv`` (participant x
phase), ``tests.csv``, ``mixed_model.csv``, ``bootstrap.csv``, ``lag_sweep.csv``, ``catch.csv``,
``marks.csv``, ``observer_estimates.csv``, ``power.csv``.

A report folder is rewritten as a whole; a non-empty folder that holds no earlier report is
refused, so a mistyped ``--out`` cannot overwrite other files.
"""

from __future__ import annotations

import base64
import datetime
import hashlib
import html
import io
import json
import logging
import math
import platform
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from . import apa, figures
from .bootstrap import cluster_bootstrap
from .load import load_sessions
from .mixed import mixed_model
from .observers import estimate_parameters
from .power import participants_needed
from .stats import compare
from .table import DEFAULT_LAG_S, attentive, catch_table, lag_sweep, marks_table, participant_table, score_table

log = logging.getLogger(__name__)
REPORT_FORMAT = "facestudy.report"


@dataclass(frozen=True)
class ReportSettings:
    lag_s: float = DEFAULT_LAG_S  # marks moved earlier by this reaction lag (s)
    margin: float = 0.05  # equivalence margin on detection - ambiguity (rate units, [0, 1])
    alpha: float = 0.05
    tolerance_s: float = 1.5  # event view and catch checks: marks up to this long after an interval
    segment_s: float = 1.0
    exclude_transitions: bool = True
    exclude_catch: bool = True
    min_catch_hit_rate: float | None = None  # exclusion rule: participants below this are left out
    n_boot: int = 2000
    seed: int = 0
    power_target: float = 0.8
    multiple_comparisons: str = "Holm (1979) step-down, within each test family over the three contrasts"

    def check(self) -> None:
        """Raise ReportError naming every setting out of its range."""
        bad = [f"{name} = {value!r}: {rule}" for name, value, ok, rule in (
            ("lag_s", self.lag_s, self.lag_s >= 0, "must be >= 0 (marks are moved earlier)"),
            ("margin", self.margin, 0 < self.margin < 1, "must be in (0, 1) (rate units)"),
            ("alpha", self.alpha, 0 < self.alpha < 0.5, "must be in (0, 0.5)"),
            ("tolerance_s", self.tolerance_s, self.tolerance_s >= 0, "must be >= 0"),
            ("segment_s", self.segment_s, self.segment_s > 0, "must be > 0"),
            ("min_catch_hit_rate", self.min_catch_hit_rate,
             self.min_catch_hit_rate is None or 0 <= self.min_catch_hit_rate <= 1, "must be in [0, 1]"),
            ("n_boot", self.n_boot, self.n_boot >= 100, "must be >= 100"),
            ("power_target", self.power_target, 0 < self.power_target < 1, "must be in (0, 1)")) if not ok]
        if bad:
            raise ReportError("report settings: " + "; ".join(bad))


class ReportError(ValueError):
    """Inputs that cannot be reported (e.g. no scored sessions) or an output folder that is not a report."""


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("facestudy", "numpy", "scipy", "pandas", "statsmodels", "matplotlib"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return base64.b64encode(buf.getvalue()).decode()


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


def build_report(key_path, logs_dirs, out, settings: ReportSettings = ReportSettings(), *,
                 bundle=None, power_curve=None) -> dict:
    """Score, test and write the report (module docstring); returns what stats.json holds. With
    ``bundle``, its manifest must belong to the key's build."""
    import time

    import pandas as pd

    s = settings
    s.check()
    out = Path(out)
    timings: dict[str, float] = {}
    clock = [time.perf_counter()]

    def lap(name: str) -> None:
        now = time.perf_counter()
        timings[name] = round(now - clock[0], 3)
        clock[0] = now
    key_file = Path(key_path) / "key.json" if Path(key_path).is_dir() else Path(key_path)
    sessions = load_sessions(key_file, logs_dirs)
    key = sessions.key
    if bundle is not None:
        from stimuli.bundle import read_manifest

        manifest = read_manifest(bundle)
        if manifest.stimulus_set != key.stimulus_set:
            raise ReportError(f"{Path(bundle) / 'manifest.json'}: stimulus set {manifest.stimulus_set[:12]}... is not "
                              f"the key's ({key.stimulus_set[:12]}...): the bundle and the key come from different builds")
    log.info("scoring %d session logs of %d participants", len(sessions.logs),
             len({lg.participant for lg in sessions.logs}))
    kw = {"exclude_transitions": s.exclude_transitions, "exclude_catch": s.exclude_catch}
    scores = score_table(sessions, lag=s.lag_s, segment_s=s.segment_s, tolerance_s=s.tolerance_s, **kw)
    if scores.empty or (scores["excluded"] == "").sum() == 0:
        raise ReportError("no scored clip viewings in these logs (every session incomplete or practice only)")
    lap("load and score")
    catches = catch_table(sessions, tolerance_s=s.tolerance_s)
    all_participants = sorted(scores["participant"].unique())
    excluded: dict[str, str] = {}
    if s.min_catch_hit_rate is not None:
        if catches.empty:
            log.warning("the exclusion rule needs catch intervals; this study has none, nobody is excluded")
        else:
            keep = attentive(catches, s.min_catch_hit_rate)
            rate = catches.groupby("participant")["hit"].mean()
            excluded = {p: f"catch hit rate {rate.get(p, 0):.2f} < {s.min_catch_hit_rate:g}"
                        for p in all_participants if p not in keep}
    kept = scores[~scores["participant"].isin(list(excluded))]
    participants = participant_table(scores, excluded)
    if participants["participant"].nunique() < 2:
        raise ReportError(f"{participants['participant'].nunique()} participant(s) left to analyse; at least 2 "
                          "are needed (see the exclusion rule)")
    tests = compare(participants, margin=s.margin, alpha=s.alpha, seed=s.seed, n_boot=s.n_boot)
    lap("paired tests")
    try:
        mm = mixed_model(kept)
        mixed = {"formula": mm.formula, "method": mm.method, "fixed": _records(mm.fixed), "variance": mm.variance,
                 "n_obs": mm.n_obs, "n_participants": mm.n_participants, "n_items": mm.n_items,
                 "converged": mm.converged, "warnings": mm.warnings}
        mixed_df = mm.fixed
    except (ValueError, ArithmeticError) as exc:  # too few participants or clips, or a singular fit
        log.warning("mixed model not fitted: %s", exc)
        mixed, mixed_df = {"not_fitted": str(exc)}, None
    lap("mixed model")
    boot = pd.concat([cluster_bootstrap(kept, by=by, n_boot=s.n_boot, seed=s.seed)
                      for by in ("participant", "participant+item")], ignore_index=True)
    sweep = lag_sweep(sessions, exclude_participants=excluded, tolerance_s=s.tolerance_s, **kw)
    marks = marks_table(sessions)
    kept_logs = [lg for lg in sessions.logs if lg.participant not in excluded]
    estimates = estimate_parameters(kept, kept_logs, key, tolerance_s=s.tolerance_s)
    simulated = _simulated_models(sessions.logs)
    if len(simulated["models"]) == 1:  # every simulated session from one model: show the truth beside
        model = simulated["models"][0]
        for col in ("hit_prob", "false_alarms_per_min", "lag_median_s", "hold_median_s"):
            estimates[f"known_{col}"] = [model[ph][col] if ph in model else None for ph in estimates["phase"]]
    power = _power(participants, s)
    lap("bootstrap, lag sweep, estimates")

    _prepare_out(out)
    tables = {"scores": scores.assign(latencies_s=scores["latencies_s"].map(
        lambda v: " ".join(f"{x:.3f}" for x in v) if isinstance(v, list) else "")),
        "participants": participants, "tests": tests, "bootstrap": boot, "lag_sweep": sweep, "catch": catches,
        "marks": marks, "observer_estimates": estimates, "power": pd.DataFrame(power["rows"])}
    if mixed_df is not None:
        tables["mixed_model"] = mixed_df
    if power_curve is not None:
        tables["power_simulated"] = power_curve["curve"]
    for name, df in tables.items():
        df.to_csv(out / "tables" / f"{name}.csv", index=False)

    lap("tables")
    text = _text(tests, mixed, boot, s, participants)
    stats = {"format": REPORT_FORMAT, "schema_version": 1,
             "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
             "versions": _versions(),
             "inputs": {"key": {"path": str(key_file), "sha256": _sha256(key_file), "stimulus_set": key.stimulus_set},
                        "logs": [{"path": str(lg.path), "sha256": _sha256(lg.path), "participant": lg.participant}
                                 for lg in sessions.logs]},
             "settings": asdict(s),
             "data": {"participants": len(all_participants), "excluded_participants": excluded,
                      "simulated_sessions": simulated["count"], "simulation_models": simulated["models"],
                      "incomplete": [str(p) for p in sessions.incomplete],
                      "truncated": [str(p) for p in sessions.truncated],
                      "rows_scored": int((scores["excluded"] == "").sum()),
                      "rows_excluded": {k: int(v) for k, v in scores.loc[scores["excluded"] != "", "excluded"]
                                        .value_counts().items()}},
             "tests": _records(tests), "mixed_model": mixed, "bootstrap": _records(boot), "lag_sweep": _records(sweep),
             "observer_estimates": _records(estimates), "power": power, "text": text}
    if power_curve is not None:
        stats["power_simulated"] = {k: v for k, v in power_curve.items() if k != "curve"} | {
            "curve": _records(power_curve["curve"])}
    figs = _figures(key, scores, participants, sweep, catches, marks, s, power_curve)
    (out / "report.html").write_text(_html(stats, tests, mixed_df, boot, estimates, figs, s), encoding="utf-8")
    lap("figures and html")
    doc = _jsonable(stats | {"timings_s": timings})
    (out / "stats.json").write_text(json.dumps(doc, indent=2, allow_nan=False))
    log.info("stages: %s", ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    log.info("report written to %s", out / "report.html")
    return doc


def _simulated_models(logs) -> dict:
    """How many logs say they are simulated, and the distinct observer models they name."""
    count, models = 0, []
    for lg in logs:
        start = next((r for r in lg.records if r["event"] == "session_start"), None)
        data = start["data"] if start else {}
        sim = data.get("simulated_observer") or (data.get("simulated_input") or {}).get("plan", {}).get(
            "simulated_observer")
        if sim is not None or "simulated_input" in data:
            count += 1
        if sim is not None and sim.get("model") not in models:
            models.append(sim.get("model"))
    return {"count": count, "models": models}


def _power(participants, s: ReportSettings) -> dict:
    """Participants needed for the TOST to show equivalence within the margin (analytic), with the
    sd of differences this study observed, assuming a true difference of 0 and the observed one."""
    rows = []
    for phase in ("first", "repeated"):
        d = participants.loc[participants["phase"] == phase, "difference"].dropna()
        if len(d) < 2:
            continue
        sd, mean = float(d.std(ddof=1)), float(d.mean())
        for assumed, true in (("zero", 0.0), ("observed", mean)):
            rows.append({"phase": phase, "sd_difference": sd, "assumed_true_difference": assumed,
                         "true_difference": true, "margin": s.margin, "alpha": s.alpha, "power": s.power_target,
                         "n_needed": participants_needed(sd, s.margin, true_diff=true, alpha=s.alpha,
                                                         power=s.power_target)})
    return {"method": "analytic TOST power (statsmodels TTestPower, one-sided tests combined)", "rows": rows}


def _text(tests, mixed, boot, s: ReportSettings, participants) -> list[str]:
    out = []
    for r in tests.to_dict(orient="records"):
        if not isinstance(r.get("t_t"), float) or math.isnan(r["t_t"]):
            out.append(f"{r['description'].capitalize()}: fewer than 2 participants.")
            continue
        if r["contrast"] == "repeated - first":
            what = (f"From the first to the repeated viewing, detection - ambiguity changed by "
                    f"M = {apa.num(r['t_mean_diff'], 3)} (n = {r['n']})")
        else:
            what = (f"In the {r['contrast']} viewing, detection (M = {apa.num(r['mean_x'], 3)}) vs ambiguity "
                    f"(M = {apa.num(r['mean_y'], 3)}), n = {r['n']}")
        out.append(f"{what}: paired t test, {apa.t_test(r)}; Wilcoxon signed-rank test, {apa.wilcoxon(r)}; "
                   f"{apa.tost(r)}.")
    for r in boot.to_dict(orient="records"):
        out.append(f"Cluster bootstrap ({r['resampled']}, {r['n_boot']} resamples, seed {r['seed']}): "
                   f"detection - ambiguity, {r['statistic']}: {apa.num(r['estimate'], 3)}, "
                   f"{apa.ci(r['ci_low'], r['ci_high'], digits=3)}.")
    if "fixed" in mixed:
        fx = {f["term"]: f for f in mixed["fixed"]}
        for term, f in fx.items():
            if term.startswith("intercept"):
                continue
            out.append(f"Mixed model ({mixed['method']}, crossed random intercepts for participant and clip, "
                       f"{mixed['n_obs']} observations): {term}, b = {apa.num(f['coef'], 3)}, SE = "
                       f"{apa.num(f['se'], 3)}, z = {apa.num(f['z'])}, {apa.p(f['p'])}, "
                       f"{apa.ci(f['ci_low'], f['ci_high'], digits=3)}.")
    return out


def _figures(key, scores, participants, sweep, catches, marks, s, power_curve) -> list[tuple[str, str, str]]:
    """(id, caption, base64 PNG) for the report."""
    figs = [("paired", "Per participant: fraction of captured time (ambiguity) and of predicted intervals "
             "(detection) marked unnatural; lines join one participant's values.", figures.paired_points(participants)),
            ("distributions", "Distributions over participants (box: quartiles; points: participants).",
             figures.distributions(participants)),
            ("lag", f"Lag sweep: rates for reaction lags 0-1.5 s; dashed: the lag used ({s.lag_s:g} s).",
             figures.lag_sweep(sweep, s.lag_s)),
            ("latency", "Onset latency of hits: when participants began marking after a predicted interval "
             "started (guides the choice of lag).", figures.latencies(scores, s.lag_s)),
            ("sdt", f"Segment signal detection ({s.segment_s:g} s segments, log-linear correction): d' and "
             "criterion c per participant.", figures.sdt_summary(participants)),
            ("catch", "Attention checks: fraction of catch intervals marked per participant.",
             figures.catch_rates(catches, s.min_catch_hit_rate))]
    if power_curve is not None:
        figs.append(("power", "Power of the TOST by number of participants (simulated observers).",
                     figures.power_curve(power_curve["curve"], power_curve["margin"], power_curve["target_power"])))
    participants_ = sorted(scores["participant"].unique())
    items: dict[str, list] = {}
    for e in key.entries.values():
        if not e.practice:
            items.setdefault(e.item, []).append(e)
    for item, entries in sorted(items.items()):
        entries.sort(key=lambda e: e.version)
        figs.append((f"timeline-{item}", f"Clip {entries[0].clip}: predicted intervals and every participant's "
                     "marks, per version and phase.", figures.timeline(entries, marks, participants_)))
    return [(i, c, _png(f)) for i, c, f in figs]


def _table_html(df, floatfmt="{:.3f}") -> str:
    return df.to_html(index=False, float_format=lambda x: floatfmt.format(x), border=0, classes="t", na_rep="")


def _html(stats, tests, mixed_df, boot, estimates, figs, s: ReportSettings) -> str:
    e = html.escape
    d = stats["data"]
    versions = ", ".join(f"{k} {v}" for k, v in stats["versions"].items())
    excluded = "; ".join(f"{p} ({why})" for p, why in d["excluded_participants"].items()) or "none"
    cols = ["contrast", "n", "mean_x", "mean_y", "t_t", "t_df", "t_p", "t_p_holm", "t_dz", "w_V", "w_p",
            "w_p_holm", "tost_ci90_low", "tost_ci90_high", "tost_p", "tost_p_holm", "tost_p_upper"]
    parts = [f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>Report: {e(stats['inputs']['key']['stimulus_set'][:12])}</title>
<style>body{{font-family:system-ui,sans-serif;max-width:980px;margin:2em auto;color:#222;line-height:1.45}}
table.t{{border-collapse:collapse;font-size:12px;margin:.5em 0}} table.t td,table.t th{{padding:2px 8px;
border-bottom:1px solid #ddd;text-align:right}} figure{{margin:1.5em 0}} figcaption{{font-size:13px;color:#555}}
img{{max-width:100%}} code{{background:#f4f4f4;padding:0 3px}}</style></head><body>
<h1>Perception study report</h1>
<p>Stimulus set <code>{e(stats['inputs']['key']['stimulus_set'])}</code>; {d['participants']} participants
({len(d['excluded_participants'])} excluded: {e(excluded)}), {d['rows_scored']} scored clip viewings;
incomplete sessions: {len(d['incomplete'])}; logs with a cut-short last line: {len(d['truncated'])}.
{f"<strong>{d['simulated_sessions']} of the sessions are simulated</strong> (their logs say so)." if d['simulated_sessions'] else ""}
Rows not scored: {e(json.dumps(d['rows_excluded']))}.</p>
<p>Settings: reaction lag {s.lag_s:g} s; equivalence margin &plusmn;{s.margin:g} on detection &minus; ambiguity;
alpha {s.alpha:g}; transition zones {'excluded' if s.exclude_transitions else 'included'}; catch intervals
{'excluded' if s.exclude_catch else 'included'}; multiple comparisons: {e(s.multiple_comparisons)}; bootstrap
{s.n_boot} resamples, seed {s.seed}.</p>
<h2>Results</h2>"""]
    parts += [f"<p>{e(t)}</p>" for t in stats["text"]]
    parts.append("<h3>Tests</h3>" + _table_html(tests[[c for c in cols if c in tests]]))
    if mixed_df is not None:
        mm = stats["mixed_model"]
        var = ", ".join(f"{k} {v:.4g}" for k, v in mm["variance"].items())
        warn = f" Warnings: {e('; '.join(mm['warnings']))}." if mm["warnings"] else ""
        parts.append(f"<h3>Mixed model</h3><p><code>{e(mm['formula'])}</code>, {mm['method']}, {mm['n_obs']} "
                     f"observations, {mm['n_participants']} participants, {mm['n_items']} clips; variances: {e(var)}; "
                     f"converged: {mm['converged']}.{warn}</p>" + _table_html(mixed_df))
    else:
        parts.append(f"<h3>Mixed model</h3><p>Not fitted: {e(stats['mixed_model']['not_fitted'])}</p>")
    parts.append("<h3>Cluster bootstrap</h3>" + _table_html(boot))
    known = " Columns <code>known_*</code>: the parameters the simulated observers were given." \
        if any(c.startswith("known_") for c in estimates) else ""
    parts.append(f"<h3>Observer parameters estimated from the data</h3><p>{known}</p>" + _table_html(estimates))
    if stats["power"]["rows"]:
        import pandas as pd

        parts.append(f"<h3>Participants needed</h3><p>{e(stats['power']['method'])}, power "
                     f"{s.power_target:g}, with the sd of differences observed here.</p>"
                     + _table_html(pd.DataFrame(stats["power"]["rows"])))
    parts.append("<h2>Figures</h2>")
    parts += [f'<figure id="{i}"><img alt="{e(c)}" src="data:image/png;base64,{b}"><figcaption>{e(c)}</figcaption>'
              f"</figure>" for i, c, b in figs]
    parts.append(f"<h2>Provenance</h2><p>{e(versions)}. Created {stats['created']}. Key SHA-256 "
                 f"<code>{stats['inputs']['key']['sha256']}</code>; {len(stats['inputs']['logs'])} logs (SHA-256 in "
                 "stats.json). Tables: <code>tables/*.csv</code>.</p></body></html>")
    return "\n".join(parts)
