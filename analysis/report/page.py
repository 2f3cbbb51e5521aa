"""The report page: a :class:`~analysis.results.StudyResults` and its stats document as one
self-contained ``report.html`` (figures embedded as PNG). It opens with a summary (one figure,
one table, the planned tests' verdicts in words); the APA paragraphs, every table and figure
follow. Numbers are printed as APA asks (p without its leading zero, never "0.000"; an interval
that a bootstrap could not estimate is said so, not printed as [1.00, 1.00]); every table sits in
a box that scrolls sideways when it is wider than the page.
"""

from __future__ import annotations

import base64
import io

from analysis import apa
from analysis.judged.paradigms import PLUGINS
from analysis.report import figures, sections
from analysis.report.html import e, table
from analysis.results import StudyResults, families_text, summary_table

STYLE = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222;
line-height:1.45} .scroll{overflow-x:auto;max-width:100%;margin:.5em 0} table.t{border-collapse:collapse;
font-size:12px} table.t td,table.t th{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right;
white-space:nowrap} table.t th{position:sticky;top:0;background:#fafafa} figure{margin:1.5em 0}
figcaption{font-size:13px;color:#555} img{max-width:100%} code{background:#f4f4f4;padding:0 3px;
overflow-wrap:anywhere} .verdict{font-weight:600} .note{color:#555;font-size:13px}
table.t td.s{text-align:left} table.t.wrap td{white-space:normal}
ul.verdicts li{margin:.25em 0}"""


def png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)  # a bare Figure (no pyplot): nothing to close
    return base64.b64encode(buf.getvalue()).decode()


def figures_of(r: StudyResults) -> list[tuple[str, str, str]]:
    """(id, caption, base64 PNG) of every figure, the summary first."""
    s, participants, scores = r.settings, r.participants, r.scores
    summ = summary_table(r)
    conds = [str(c) for c in r.key.conditions]
    pool = (f" Detection here pools the predicted intervals of {', '.join(conds[:-1])} and {conds[-1]}; "
            "the summary gives each condition apart." if len(conds) > 1 else "")
    figs = [("summary", "Summary. Left: per viewing, the fraction of captured time marked unnatural (ambiguity, "
             "eq. 8) and of each condition's predicted intervals (detection, eq. 7), mean over participants with "
             "95% CIs. Right: each condition's detection - ambiguity with the TOST's 90% CI; grey: the equivalence "
             f"margin ±{s.margin:g}.", figures.summary(summ, s.margin)),
            ("paired", "Per participant: fraction of captured time (ambiguity) and of predicted intervals "
             "(detection) marked unnatural; lines join one participant's values." + pool,
             figures.paired_points(participants)),
            ("distributions", "Distributions over participants (box: quartiles; points: participants)." + pool,
             figures.distributions(participants)),
            ("lag", f"Lag sweep: rates for reaction lags 0-1.5 s (in the repeated viewing applied to the edges set "
             f"while the clip played); dashed: the first viewing's lag ({s.lag_s:g} s)." + pool,
             figures.lag_sweep(r.lag_sweep, s.lag_s)),
            ("latency", "Onset latency of hits: when participants began marking after a predicted interval "
             "started (guides the choice of lag)." + pool, figures.latencies(scores, s.lag_s)),
            ("sdt", f"Segment signal detection ({s.segment_s:g} s segments, log-linear correction): d' and "
             "criterion c per participant." + pool, figures.sdt_summary(participants)),
            ("catch", "Attention checks: fraction of catch intervals marked per participant.",
             figures.catch_rates(r.catches, s.min_catch_hit_rate))]
    if r.items is not None and len(r.items):
        figs.append(("items", "Per item: the ambiguity and each condition's detection, pooled over the participants "
                     "who saw the item (tables/items.csv).", figures.item_rates(r.items, list(r.key.conditions))))
    if r.power_curve is not None:
        pc = r.power_curve
        figs.append(("power", "Power of the TOST by number of participants (simulated observers).",
                     figures.power_curve(pc["curve"], pc["margin"], pc["target_power"])))
    participants_ = sorted(scores["participant"].unique())
    items: dict[str, list] = {}
    for entry in r.key.entries.values():
        if not entry.practice:
            items.setdefault(entry.item, []).append(entry)
    for item, entries in sorted(items.items()):
        entries.sort(key=lambda x: x.version)
        figs.append((f"timeline-{item}", f"Item {item} (clip {entries[0].clip}): predicted intervals coloured by "
                     "condition and every participant's marks, per version and phase.",
                     figures.timeline(entries, r.marks, participants_, list(r.key.conditions))))
    return [(i, c, png(f)) for i, c, f in figs]


def _data_notes(d: dict) -> str:
    """The sessions left out and the viewings not scored, each with its reason, file and line."""
    items = [f"<li>{e(x['session'])} left out ({e(', '.join(x['files']))}): {e(x['reason'])}</li>"
             for x in d["excluded_sessions"]]
    items += [f"<li>{e(x['participant'])}, clip {e(x['stimulus'])}, {e(x['phase'])} viewing not scored: "
              f"{e(x['reason'])}</li>" for x in d["invalid_viewings"]]
    items += [f"<li>{e(x['participant'])}, clip {e(x['stimulus'])}: first viewing refused by the online server "
              f"({e(x['reason'])}); not scored</li>" for x in d["refused_viewings"]]
    if d["silent_sessions"]:
        items.append(f"<li>{len(d['silent_sessions'])} session(s) recorded without sound scored as asked "
                     f"(--include-silent): {e(', '.join(d['silent_sessions']))}</li>")
    items += [f"<li>Possible duplicates (scored; judge them): participants {e(', '.join(x['participants']))} "
              f"started from one network address (salted hash {e(x['address'])})</li>" for x in d["shared_addresses"]]
    if d["clamped_marks"]:
        items.append(f"<li>{d['clamped_marks']} mark time(s) less than a frame past a clip's end set to its end</li>")
    if d["unchained"]:
        items.append(f"<li>{len(d['unchained'])} log(s) written before the hash chain existed (not tamper-evident)"
                     "</li>")
    return f"<ul>{''.join(items)}</ul>" if items else ""


def random_part(mm: dict) -> str:
    """What a model's random part holds, which variances are at 0 (a singular fit, named), and
    why slopes were dropped (the fallback)."""
    kept = (f"By-participant random slopes for {', '.join(mm['random_slopes'])} against the captured time "
            "(uncorrelated)." if mm["random_slopes"] else "Random intercepts only.")
    singular = mm.get("singular") or []
    sing = (f" <strong>Singular fit</strong>: variance at 0 (relative sd below 1e-4, lme4's isSingular) for "
            f"{e(', '.join(singular))}." if singular else " Not singular: every variance is above 0.")
    if mm["fallback"]:
        what = f" Fallback: {e(mm['fallback'])}."
    elif singular:
        what = " The maximal model was fitted; it is singular (above)."
    else:
        what = " The maximal model was fitted."
    return e(kept) + what + sing


def _model_section(name: str, mm: dict, fixed, *, primary: bool) -> str:
    if "not_fitted" in mm:
        return f"<h3>{name}</h3><p>Not fitted: {e(mm['not_fitted'])}</p>"
    var = ", ".join(f"{k} {apa.sig(v)}" for k, v in mm["variance"].items())
    conv = ("converged" if mm["converged"] else "<strong>did not converge</strong>")
    warn = f" Warnings: {e('; '.join(mm['warnings']))}." if mm["warnings"] else ""
    extra = ""
    if mm.get("family") == "binomial":
        extra = (f" Coefficients are log odds (odds ratio = e<sup>b</sup>). Pearson dispersion "
                 f"{apa.num(mm['dispersion'], 2)}" + (" (well above 1: the standard errors are too small by about "
                                                     "its square root)." if mm["dispersion"] > 1.5 else "."))
    extra += sections.items_note(mm)
    label = " (primary)" if primary else ""
    return (f"<h3>{name}{label}</h3><p><code>{e(mm['formula'])}</code>; {e(mm['method'])}; {mm['n_obs']} "
            f"observations, {mm['n_participants']} participants, {mm['n_items']} items; variances: {e(var)}; "
            f"{conv}; standard errors: {e(mm.get('se_method', ''))}. {random_part(mm)}{extra}{warn}</p>"
            + table(fixed))


SHORT_VERDICT = {("equivalent", ""): "equivalent", ("not equivalent", "above"): "not equivalent (exceeds the margin)",
                 ("not equivalent", "below"): "not equivalent (below the margin)", ("undecided", ""): "undecided"}


def _summary(r: StudyResults, stats: dict, summary_png: str | None) -> str:
    """The summary: the first figure, its table, and the planned tests' verdicts in words. A
    verdict follows the unadjusted 90% CI; where Holm's adjustment over the family does not
    confirm it, the table marks it (†) and the sentence says so."""
    import pandas as pd

    s = r.settings
    summ = summary_table(r)
    fam = next((f for f in stats["multiple_comparisons"]["families"] if f["family"] == "conditions"), None)
    rows, verdicts, dagger = [], [], False
    sens = {(x["condition"], x["contrast"]): x for x in r.sensitivity.to_dict(orient="records")} \
        if r.sensitivity is not None and len(r.sensitivity) else {}
    for x in summ.to_dict(orient="records"):
        rate = f"{apa.num(x['mean'], 3)} [{apa.num(x['ci_low'], 3)}, {apa.num(x['ci_high'], 3)}]"
        if x["type"] == "captured":
            rows.append({"viewing": x["phase"], "type": "captured time (ambiguity)", "n": x["n"],
                         "rate [95% CI]": rate, "detection - ambiguity [90% CI]": "", "equivalence": "",
                         "TOST p (Holm)": "", "minimum-effect p (Holm)": "", "t test p (Holm)": ""})
            continue
        if not isinstance(x["verdict"], str):
            continue
        key = (x["verdict"], x["side"] or "")
        decided = x["verdict"] != "undecided"
        unconfirmed = decided and not (x["equivalence_p_holm"] < s.alpha)
        dagger |= unconfirmed
        rows.append({"viewing": x["phase"], "type": f"{x['type']} (detection)", "n": x["n"], "rate [95% CI]": rate,
                     "detection - ambiguity [90% CI]": f"{apa.num(x['diff'], 3)} [{apa.num(x['diff_low'], 3)}, "
                                                       f"{apa.num(x['diff_high'], 3)}]",
                     "equivalence": SHORT_VERDICT.get(key, "undecided") + (" †" if unconfirmed else ""),
                     "TOST p (Holm)": apa.p_value(x["tost_p_holm"]),
                     "minimum-effect p (Holm)": apa.p_value(x["min_effect_p_holm"]) if x["verdict"] == "not equivalent"
                     else "", "t test p (Holm)": apa.p_value(x["t_p_holm"])})
        test = "minimum-effect test" if x["verdict"] == "not equivalent" else "TOST"
        direction = "detection above ambiguity" if x["diff"] > 0 else "detection below ambiguity"
        caveat = (f"; <strong>not confirmed after Holm's adjustment</strong> (p = "
                  f"{e(apa.p_value(x['equivalence_p_holm']))} &ge; {s.alpha:g})" if unconfirmed else "")
        firm = _firmness(sens.get((x["type"], x["phase"])))
        verdicts.append(f"<li><strong>{e(x['type'])}, {e(x['phase'])} viewing</strong>: <span class='verdict'>"
                        f"{e(apa.VERDICT_WORDS.get(key, 'undecided'))}</span> (90% CI [{apa.num(x['diff_low'], 3)}, "
                        f"{apa.num(x['diff_high'], 3)}], margin ±{s.margin:g}; {test} "
                        f"{e(apa.p(x['equivalence_p_holm']))}, Holm over the {fam['size'] if fam else '?'} "
                        f"condition x contrast tests{caveat}); paired t test: {direction}, "
                        f"{e(apa.p(x['t_p_holm']))} (Holm).{firm}</li>")
    for x in stats.get("model_comparison", {}).get("tests", []):
        if x["model"] == "GLMM":
            if x.get("note"):
                verdicts.append(f"<li><strong>{e(x['term'])}</strong> (GLMM): {e(x['note'])}.</li>")
                continue
            pb = (f"; parametric bootstrap p = {e(apa.p_value(x['p_pb']))} ({x['pb_sims']} simulations)"
                  if x.get("pb_sims") else "")
            verdicts.append(f"<li><strong>{e(x['term'])}</strong> (GLMM, the primary model; likelihood ratio): "
                            f"&chi;&sup2;({x['df']}) = {apa.num(x['lr'])}, {e(apa.p(x['p']))}"
                            + (" (boundary mixture)" if x["reference"].startswith("chi-bar") else "")
                            + f"{pb}; H0: {e(x['hypothesis'])}.</li>")
    note = ("<p class='note'>† The verdict follows the unadjusted 90% CI; Holm's adjustment over the family does "
            "not confirm it (its p is at or above alpha).</p>" if dagger else "")
    figure = (f'<figure id="summary"><img alt="summary figure" src="data:image/png;base64,{summary_png}"></figure>'
              if summary_png else "")
    return ("<h2>Summary</h2>" + figure + table(pd.DataFrame(rows), wrap=True) + note
            + "<h3>Planned tests</h3><ul class='verdicts'>" + "".join(verdicts) + "</ul>")


def _firmness(row: dict | None) -> str:
    """How firm a planned verdict is (:mod:`analysis.sensitivity`): where the methods disagree and
    where the lag turns it; "" when every method agrees at every lag."""
    if not row:
        return ""
    out = []
    if not row.get("agree", True):
        out.append("the methods disagree (see Sensitivity: the planned tests under every model)")
    if row.get("lags"):
        out.append(f"the verdict changes within the lag table: {row['lags']}")
    return (" <strong>Firmness</strong>: " + e("; ".join(out)) + ".") if out else " Firm: every method and lag agree."


TEST_COLUMNS = ["contrast", "n", "mean_x", "mean_y", "t_t", "t_df", "t_p", "t_p_holm", "t_dz", "w_V", "w_p",
                "w_p_holm", "w_rank_biserial", "w_rb_ci_low", "w_rb_ci_high", "tost_ci90_low", "tost_ci90_high",
                "tost_verdict", "tost_p", "tost_p_holm", "tost_p_min_effect", "min_effect_p_holm"]


def render(stats: dict, r: StudyResults, figs) -> str:
    """The page (module docstring): each section's parts, in order, one per line."""
    summary_png = next((b for i, _, b in figs if i == "summary"), None)
    parts = [_head(stats, r), _summary(r, stats, summary_png), _settings(stats, r)]
    parts += _results(stats, r)
    parts += _models(stats, r)
    parts += _planning(stats, r)
    parts.append(judged_section(stats, r, figs))
    parts.append("<h2>Figures</h2>")
    parts += [f'<figure id="{i}"><img alt="{e(c)}" src="data:image/png;base64,{b}"><figcaption>{e(c)}</figcaption>'
              f"</figure>" for i, c, b in figs if i != "summary" and not i.startswith("test-")]
    versions = ", ".join(f"{k} {v}" for k, v in stats["versions"].items())
    parts.append(f"<h2>Provenance</h2><p>{e(versions)}. Created {stats['created']}. Key SHA-256 "
                 f"<code>{stats['inputs']['key']['sha256']}</code>; {len(stats['inputs']['logs'])} logs (SHA-256 in "
                 "stats.json). Tables: <code>tables/*.csv</code>.</p></body></html>")
    return "\n".join(parts)


def _head(stats: dict, r: StudyResults) -> str:
    """The page's head and the data's first paragraph, with the notes a reader needs first."""
    d = stats["data"]
    excluded = "; ".join(f"{p} ({why})" for p, why in d["excluded_participants"].items()) or "none"
    simulated = (f"<strong>{d['simulated_sessions']} of the {d['sessions']} scored sessions are simulated</strong> "
                 "(their logs say so)." if d["simulated_sessions"] else "")
    not_scored = ", ".join(f"{n} {why}" for why, n in sorted(d["rows_excluded"].items())) or "none"
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>Report: {e(stats['inputs']['key']['stimulus_set'][:12])}</title><style>{STYLE}</style></head><body>
<h1>Perception study report</h1>
<p>Stimulus set <code>{e(stats['inputs']['key']['stimulus_set'])}</code>; {d['participants']} participants
({len(d['excluded_participants'])} excluded: {e(excluded)}) in {d['sessions']} scored sessions
({d['log_files']} log files), {d['rows_scored']} scored clip viewings; incomplete sessions:
{len(d['incomplete'])}; logs with a cut-short last line: {len(d['truncated'])}.
{simulated} Clip viewings not scored: {e(not_scored)}.</p>
{sections.top_notes(stats, r)}{_data_notes(d)}"""


def _settings(stats: dict, r: StudyResults) -> str:
    s = r.settings
    plan = _plan_section(stats.get("plan"))
    return f"""<h2>Settings</h2><p>Reaction lag {s.lag_s:g} s in the first viewing, {s.lag_repeated_s:g} s in
the repeated one (only on the edges set while the clip played); equivalence margin &plusmn;{s.margin:g} on
detection &minus; ambiguity; alpha {s.alpha:g} (the TOST's CI is the {100 - 200 * s.alpha:g}% CI); transition zones
{'excluded' if s.exclude_transitions else 'included'}; catch intervals {'excluded' if s.exclude_catch else 'included'};
bootstrap {s.n_boot} resamples, seed {s.seed}.</p>
{sections.lag_paragraph(r)}
<p>Multiple comparisons: {e(families_text(stats['multiple_comparisons']['families']))}</p>
<p>Primary model: {e(stats['models']['primary'])}</p>{plan}"""


def _results(stats: dict, r: StudyResults) -> list[str]:
    """The sentences, the pooled tests and, with several conditions, each condition's."""
    import pandas as pd

    parts = ["<h2>Results</h2>" + "".join(f"<p>{e(t)}</p>" for t in stats["text"])]
    conds = [str(c) for c in r.key.conditions]
    scope = f", pooled over {e(', '.join(conds))}" if len(conds) > 1 else ""
    parts.append(f"<h3>Tests (all predicted intervals{scope})</h3>" + table(r.tests, TEST_COLUMNS))
    if "conditions" in stats and len(stats["conditions"]["names"]) > 1:
        c = stats["conditions"]
        parts.append(f"<h3>Conditions</h3><p>{len(c['names'])} conditions: {e(', '.join(c['names']))}. Detection "
                     "(eq. 7) with P = each condition's intervals; ambiguity (eq. 8) as above.</p>"
                     + table(pd.DataFrame(c["summary"])))
        parts += [f"<p>{e(t)}</p>" for t in c["text"]]
        parts.append("<h4>Each condition against ambiguity</h4>" + table(r.condition_tests,
                                                                         ["condition", *TEST_COLUMNS]))
        if len(r.condition_pairs):
            parts.append("<h4>Pairs of conditions (detection)</h4>" + table(r.condition_pairs))
        if r.condition_bootstrap is not None and len(r.condition_bootstrap):
            parts.append("<h4>Cluster bootstrap per condition (detection &minus; ambiguity)</h4>"
                         + table(r.condition_bootstrap))
    return parts


def _models(stats: dict, r: StudyResults) -> list[str]:
    """The two mixed models and their comparison."""
    import pandas as pd

    parts = ["<h2>Mixed models</h2>",
             _model_section("Binomial GLMM of marked segments", stats["glmm"],
                            r.glmm.fixed if r.glmm is not None else None, primary=True),
             _model_section("Linear mixed model of the rates", stats["mixed_model"],
                            r.mixed.fixed if r.mixed is not None else None, primary=False)]
    mc = stats.get("model_comparison", {})
    if r.lrt is not None and len(r.lrt):
        parts.append("<h3>Model comparison</h3><p>Likelihood-ratio tests: each model against one without the term, "
                     "with the same random part (the LMM by maximum likelihood). A variance tested at 0 lies on the "
                     "boundary: its p is from the chi-bar-squared mixture (p_naive: the plain chi-square). Not "
                     "adjusted for multiplicity.</p>" + table(r.lrt))
        crit = pd.DataFrame([{"model": k, **v} for k, v in mc.get("criteria", {}).items()])
        parts.append("<h4>Information criteria</h4>" + table(crit))
    return parts


def _planning(stats: dict, r: StudyResults) -> list[str]:
    """Sensitivity, the lag table, power, the observers' parameters, items and the bootstrap."""
    import pandas as pd

    s = r.settings
    parts = ["<h2>Sensitivity and planning</h2>", sections.sensitivity_section(r), sections.exclusions_section(r),
             sections.speech_section(r, stats)]
    parts.append("<h3>Main results at other reaction lags</h3><p>Both viewings' lags set to each value (the repeated "
                 "viewing's only on edges set while the clip played); the TOST's 90% CI and verdict against the "
                 f"margin ±{s.margin:g}; unadjusted t test p.</p>" + table(r.lag_table))
    if stats["power"]["rows"]:
        parts.append(f"<h3>Participants needed</h3><p>{e(stats['power']['method'])}, power {s.power_target:g}: for "
                     "all predicted intervals and for each condition, with that condition's own sd of differences "
                     "(an empty n: equivalence cannot be shown if the true difference is the observed one, beyond "
                     "the margin).</p>" + table(pd.DataFrame(stats["power"]["rows"])))
    known = " Columns <code>known_*</code>: the parameters the simulated observers were given." \
        if any(c.startswith("known_") for c in r.estimates) else ""
    parts.append("<h3>Observer parameters estimated from the data</h3><p>With 95% intervals from a bootstrap over "
                 f"participants ({s.n_boot} resamples, seed {s.seed}).{known}</p>" + table(r.estimates))
    if r.items is not None:
        parts.append("<h3>Per-item rates</h3><p>Pooled over the participants who saw each item "
                     "(<code>tables/items.csv</code>).</p>" + table(r.items))
    parts.append("<h3>Cluster bootstrap</h3>" + table(r.bootstrap))
    return parts


def judged_figures(r: StudyResults) -> list[tuple[str, str, str]]:
    """(id, caption, base64 PNG) of each judged test's figure (:func:`analysis.report.figures.judged`)."""
    return [(f"test-{j.name}", f"{j.title}: {PLUGINS[j.type].CAPTION}.", png(figures.judged(j)))
            for j in r.judged]


def judged_section(stats: dict, r: StudyResults, figs) -> str:
    """The judged tests' sections: each test's question, APA sentences, tables and figure."""
    if not r.judged:
        return ""
    parts = ["<h2>Other perceptual tests</h2>"]
    by_id = {i: (c, b) for i, c, b in figs}
    for j, rec in zip(r.judged, stats.get("perceptual_tests", []), strict=True):
        parts.append(f"<h3>{e(j.title)}</h3><p>Question: &ldquo;{e(j.params.question)}&rdquo;. Systems: "
                     f"{e(', '.join(j.conditions))}; {rec['trials']} answers from {rec['participants']} "
                     "participant(s).</p>")
        parts += [f"<p>{e(t)}</p>" for t in j.text]
        parts += [f"<p class='note'>{e(n)}.</p>" for n in j.notes]
        just = j.values.get("rating_lmm", {}).get("justification")
        if just:
            parts.append(f"<p class='note'>Mixed model: score ~ condition + (1 | participant) + (1 | item), REML; "
                         f"{e(just)}.</p>")
        notes = {"bradley_terry": f"Bradley-Terry abilities (log odds of being preferred), {e(j.conditions[0])} = 0.",
                 "choice_glmm": f"logit P(a chosen) = side + &lambda;<sub>a</sub> &minus; &lambda;<sub>b</sub>, "
                                f"&lambda; of {e(j.conditions[0])} = 0, participant and item random intercepts "
                                "(Laplace); each term is a system's &lambda;."}
        for name, t in j.tables.items():
            note = f"<p class='note'>{notes[name]}</p>" if name in notes else ""
            parts.append(f"<h4>{e(name.replace('_', ' '))}</h4>{note}" + table(t))
        fig = by_id.get(f"test-{j.name}")
        if fig is not None:
            parts.append(f'<figure id="test-{j.name}"><img alt="{e(fig[0])}" src="data:image/png;base64,{fig[1]}">'
                         f"<figcaption>{e(fig[0])}</figcaption></figure>")
    return "".join(parts)


def render_judged(stats: dict, r: StudyResults, figs) -> str:
    """The page of a study that ran judged tests alone (no detection test)."""
    d = stats["data"]
    versions = ", ".join(f"{k} {v}" for k, v in stats["versions"].items())
    return "\n".join([
        f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>Report: {e(stats['inputs']['key']['stimulus_set'][:12])}</title><style>{STYLE}</style></head><body>
<h1>Perception study report</h1>
<p>Stimulus set <code>{e(stats['inputs']['key']['stimulus_set'])}</code>; {d['participants']} participants in
{d['sessions']} sessions ({d['log_files']} log files); incomplete sessions: {len(d['incomplete'])}.</p>
{_data_notes(d)}""", _plan_section(stats.get("plan")), judged_section(stats, r, figs),
        f"<h2>Provenance</h2><p>{e(versions)}. Created {stats['created']}. Key SHA-256 "
        f"<code>{stats['inputs']['key']['sha256']}</code>; {len(stats['inputs']['logs'])} logs (SHA-256 in "
        "stats.json). Tables: <code>tables/*.csv</code>.</p></body></html>"])


def _plan_section(plan: dict | None) -> str:
    if not plan:
        return "<p class='note'>No analysis plan given (<code>--plan</code>).</p>"
    devs = plan["deviations"]
    items = "".join(f"<li>{e(x['what'])}: planned {e(str(x['planned']))}, here {e(str(x['actual']))}"
                    + (f" ({e(x['note'])})" if x.get("note") else "") + "</li>" for x in devs)
    return (f"<h3>Analysis plan</h3><p><code>{e(plan['path'])}</code>, SHA-256 <code>{plan['sha256']}</code>, "
            f"written {e(plan['created'])}. " + (f"{len(devs)} deviation(s) from it:</p><ul>{items}</ul>" if devs
                                                 else "No deviation from it.</p>"))
