"""The other perceptual tests' analyses (analysis.judged.paradigms) against published references (the
Bradley-Terry fit of BradleyTerry2's citations example; R's binom.test example) and against
simulated participants with known preferences and ratings (analysis.simulation.judges)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

CONDITIONS = ["captured", "lstm", "ridge", "control"]
ITEMS = [f"i{k}" for k in range(6)]


def test_bradley_terry_matches_the_published_citations_fit():
    """Stigler's (1994) inter-journal citations as BradleyTerry2 ships them (data/citations.R:
    cited x citing, the cited journal the winner). Turner & Firth (2012, JSS 48(9), section 2.1)
    and Agresti (2002, p. 448) report the log-abilities against Biometrika: Comm Statist -2.9491,
    JASA -0.4796, JRSS-B 0.2690; residual deviance 4.293 on 3 df, AIC 46.39."""
    from analysis.judged.paradigms.ab import bradley_terry

    cited_by = np.array([714, 33, 320, 284, 730, 425, 813, 276, 498, 68, 1072, 325, 221, 17, 142, 188])
    citations = cited_by.reshape(4, 4, order="F")  # R fills column-major: rows cited, columns citing
    journals = ["Biometrika", "Comm Statist", "JASA", "JRSS-B"]
    fit = bradley_terry(citations, journals)
    assert fit.ability[0] == 0 and fit.reference == "Biometrika"
    np.testing.assert_allclose(fit.ability[1:], [-2.9491, -0.4796, 0.2690], atol=5e-5)
    assert fit.deviance == pytest.approx(4.293, abs=5e-4) and fit.df_resid == 3
    assert fit.aic == pytest.approx(46.39, abs=5e-3)
    assert list(fit.table()["condition"]) == journals


def test_preference_ci_is_the_exact_clopper_pearson_interval_r_documents():
    """R's ?binom.test example (Mendel's peas): 682 of 925, 95% CI [0.7076683, 0.7654066]."""
    from analysis.judged.paradigms.ab import preferences

    trials = pd.DataFrame({"participant": "S001", "item": "i0", "a": ["x"] * 925 + ["y"] * 3,
                           "b": ["y"] * 925 + ["x"] * 3, "choice": ["a"] * 682 + ["b"] * 243 + ["none"] * 3})
    (row,) = preferences(trials, ["x", "y"]).to_dict(orient="records")
    assert (row["n"], row["ties"], row["wins_x"], row["wins_y"]) == (925, 3, 682, 243)
    assert row["ci_low"] == pytest.approx(0.7076683, abs=1e-7) and row["ci_high"] == pytest.approx(0.7654066, abs=1e-7)
    assert row["p"] < 1e-40 and row["p_holm"] == row["p"]


def test_ab_analysis_recovers_known_preferences():
    """40 simulated participants x 6 items x 6 pairs; known qualities (logit) 0, -0.5, -1, -2 and a
    side bias of 0.4. The GLMM's abilities within 0.25 of the truth (about 2.5 standard errors),
    its side bias within 0.2; Bradley-Terry without random effects attenuated toward 0 but in
    order; every pair preferred in the right direction, the far pairs Holm-significant."""
    from analysis.judged.paradigms.ab import bradley_terry, choice_glmm, preferences, side_bias, win_matrix
    from analysis.simulation.judges import Observers, ab_trials

    quality = dict(zip(CONDITIONS, [0.0, -0.5, -1.0, -2.0], strict=True))
    trials = ab_trials(Observers(quality, side_bias=0.4, tie_prob=0.05), CONDITIONS, ITEMS, 40, seed=3)
    assert len(trials) == 40 * 6 * 6
    fit = choice_glmm(trials, CONDITIONS)
    assert fit.names == ["side (a)", "lstm", "ridge", "control"] and fit.converged
    np.testing.assert_allclose(fit.beta[1:], [-0.5, -1.0, -2.0], atol=0.25)
    assert fit.beta[0] == pytest.approx(0.4, abs=0.2)
    bt = bradley_terry(win_matrix(trials, CONDITIONS), CONDITIONS)
    assert list(np.argsort(-bt.ability)) == [0, 1, 2, 3]
    prefs = preferences(trials, CONDITIONS)
    assert (prefs["share_x"] > 0.5).all() and len(prefs) == 6
    assert prefs["ties"].sum() == (trials["choice"] == "none").sum()
    far = prefs[(prefs["condition_y"] == "control") | ((prefs["condition_x"] == "captured") &
                                                       (prefs["condition_y"] == "ridge"))]
    assert (far["p_holm"] < 0.01).all()
    bias = side_bias(trials)
    assert bias["ci_low"] > 0.5  # a position bias the counterbalancing cancels out of the preferences


def _expected_acr(q: float, cuts, u_sd: float, v_sd: float, draws: int = 200_000) -> float:
    """E[score] under the cumulative logit P(score <= k) = 1 / (1 + exp(-(cut_k - eta))), averaged
    over the participant and item offsets (Monte Carlo, written here independently)."""
    rng = np.random.default_rng(0)
    eta = q + rng.normal(0, u_sd, draws) + rng.normal(0, v_sd, draws)
    below = [1 / (1 + np.exp(-(c - eta))) for c in cuts]  # P(score <= k), k = 1..4
    return float(np.mean(5 - sum(below)))  # E[score] = sum_k P(score > k) + 1 = 5 - sum_k P(score <= k)


def test_rating_analysis_recovers_known_mean_opinion_scores():
    from analysis.judged.paradigms.rating import contrasts, mos, rating_lmm
    from analysis.simulation.judges import Observers, ratings

    quality = dict(zip(CONDITIONS, [1.5, 0.5, 0.0, -1.5], strict=True))
    obs = Observers(quality, participant_sd=0.4, item_sd=0.2)
    r = ratings(obs, CONDITIONS, ITEMS, 40, seed=5)
    table = mos(r, CONDITIONS).set_index("condition")
    for c in CONDITIONS:
        want = _expected_acr(quality[c], obs.cuts, 0.4, 0.2)
        # the MOS's standard error here is about 0.1 (participants' means sd ~0.5 over 40, the
        # 6 items' shared offsets): 0.25 is 2.5 of them
        assert table.loc[c, "mos"] == pytest.approx(want, abs=0.25), c
        assert table.loc[c, "ci_low"] < table.loc[c, "mos"] < table.loc[c, "ci_high"]
        assert table.loc[c, "participants"] == 40 and table.loc[c, "ratings"] == 240
    pairs = contrasts(r, CONDITIONS, n_boot=200)
    assert len(pairs) == 6 and (pairs["mean_diff"] > 0).all()
    assert (pairs.loc[pairs["condition_y"] == "control", "t_p_holm"] < 0.001).all()
    fit, names = rating_lmm(r, CONDITIONS)
    assert names[0] == "intercept (captured)" and fit.converged
    for k, c in enumerate(CONDITIONS[1:], 1):
        assert fit.beta[k] == pytest.approx(table.loc[c, "mos"] - table.loc["captured", "mos"], abs=0.02)


def test_mushra_screening_flags_careless_raters_and_states_its_rule():
    from analysis.judged.paradigms.mushra import screen, summary
    from analysis.simulation.judges import Observers, mushra

    # an attentive rater scores the hidden reference about 99 (sd 3): below 90 hardly ever, and
    # once in 12 items would be 8% (within the 15% allowed)
    quality = dict(zip(CONDITIONS, [5.0, 0.5, 0.0, -2.0], strict=True))
    r = mushra(Observers(quality, participant_sd=0.2, item_sd=0.1, noise=3.0, careless=(2, 7)), CONDITIONS,
               [f"j{k}" for k in range(12)], 20, seed=11)
    s = screen(r, "captured")
    assert s.excluded == ["S003", "S008"] and set(s.flagged) == {"S003", "S008"}
    assert "below 90 on more than 15% of the items is excluded" in s.rule
    assert screen(r, "captured", exclude=False).excluded == []
    table = summary(r, CONDITIONS, s).set_index("condition")
    assert (table["participants"] == 18).all()
    for c in CONDITIONS:
        want = 100 / (1 + math.exp(-quality[c]))
        assert table.loc[c, "median"] == pytest.approx(want, abs=5), c
        assert table.loc[c, "median_ci_low"] <= table.loc[c, "median"] <= table.loc[c, "median_ci_high"]
        assert table.loc[c, "mean_ci_low"] < table.loc[c, "mean"] < table.loc[c, "mean_ci_high"]
    with pytest.raises(ValueError, match="hidden reference"):
        screen(r[r["condition"] != "captured"], "captured")


def test_real_or_generated_recovers_known_sensitivity():
    """Small offsets, so the expected d' is z(H) - z(F) of the conditions' own probabilities."""
    from scipy.stats import norm

    from analysis.judged.paradigms.real_or_generated import sdt
    from analysis.simulation.judges import Observers, real_or_generated

    quality = dict(zip(CONDITIONS, [1.0, 0.6, 0.0, -2.0], strict=True))
    j = real_or_generated(Observers(quality, participant_sd=0.05, item_sd=0.05), CONDITIONS,
                          [f"j{k}" for k in range(30)], 60, seed=2)
    table = sdt(j, CONDITIONS).set_index("condition")
    assert list(table.index) == ["lstm", "ridge", "control"]
    F = 1 - 1 / (1 + math.exp(-quality["captured"]))  # captured motion answered "generated"
    for c in ("lstm", "ridge", "control"):
        H = 1 - 1 / (1 + math.exp(-quality[c]))
        assert table.loc[c, "d"] == pytest.approx(norm.ppf(H) - norm.ppf(F), abs=0.12), c
        assert table.loc[c, "share_captured"] == pytest.approx(1 - H, abs=0.04), c
    assert table.loc["control", "d_ci_low"] > 1.0
    with pytest.raises(ValueError, match="no captured clip"):
        sdt(j[j["condition"] != "captured"], CONDITIONS)
