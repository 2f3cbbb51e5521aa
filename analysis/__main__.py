"""``python -m analysis``: reports from session logs and the key; simulated observers; power."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from conventions import cli
from conventions.errors import InputError

log = logging.getLogger("analysis")


def _model(args):
    from dataclasses import replace

    from analysis.simulation.observers import ObserverModel

    m = ObserverModel()
    first, repeated = [], []
    for spec in args.condition_hit or ():
        name, _, probs = spec.partition("=")
        values = probs.split(",")
        try:
            p1, p2 = float(values[0]), float(values[-1])
        except ValueError:
            raise InputError(f"--condition-hit {spec!r}: expected NAME=P or NAME=P_FIRST,P_REPEATED") from None
        if not name or len(values) > 2 or not (0 <= p1 <= 1 and 0 <= p2 <= 1):
            raise InputError(f"--condition-hit {spec!r}: expected NAME=P or NAME=P_FIRST,P_REPEATED with "
                                 "probabilities in [0, 1]")
        first.append((name, p1))
        repeated.append((name, p2))
    if not 0 <= args.live_share <= 1:
        raise InputError(f"--live-share {args.live_share:g}: a share of the repeated viewing's stretches, in [0, 1]")
    return replace(m, first=replace(m.first, hit_prob=args.hit_prob, false_alarms_per_min=args.fa_rate,
                                    lag_median_s=args.lag_median, condition_hit_prob=tuple(first)),
                   repeated=replace(m.repeated, hit_prob=args.hit_prob_repeated,
                                    false_alarms_per_min=args.fa_rate_repeated, lag_median_s=args.lag_median_repeated,
                                    condition_hit_prob=tuple(repeated), live_share=args.live_share),
                   item_sd=args.item_sd)


def _session_settings(bundle: Path | None) -> dict:
    """The bundle's session settings that shape a simulated session (phases, breaks)."""
    if bundle is None:
        return {}
    from stimuli.bundle.manifest import read_manifest

    session = read_manifest(bundle).session
    return {"phases": tuple(session.phases), "break_every": session.break_every}


def _settings(args):
    from analysis.results import ReportSettings

    return ReportSettings(lag_s=args.lag, lag_repeated_s=args.lag_repeated,
                          margin=args.margin, alpha=args.alpha, tolerance_s=args.tolerance,
                          segment_s=args.segment, exclude_transitions=not args.include_transitions,
                          exclude_catch=not args.include_catch, min_catch_hit_rate=args.min_catch_hit_rate,
                          n_boot=args.bootstrap, seed=args.seed, strict=args.strict,
                          include_silent=args.include_silent, glmm_inference=args.glmm_inference,
                          n_pb=args.pb_sims, lag_rule=args.lag_rule)


def _report(args) -> int:
    from analysis.report.write import build_report

    stats = build_report(args.key, args.logs, args.out, _settings(args), bundle=args.bundle, plan=args.plan)
    for line in stats.get("text", [])[:3] + [t for j in stats.get("perceptual_tests", []) for t in j["text"][:1]]:
        log.info("%s", line)
    log.info("report: %s (tables: %s, numbers: %s)", args.out / "report.html", args.out / "tables",
             args.out / "stats.json")
    if "plan" in stats:
        log.info("plan %s (SHA-256 %s): %d deviation(s)", args.plan, stats["plan"]["sha256"][:12],
                 len(stats["plan"]["deviations"]))
        for d in stats["plan"]["deviations"]:
            log.info("  %s: planned %s, here %s", d["what"], d["planned"], d["actual"])
    return 0


def _plan(args) -> int:
    from analysis.report.analysis_plan import make_plan, write_analysis_plan

    doc = make_plan(args.study, _settings(args), args.participants, rule=args.rule)
    out = write_analysis_plan(doc, args.out)
    log.info("analysis plan of study %s written to %s: %d participants, margin %g, alpha %g, %d test families; "
             "give it to the report with --plan %s", doc["study"]["study_id"], out, args.participants,
             doc["margin"], doc["alpha"], len(doc["tests"]), out)
    return 0


def _simulate(args) -> int:
    from analysis.simulation.observers import participant_codes, write_logs, write_plans
    from stimuli.bundle.key import read_key

    key = read_key(args.key)
    codes = participant_codes(args.participants, args.first, args.prefix)
    settings = _session_settings(args.bundle)
    if args.plans:
        paths = write_plans(key, args.out, codes, _model(args), seed=args.seed, judges=_judges(args.quality),
                            **({"phases": settings["phases"]} if settings else {}))
        log.info("wrote %d input plans to %s (participants %s-%s, seed %d); run them through the app with: "
                 "python -m study_app BUNDLE --simulate %s --plans %s", len(paths), args.out, codes[0], codes[-1],
                 args.seed, " ".join(codes), args.out)
        return 0
    paths = write_logs(key, args.out, args.participants, _model(args), seed=args.seed, codes=codes,
                       progress=not args.quiet, **settings)
    log.info("wrote %d simulated session logs under %s (participants %s-%s, seed %d)", len(paths), args.out,
             codes[0], codes[-1], args.seed)
    return 0


