"""The planned tests with and without the participants a rule set apart: those the preregistered
attention rule excluded (too few catch intervals marked, ``min_catch_hit_rate``), and the possible
duplicates (participants who started from one network address, :attr:`analysis.scoring.load.Sessions.shared_addresses`:
every one after the first of each address is left out).

Each variant reruns the planned tests (each condition's detection - ambiguity per viewing and its
change: the paired t test and the TOST, :func:`analysis.stats.compare_conditions`) on its own set of
participants; the mixed models are not refitted. The report shows the verdicts side by side and
says where a variant's verdict differs from the analysis as planned.
"""

from __future__ import annotations

VARIANTS = ("as planned", "without the attention rule", "without possible duplicates")


def duplicates(sessions) -> list[str]:
    """Every participant after the first (in code order) of each shared network address."""
    out = []
    for _, participants in sessions.shared_addresses:
        out += sorted(participants)[1:]
    return sorted(set(out))


def exclusion_table(r, n_boot: int = 200):
    """One row per variant (:data:`VARIANTS`) x condition x contrast: variant, participants (its
    count), change (who is back in, or left out, against the planned analysis), condition, contrast, n, diff,
    ci90_low, ci90_high, verdict, t_p_holm, differs (its verdict is not the planned analysis').
    ``n_boot``: the t tests' bootstrap resamples (only their effect sizes' CIs use them; the
    verdicts do not)."""
    import pandas as pd

    from analysis.scoring.table import condition_participant_table
    from analysis.stats import compare_conditions

    nan = float("nan")
    s = r.settings
    dup = duplicates(r.sessions)
    variants = [("as planned", list(r.excluded), "")]
    if r.excluded:
        variants.append(("without the attention rule", [], "back in: " + ", ".join(sorted(r.excluded))))
    if dup:
        variants.append(("without possible duplicates", sorted(set(r.excluded) | set(dup)),
                         "left out: " + ", ".join(dup)))
    rows = []
    planned = {}
    for name, leave_out, extra in variants:
        t = condition_participant_table(r.condition_scores, r.scores, leave_out, r.key.conditions)
        tests = compare_conditions(t, margin=s.margin, alpha=s.alpha, seed=s.seed, n_boot=max(n_boot, 100))
        for x in tests.to_dict(orient="records"):
            if isinstance(x.get("tost_verdict"), str):
                verdict = x["tost_verdict"] + (f" ({x['tost_side']})" if x.get("tost_side") else "")
            else:  # fewer than 2 participants in this variant: no test
                verdict = "not tested (fewer than 2 participants)"
            key = (x["condition"], x["contrast"])
            if name == "as planned":
                planned[key] = verdict
            rows.append({"variant": name, "participants": int(t["participant"].nunique()), "change": extra,
                         "condition": x["condition"], "contrast": x["contrast"], "n": x.get("n", 0),
                         "diff": x.get("t_mean_diff", nan), "ci90_low": x.get("tost_ci90_low", nan),
                         "ci90_high": x.get("tost_ci90_high", nan), "verdict": verdict,
                         "t_p_holm": x.get("t_p_holm", nan),
                         "differs": name != "as planned" and planned.get(key) != verdict})
    return pd.DataFrame(rows)


def sentences(table) -> list[str]:
    """Where a variant's verdict differs from the planned analysis', one sentence each."""
    if table is None or not len(table):
        return []
    planned = {(x["condition"], x["contrast"]): x["verdict"] for x in table.to_dict(orient="records")
               if x["variant"] == "as planned"}
    return [f"{x['condition']}, {x['contrast']}: {x['verdict']} {x['variant']} ({x['change']}), against "
            f"{planned[(x['condition'], x['contrast'])]} as planned."
            for x in table.to_dict(orient="records") if x["differs"]]
