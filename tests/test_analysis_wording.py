"""The report's words match its numbers: the TOST's verdict in three words that follow its CI
(and the minimum-effect test where the CI lies beyond the margin), p in APA style everywhere,
never "0.000", no degenerate bootstrap interval printed as one, each Holm family named."""

from __future__ import annotations

import math

import numpy as np
import pytest


@pytest.mark.parametrize("shift,verdict,side", [(0.24, "not equivalent", "above"), (-0.24, "not equivalent", "below"),
                                                (0.0, "equivalent", ""), (0.05, "undecided", "")])
def test_tost_verdict_follows_the_ci(shift, verdict, side):
    from analysis.stats import tost_paired

    rng = np.random.default_rng(1)
    y = rng.uniform(0.02, 0.05, 14)
    x = y + shift + rng.normal(0, 0.01 if shift != 0.05 else 0.05, 14)
    r = tost_paired(x, y, 0.05)
    assert (r.verdict, r.side) == (verdict, side)
    inside = -0.05 < r.ci90_low and r.ci90_high < 0.05
    assert (r.verdict == "equivalent") == inside == r.equivalent
    if verdict == "not equivalent":  # the minimum-effect test rejects exactly when the CI lies beyond the margin
        assert r.p_min_effect < 0.05 and (r.ci90_low > 0.05 if side == "above" else r.ci90_high < -0.05)
        assert r.p_min_effect == pytest.approx(1 - (r.p_upper if side == "above" else r.p_lower))


def test_the_sentence_says_detection_exceeds_the_margin():
    """The issue's case: a 90% CI of [0.200, 0.285] against +-0.05 is a finding, said as one, with
    the minimum-effect test; no "equivalence not shown", no "p > .999"."""
    import pandas as pd

    from analysis.apa import tost
    from analysis.stats import compare

    rng = np.random.default_rng(3)
    amb = rng.uniform(0.02, 0.05, 14)
    det = amb + rng.normal(0.24, 0.08, 14)
    parts = pd.DataFrame([{"participant": f"P{i}", "phase": "first", "detection": d, "ambiguity": a,
                           "difference": d - a} for i, (d, a) in enumerate(zip(det, amb, strict=True))])
    row = compare(parts, margin=0.05).iloc[0].to_dict()
    assert row["tost_ci90_low"] > 0.05
    text = tost(row, "the 1 pooled contrasts")
    assert "not equivalent: detection exceeds the margin" in text and "minimum-effect test" in text
    assert "equivalence not shown" not in text and "> .999" not in text and "p < .001" in text
    assert "Holm over the 1 pooled contrasts" in text


def test_numbers_and_p_values_are_never_printed_as_zero():
    from analysis import apa
    from analysis.report.html import cell

    assert apa.p(0.0) == "p < .001" and apa.p_value(0.0) == "< .001" and apa.p_value(0.2404) == ".240"
    assert apa.p_value(1.0) == "> .999" and apa.p_value(math.nan) == ""
    assert apa.num(0.0, 3) == "0" and apa.num(0.00031, 3) == "3.1e\u221204" and apa.num(-0.2, 3) == "\u22120.200"
    assert cell(0.0, "t_p_holm") == "&lt; .001" and cell(0.0002, "coef") == "2.0e\u221204" and cell(0.0, "rate") == "0"
    assert "0.000" not in "".join(cell(x, c) for x in (0.0, 1e-9, -1e-7, 0.0004) for c in ("p", "coef", "w_p"))


def test_a_degenerate_bootstrap_interval_is_not_printed():
    """Every difference positive: r_rb is 1 in every resample; the interval is not estimable and
    the text says so instead of "95% CI [1.00, 1.00]"."""
    from analysis.apa import wilcoxon as words
    from analysis.stats import wilcoxon

    x, y = np.arange(1.0, 11.0), np.zeros(10)
    w = wilcoxon(x, y, n_boot=500)
    assert w.rank_biserial == 1.0 and w.rb_ci_degenerate and math.isnan(w.rb_ci_low)
    text = words({f"w_{k}": v for k, v in w.__dict__.items()} | {"w_p_holm": w.p})
    assert "[1.00, 1.00]" not in text and "no bootstrap CI" in text


def test_holm_families_are_named_with_their_sizes():
    from analysis.results import families_text, holm_families

    fams = {f["family"]: f["size"] for f in holm_families(2)}
    assert fams == {"pooled contrasts": 3, "conditions": 6, "pairs of conditions": 2}
    text = families_text(holm_families(2))
    assert "the 6 conditions" in text and "the 2 pairs of conditions" in text and "over the three contrasts" not in text