def _power(args) -> int:

    from analysis.simulation.power import power_analysis
    from stimuli.bundle.key import read_key

    key = read_key(args.key)
    r = power_analysis(key, _model(args), margin=args.margin, phase=args.phase, ns=args.n, pool=args.pool,
                       alpha=args.alpha, n_sim=args.n_sim, seed=args.seed, target=args.target)
    log.info("pool of %d simulated observers: detection - ambiguity %.3f (sd %.3f) in the %s viewing", r["pool"],
             r["pool_mean_difference"], r["pool_sd_difference"], args.phase)
    for row in r["curve"].itertuples():
        log.info("n = %3d: power %.2f simulated, %.2f analytic", row.n, row.power, row.analytic)
    log.info("participants needed for power %.2f (margin %g): %s simulated, %s analytic", args.target, args.margin,
             r["n_needed_simulated"], r["n_needed_analytic"])
    if args.out:
        from conventions.files import write_json_atomic

        args.out.parent.mkdir(parents=True, exist_ok=True)
        doc = {k: v for k, v in r.items() if k != "curve"} | {"curve": r["curve"].to_dict(orient="records")}
        write_json_atomic(args.out, doc, allow_nan=True)
        log.info("wrote %s", args.out)
    return 0


def _judges(text: str | None):
    """The simulated judges of ``--quality NAME=Q,...`` (None: the default)."""
    if not text:
        return None
    from analysis.simulation.judges import Observers

    quality = {}
    for part in text.split(","):
        name, _, value = part.partition("=")
        try:
            quality[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--quality {text!r}: each entry is NAME=NUMBER (e.g. captured=1,model=0.3)") from None
    return Observers(quality)


def _observer_args(p: argparse.ArgumentParser, *, null: bool = False) -> None:
    """The observer model's options, defaults from :class:`analysis.simulation.observers.ObserverModel`;
    ``null``: predicted motion not noticed by default (hit probabilities 0, for power analysis)."""
    from analysis.simulation.observers import ObserverModel

    m = ObserverModel()
    hit, hit_r = (0.0, 0.0) if null else (m.first.hit_prob, m.repeated.hit_prob)
    g = p.add_argument_group("observer model (analysis/simulation/observers.py)")
    g.add_argument("--hit-prob", type=float, default=hit, help="first viewing: probability of noticing a "
                   "predicted interval (default %(default)g)")
    g.add_argument("--hit-prob-repeated", type=float, default=hit_r, help="repeated viewing (default %(default)g)")
    g.add_argument("--fa-rate", type=float, default=m.first.false_alarms_per_min,
                   help="spontaneous marks per minute, first viewing (default %(default)g)")
    g.add_argument("--fa-rate-repeated", type=float, default=m.repeated.false_alarms_per_min,
                   help="repeated viewing (default %(default)g)")
    g.add_argument("--lag-median", type=float, default=m.first.lag_median_s,
                   help="median reaction lag (s), first viewing (default %(default)g)")
    g.add_argument("--lag-median-repeated", type=float, default=m.repeated.lag_median_s,
                   help="repeated viewing (default %(default)g)")
    g.add_argument("--live-share", type=float, default=m.repeated.live_share,
                   help="repeated viewing: share of stretches set while the clip plays, with the lag (the rest "
                        "while paused; default %(default)g)")
    g.add_argument("--item-sd", type=float, default=m.item_sd,
                   help="logit sd of clip effects on noticing (default %(default)g)")
    g.add_argument("--condition-hit", action="append", metavar="NAME=P[,P_REPEATED]",
                   help="hit probability of one condition's intervals (first viewing, and repeated if given; "
                        "other conditions use --hit-prob); repeat for each condition")


def _settings_args(r: argparse.ArgumentParser) -> None:
    """The analysis settings' options, shared by ``report`` and ``plan`` (defaults from
    :class:`analysis.results.ReportSettings`)."""
    from analysis.results import ReportSettings

    d = ReportSettings()
    r.add_argument("--lag", type=float, default=d.lag_s, help="first viewing's reaction lag in seconds: marks are "
                   "moved earlier by it (default %(default)g; the report sweeps 0-1.5 s)")
    r.add_argument("--lag-repeated", type=float, default=d.lag_repeated_s,
                   help="repeated viewing's reaction lag (s): only the edges set while the clip played are moved "
                        "earlier by it (default %(default)g)")
    r.add_argument("--margin", type=float, default=d.margin, help="equivalence margin on detection - ambiguity, in "
                   "rate units (default %(default)g); declare it before looking at the data")
    r.add_argument("--alpha", type=float, default=d.alpha, help="alpha (default %(default)g; TOST uses the 90%% CI)")
    r.add_argument("--tolerance", type=float, default=d.tolerance_s, help="event view and catch checks: seconds after "
                   "an interval within which a mark counts (default %(default)g)")
    r.add_argument("--segment", type=float, default=d.segment_s, help="segment length for d' (s, default %(default)g)")
    r.add_argument("--include-transitions", action="store_true", help="score the crossfades too")
    r.add_argument("--include-catch", action="store_true", help="score catch intervals as captured time")
    r.add_argument("--min-catch-hit-rate", type=float, default=d.min_catch_hit_rate, help="the attention rule: leave "
                   "out participants who marked fewer than this fraction of catch intervals (default %(default)g)")
    r.add_argument("--no-attention-rule", dest="min_catch_hit_rate", action="store_const", const=None,
                   help="exclude no one for missing catch intervals")
    r.add_argument("--lag-rule", choices=("fixed", "practice-median"), default=d.lag_rule,
                   help="first viewing's lag: --lag (fixed), or the practice clips' median hit latency, measured "
                        "before any scored clip is scored (default %(default)s)")
    r.add_argument("--glmm-inference", choices=("cluster-robust", "model"), default=d.glmm_inference,
                   help="the GLMM's tests of coefficients: cluster-robust standard errors by participant (t on "
                        "participants - 1 df; they hold under overdispersion) or the model's (default %(default)s)")
    r.add_argument("--pb-sims", type=int, default=d.n_pb, help="parametric-bootstrap simulations of each GLMM "
                   "likelihood-ratio test (0: none; default %(default)d)")
    r.add_argument("--strict", action="store_true", help="refuse the whole study when one log is unreadable, "
                   "forged, conflicting, of another build or off the session plan (default: exclude that log, list it "
                   "with its reason, and analyse the rest)")
    r.add_argument("--include-silent", action="store_true", help="score sessions recorded without sound (the app's "
                   "--without-audio: simulations and demos); a real study leaves them out")
    r.add_argument("--bootstrap", type=int, default=d.n_boot, help="bootstrap resamples (default %(default)d)")
    r.add_argument("--seed", type=int, default=d.seed, help="seed of every resampling (default %(default)d)")


def _metrics(args) -> int:
    from analysis.metrics.compare import compare, write_metrics

    predicted = {}
    for spec in args.predicted:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise InputError(f"--predicted {spec!r}: NAME=FILE (a system's name and its vertex sequence)")
        if name in predicted:
            raise InputError(f"--predicted: {name!r} named twice")
        predicted[name] = Path(path)
    doc = compare(args.template, args.captured, predicted, args.fps, args.lip_vertices, args.upper_vertices,
                  args.audio, rig=args.rig)
    path = write_metrics(doc, args.out)
    for s in doc["systems"]:
        log.info("%s: LVE %.4g, MVE %.4g, FDD %.4g over %d frames", s["name"], s["lve"], s["mve"], s["fdd"],
                 s["frames"])
    log.info("metrics: %s (table: %s)", path, path.with_name("metrics.csv"))
    return 0


def parser() -> argparse.ArgumentParser:

    p = cli.parser("python -m analysis", "Turn session logs and the hidden key into "
                                "metric reports (eqs. 7-8, detection theory, equivalence tests, mixed models); "
                                "simulate observers; plan the number of participants.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("report", help="score session logs against the key and write the report")
    r.add_argument("--key", type=Path, required=True, help="the build's key (OUT/key or OUT/key/key.json)")
    r.add_argument("--logs", type=Path, required=True, nargs="+", help="folder(s) of session logs (*.jsonl)")
    r.add_argument("--out", type=Path, required=True, help="report folder (report.html, tables/, stats.json)")
    r.add_argument("--bundle", type=Path, help="the bundle (OUT/bundle): checked to belong to the key's build")
    r.add_argument("--plan", type=Path, help="the analysis plan (python -m analysis plan): the report states its "
                   "SHA-256 and every deviation from it")
    _settings_args(r)
    r.set_defaults(run=_report)
    pl = sub.add_parser("plan", help="write the analysis plan before any data (margins, lags, exclusion rules, "
                        "models, tests and their families, alpha, the planned n)")
    pl.add_argument("study", type=Path, help="the study definition (STUDY.toml); only its design is read")
    pl.add_argument("--out", type=Path, required=True, help="the plan file to write (plan.json; never overwritten)")
    pl.add_argument("--participants", type=int, required=True, help="the planned number of participants")
    pl.add_argument("--rule", default="", help="how that number was chosen (e.g. 'power 0.8 for the TOST, "
                    "python -m analysis power ...')")
    _settings_args(pl)
    pl.set_defaults(run=_plan)
    s = sub.add_parser("simulate", help="write session logs of simulated observers (for checks and planning)")
    s.add_argument("--key", type=Path, required=True, help="the build's key")
    s.add_argument("--bundle", type=Path, help="the bundle, for its session settings (phases, breaks)")
    s.add_argument("--participants", type=int, default=12, help="how many (default 12)")
    s.add_argument("--first", type=int, default=1, help="number of the first code (S001, ...; default 1)")
    s.add_argument("--prefix", default="S", help="letters of the codes (default S: S001, S002, ...)")
    s.add_argument("--plans", action="store_true", help="write input plans for simulated participants in the real "
                   "app (OUT/<code>.json) instead of logs")
    s.add_argument("--out", type=Path, required=True, help="log folder (one subfolder per participant), or the "
                   "plan folder with --plans")
    s.add_argument("--seed", type=int, default=0, help="seed (recorded in every log)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    s.add_argument("--quality", metavar="NAME=Q,...", help="with --plans, for a key with judged tests (A/B, ratings, "
                   "real-or-generated): each system's latent quality on the logit scale (analysis/simulation/"
                   "judges.py; default captured=1, every condition 0)")
    _observer_args(s)
    s.set_defaults(run=_simulate)
    w = sub.add_parser("power", help="participants needed for the equivalence test, by simulation and analytically")
    w.add_argument("--key", type=Path, required=True, help="the build's key (its clips and schedules)")
    w.add_argument("--margin", type=float, default=0.05, help="equivalence margin (default 0.05)")
    w.add_argument("--phase", choices=("first", "repeated"), default="first")
    w.add_argument("--n", type=int, nargs="+", default=[6, 8, 12, 16, 24, 32, 48, 64], help="sample sizes")
    w.add_argument("--pool", type=int, default=400, help="simulated observers in the pool (default 400)")
    w.add_argument("--n-sim", type=int, default=2000, help="simulated studies per sample size (default 2000)")
    w.add_argument("--alpha", type=float, default=0.05)
    w.add_argument("--target", type=float, default=0.8, help="power wanted (default 0.8)")
    w.add_argument("--seed", type=int, default=0)
    w.add_argument("--out", type=Path, help="write the result as JSON")
    _observer_args(w, null=True)  # by default: predicted motion not noticed (equivalence holds)
    w.set_defaults(run=_power)
    m = sub.add_parser("metrics", help="LVE, MVE, FDD and the lip-sync offset of vertex sequences against "
                       "captured motion (analysis/metrics)")
    m.add_argument("--template", type=Path, help="the template mesh (.ply, .obj, or .npy of (V, 3))")
    m.add_argument("--rig", help="instead of vertex sequences, weight tracks (Live Link Face CSV, .npz) through "
                   "this rig (an ICT-FaceKit folder, .gltf/.glb/.vrm, or 'ict' for the data directory's)")
    m.add_argument("--captured", type=Path, required=True, help="the captured vertex sequence (.npy or .npz) "
                   "or, with --rig, weight track")
    m.add_argument("--predicted", required=True, nargs="+", metavar="NAME=FILE", help="each system's sequence")
    m.add_argument("--fps", type=float, help="frames/s of .npy sequences (an .npz carries its own)")
    m.add_argument("--lip-vertices", type=Path, help="lip vertex indices (CodeTalker's lve.txt; with --rig: "
                   "default from the rig's lip shapes)")
    m.add_argument("--upper-vertices", type=Path, help="upper-face vertex indices (fdd.txt; with --rig: default "
                   "from its brow shapes)")
    m.add_argument("--audio", type=Path, help="the speech (WAV/FLAC), for the lip-sync offsets")
    m.add_argument("--out", type=Path, required=True, help="folder for metrics.json and metrics.csv")
    m.set_defaults(run=_metrics)
    return p


def main(argv=None) -> int:
    return cli.main(parser(), argv, "analysis")


if __name__ == "__main__":
    sys.exit(main())
