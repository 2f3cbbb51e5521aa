"""The report page's sections on how firm its results are: the data notes at the top, the reaction
lag and the latencies beside it, each planned test under every model (:mod:`analysis.sensitivity`),
with and without the participants a rule set apart (:mod:`analysis.robustness`), and detection by
speech state (:mod:`analysis.models.speech_state`). Each takes the results and the stats document and
returns HTML (:mod:`analysis.report.page` assembles them)."""

from __future__ import annotations

import math

from analysis import apa
from analysis.report.html import e, table


def top_notes(stats: dict, r) -> str:
    """What a reader must know before any number: silent sessions included, participants the
    attention rule left out, possible duplicates."""
    d, s = stats["data"], r.settings
    items = []
    if d["silent_sessions"]:
        items.append(f"<strong>{len(d['silent_sessions'])} session(s) recorded without sound are included</strong> "
                     f"(--include-silent; a real study leaves them out): {e(', '.join(d['silent_sessions']))}.")
    if s.min_catch_hit_rate is not None:
        left = d["excluded_participants"]
        items.append(f"Attention rule (preregistered in the plan): participants who marked fewer than "
                     f"{s.min_catch_hit_rate:g} of the catch intervals are left out; "
                     + (f"<strong>{len(left)} left out</strong>: " + e("; ".join(f"{p} ({w})" for p, w in left.items()))
                        if left else "nobody was") + ".")
    else:
        items.append("No attention rule: nobody is left out for missing catch intervals.")
    if d["shared_addresses"]:
        items.append("Possible duplicates (started from one network address): " + e("; ".join(
            ", ".join(x["participants"]) for x in d["shared_addresses"])) + "; analysed, and shown without them in "
            "<a href='#exclusions'>With and without exclusions</a>.")
    return "<ul class='notes'>" + "".join(f"<li>{x}</li>" for x in items) + "</ul>"


def lag_paragraph(r) -> str:
    """The lag used, by which rule, beside the latencies measured in the same data."""
    c, s = r.lag_choice, r.settings
    if c is None:
        return ""
    how = ("fixed in the plan" if c.rule == "fixed" else
           "set by the plan's rule: the median first-viewing hit latency of the practice clips, which are never "
           "scored, measured before any scored clip was scored")

    def med(x, n):
        return f"{apa.num(x, 2)} s ({n} hits)" if math.isfinite(x) else "none (no hit)"

    note = f" {e(c.note)}." if c.note else ""
    return (f"<p>Reaction lag of the first viewing: <strong>{s.lag_s:g} s</strong>, {how}; the repeated viewing's: "
            f"{s.lag_repeated_s:g} s. Measured here: the median hit latency is "
            f"{med(c.practice_median_s, c.practice_hits)} on the practice clips and "
            f"{med(c.scored_median_s, c.scored_hits)} on the scored clips (first viewing, "
            f"marks as recorded).{note} The verdicts at every lag from 0.3 to 0.9 s are in the lag table.</p>")


SENSITIVITY_COLUMNS = ["condition", "contrast", "t_estimate", "t_ci90_low", "t_ci90_high", "t_verdict", "t_p",
                       "boot_estimate", "boot_ci90_low", "boot_ci90_high", "boot_verdict", "boot_excludes_0",
                       "lmm_estimate", "lmm_ci90_low", "lmm_ci90_high", "lmm_verdict", "lmm_p", "glmm_estimate",
                       "glmm_ci90_low", "glmm_ci90_high", "glmm_p", "agree", "lags"]


def sensitivity_section(r) -> str:
    from analysis.sensitivity import sentences

    t = r.sensitivity
    if t is None or not len(t):
        return ""
    inference = ("cluster-robust standard errors by participant, t on participants - 1 df"
                 if r.settings.glmm_inference == "cluster-robust" else "the model's standard errors, Wald z")
    text = "".join(f"<p>{e(x)}</p>" for x in sentences(t)) or "<p>Every method agrees on every planned test.</p>"
    return ("<h3 id='sensitivity'>Sensitivity: the planned tests under every model</h3><p>Each condition's "
            "detection &minus; ambiguity (first viewing, repeated viewing, and its change), estimated by the paired "
            "t test (the summary's verdict; p Holm-adjusted), the cluster bootstrap over participants, the LMM and "
            f"the GLMM ({e(inference)}, as the plan says), each with its 90% interval and its verdict against the "
            f"margin ±{r.settings.margin:g}. The GLMM's difference is in marked segments, not eq. 7's share of time: "
            "no verdict against the margin, only its test against 0. <em>Verdict at other lags</em>: where the t "
            "test's verdict changes within the lag table.</p>" + table(t, SENSITIVITY_COLUMNS) + text)


def exclusions_section(r) -> str:
    from analysis.robustness import sentences

    t = r.exclusions
    if t is None or not len(t):
        return ""
    variants = sorted(set(t["variant"]) - {"as planned"})
    if not variants:
        return ("<h3 id='exclusions'>With and without exclusions</h3><p>Nobody was left out by the attention rule "
                "and no two participants shared a network address: there is no other set of participants to "
                "compare.</p>")
    text = "".join(f"<p>{e(x)}</p>" for x in sentences(t)) or "<p>No verdict changes.</p>"
    return ("<h3 id='exclusions'>With and without exclusions</h3><p>The planned tests (paired t test and TOST per "
            f"condition) rerun {e(' and '.join(variants))}.</p>"
            + table(t, ["variant", "participants", "change", "condition", "contrast", "n", "diff", "ci90_low",
                        "ci90_high", "verdict", "t_p_holm", "differs"]) + text)


def speech_section(r, stats: dict) -> str:
    from analysis.models.speech_state import listening_effect

    if r.speech_states is None or not len(r.speech_states):
        return ("<h3 id='speech'>Speech state</h3><p class='note'>The key records no speaking time (a build before "
                "speech states): detection by speech state is not available.</p>")
    head = ("<h3 id='speech'>Speech state</h3><p>Detection (and, for the captured time, ambiguity) by whether the "
            "avatar was speaking or listening (the other party's turn, or a pause; stimuli.design.speech), pooled over "
            "participants: the time scored in each state, its share of the type's time, and the rate marked.</p>"
            + table(r.speech_states))
    if r.glmm_state is None:
        return head + f"<p class='note'>No GLMM with speech state: {e(r.glmm_state_why or 'not fitted')}.</p>"
    eff = listening_effect(r.glmm_state)
    said = (f" Listening against speaking: b = {apa.num(eff['coef'])}, SE = {apa.num(eff['se'])}, "
            f"{apa.p(eff['p'])}, OR = {apa.num(eff['odds_ratio'])}." if eff else "")
    return (head + f"<h4>The GLMM with speech state</h4><p><code>{e(r.glmm_state.formula)}</code>: the "
            f"conditions' differences from the captured time adjusted for the state they fell in.{e(said)}</p>"
            + table(r.glmm_state.fixed))


def items_note(mm: dict) -> str:
    """A note where the items are too few for their variance to be estimated well."""
    n = mm.get("n_items", 0)
    if not n or n >= 5:
        return ""
    return (f" <strong>Only {n} items</strong>: an item variance from fewer than 5 levels is poorly determined "
            "(it may well be 0 or far larger), so these results generalize to other clips only as far as these "
            "clips stand for them.")
