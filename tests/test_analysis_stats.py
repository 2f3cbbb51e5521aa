"""Statistics against published reference results (numbers computed by others, cited per test),
through the code paths the report uses (analysis.stats.compare, analysis.models.lmm.fit_reml)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from analysis.stats import compare, holm, paired_t, tost_paired, wilcoxon

# R's `sleep` data (Cushny & Peebles 1905, as in R's datasets package): extra hours of sleep of
# 10 patients under drug 1 and drug 2.
SLEEP_1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0]
SLEEP_2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4]


def _participants(x, y, phase="first"):
    """A participant table (analysis.scoring.table.participant_table's columns) with detection = x, ambiguity = y."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return pd.DataFrame({"participant": [f"P{k + 1:03d}" for k in range(len(x))], "phase": phase,
                         "detection": x, "ambiguity": y, "difference": x - y})


def test_paired_t_matches_r_t_test_on_sleep():
    """R: with(sleep, t.test(extra[group == 1], extra[group == 2], paired = TRUE)) prints
    t = -4.0621, df = 9, p-value = 0.002833, 95 percent CI -2.4598858 -0.7001142, mean of the
    differences -1.58 (R's ?t.test example; the same output is reproduced in many R tutorials)."""
    r = compare(_participants(SLEEP_1, SLEEP_2), margin=0.5).set_index("contrast").loc["first"]
    assert round(r["t_t"], 4) == -4.0621 and r["t_df"] == 9 and round(r["t_p"], 6) == 0.002833
    assert round(r["t_ci_low"], 7) == -2.4598858 and round(r["t_ci_high"], 7) == -0.7001142
    assert r["t_mean_diff"] == pytest.approx(-1.58)


def test_wilcoxon_matches_r_wilcox_test_on_sleep():
    """R: wilcox.test(extra[1:10], extra[11:20], paired = TRUE) on sleep prints "Wilcoxon signed
    rank test with continuity correction", V = 0, p-value = 0.009091 (ties and a zero difference:
    the normal approximation)."""
    r = compare(_participants(SLEEP_1, SLEEP_2), margin=0.5).set_index("contrast").loc["first"]
    assert r["w_V"] == 0 and round(r["w_p"], 6) == 0.009091
    assert r["w_method"] == "normal approximation with continuity correction"
    assert r["w_rank_biserial"] == -1.0  # every nonzero difference is negative


def test_wilcoxon_exact_matches_r_help_example():
    """R's ?wilcox.test example (Hollander & Wolfe 1973, p. 29: depression scale at the first and
    second visit): wilcox.test(x, y, paired = TRUE, alternative = "greater") gives V = 40,
    p-value = 0.01953 (= 10/512, exact); the two-sided exact p is twice that."""
    x = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30]
    y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29]
    w = wilcoxon(x, y)
    assert w.V == 40 and w.method == "exact" and w.p == pytest.approx(2 * 10 / 512)


# The "clinic" data of R's multeq package (Hasler), as printed in statsmodels' test suite
# (statsmodels/stats/tests/test_tost.py): var1 and var2 of two groups of 15.
CLINIC_VAR1 = [2.84, 2.51, 2.41, 2.95, 3.14, 3.79, 4.14, 3.85, 3.02, 3.45, 5.37, 3.81, 4.19, 3.16, 3.84,
               2.60, 2.82, 2.18, 3.46, 4.01, 3.04, 3.47, 4.06, 2.91, 3.59, 4.51, 3.16, 3.86, 3.31, 3.02]
CLINIC_VAR2 = [4.00, 3.26, 4.14, 3.42, 3.25, 4.34, 4.97, 4.31, 3.11, 3.41, 5.02, 4.21, 4.59, 5.30, 4.32,
               3.76, 3.66, 3.65, 3.60, 3.48, 2.87, 3.24, 3.92, 3.99, 4.21, 4.21, 3.31, 3.61, 2.97, 2.73]


def test_tost_matches_r_equivalence_package():
    """R package equivalence (Robinson), tost(clinic$var1[1:15] - clinic$var1[16:30], eps = 0.6):
    mean 0.1646667, CI (the 90% one) -0.0744337 to 0.4037670, p = 0.003166881, "rejected" (i.e.
    equivalent); for var2: mean 0.5626667, CI 0.1261653 to 0.9991680, p = 0.4412034, "not
    rejected". Values as recorded from R in statsmodels' test_tost.py."""
    for var, mean, lo, hi, p, equivalent in (
            (CLINIC_VAR1, 0.1646666666666667, -0.0744336620516462, 0.4037669953849797, 0.003166881489265175, True),
            (CLINIC_VAR2, 0.5626666666666665, 0.1261653305099018, 0.999168002823431, 0.4412034046017588, False)):
        r = compare(_participants(var[:15], var[15:]), margin=0.6).set_index("contrast").loc["first"]
        assert r["tost_mean_diff"] == pytest.approx(mean, rel=1e-12)
        assert r["tost_ci90_low"] == pytest.approx(lo, rel=1e-9) and r["tost_ci90_high"] == pytest.approx(hi, rel=1e-9)
        assert r["tost_p"] == pytest.approx(p, rel=1e-9) and bool(r["tost_equivalent"]) is equivalent


def test_paired_t_matches_r_on_clinic():
    """R: t.test(clinic$var1[16:30], clinic$var1[1:15], paired = TRUE): t = 1.213001548676048,
    df = 14, p = 0.245199929713149, CI (-0.1264911434745851, 0.4558244768079186) (statsmodels'
    test_tost.py)."""
    r = paired_t(CLINIC_VAR1[:15], CLINIC_VAR1[15:])
    assert r.t == pytest.approx(1.213001548676048, rel=1e-10) and r.df == 14
    assert r.p == pytest.approx(0.245199929713149, rel=1e-9)
    assert (r.ci_low, r.ci_high) == pytest.approx((-0.1264911434745851, 0.4558244768079186), rel=1e-9)


# lme4's Penicillin data (Davies & Goldsmith 1972): inhibition-zone diameter (mm) of 6 penicillin
# samples (columns A-F) on 24 plates (rows a-x); from R's lme4 package (via the Rdatasets CSV).
PENICILLIN = """27 23 26 23 23 21  27 23 26 23 23 21  25 21 25 24 24 20  26 23 25 23 23 20
25 22 26 22 23 20  24 22 25 23 22 19  24 20 23 21 22 19  26 22 26 24 24 21  24 21 24 22 22 20
24 21 24 23 22 19  26 23 26 24 24 21  25 22 26 24 24 20  26 24 26 24 25 22  26 23 26 23 23 20
26 23 25 24 24 22  25 22 25 23 23 20  25 21 24 23 23 20  25 22 24 23 23 19  24 21 23 21 21 19
26 23 26 24 24 21  25 21 24 22 22 18  25 22 25 22 22 20  24 21 24 22 24 19  24 21 24 22 21 18"""


def test_crossed_random_intercepts_match_lme4_penicillin():
    """lme4: lmer(diameter ~ 1 + (1 | plate) + (1 | sample), Penicillin) (REML; Bates, "lme4:
    Mixed-effects modeling with R", 2010, ch. 2): REML criterion 330.9; variances plate 0.7169,
    sample 3.7311, residual 0.3024; intercept 22.9722 (SE 0.8086). Metida.jl's test suite checks
    the same fit: 0.716908, 3.73092, 0.302415, SE 0.808573."""
    from analysis.models.lmm import fit_reml

    d = np.array(PENICILLIN.split(), float).reshape(24, 6)
    plate, sample = np.repeat(np.arange(24), 6), np.tile(np.arange(6), 24)
    r = fit_reml(d.ravel(), np.ones((144, 1)), ["Intercept"], {"plate": (plate, None), "sample": (sample, None)})
    var = r.variances
    assert r.beta[0] == pytest.approx(22.9722, abs=5e-5)
    assert r.se[0] == pytest.approx(0.808573, rel=2e-4)
    assert var["plate"] == pytest.approx(0.716908, rel=2e-4) and var["sample"] == pytest.approx(3.73092, rel=2e-4)
    assert r.sigma2 == pytest.approx(0.302415, rel=2e-4)
    assert r.reml_criterion == pytest.approx(330.9, abs=0.05) and r.converged


def test_holm_by_hand_and_nan():
    # sorted 0.01, 0.03, 0.04 -> 3 x 0.01 = 0.03, 2 x 0.03 = 0.06, max(0.06, 1 x 0.04) = 0.06
    assert holm([0.01, 0.04, 0.03, math.nan]) == pytest.approx([0.03, 0.06, 0.06, math.nan], nan_ok=True)


def test_effect_size_ci_and_tost_sides():
    rng = np.random.default_rng(4)
    x, y = rng.normal(0.3, 0.1, 20), rng.normal(0.25, 0.1, 20)
    t = paired_t(x, y)
    d = x - y
    assert t.dz == pytest.approx(d.mean() / d.std(ddof=1))
    assert t.dz_ci_low < t.dz < t.dz_ci_high
    # the d_z CI is the t CI's noncentrality interval: the mean-difference CI at the same
    # confidence scaled by sd contains it (they agree to first order)
    assert t.dz_ci_low == pytest.approx(t.ci_low / t.sd_diff, abs=0.1)
    r = tost_paired(x, y, margin=0.5)
    assert r.equivalent and r.noninferior and r.ci90_low > -0.5 and r.ci90_high < 0.5
    assert r.p == max(r.p_lower, r.p_upper)
    r = tost_paired(x, y, margin=0.01)
    assert not r.equivalent
    with pytest.raises(ValueError, match="margin must be positive"):
        tost_paired(x, y, margin=0)
    with pytest.raises(ValueError, match="two 1-D arrays of one length"):
        paired_t(x, y[:5])


def test_phase_change_contrast_pairs_participants_with_both_phases():
    first = _participants([0.5, 0.4, 0.6], [0.1, 0.1, 0.2])
    rep = _participants([0.7, 0.6], [0.1, 0.2], phase="repeated")
    t = compare(pd.concat([first, rep], ignore_index=True), margin=0.1).set_index("contrast")
    assert t.loc["first", "n"] == 3 and t.loc["repeated", "n"] == 2 and t.loc["repeated - first", "n"] == 2
    # P001: 0.6 - 0.4, P002: 0.4 - 0.3
    assert t.loc["repeated - first", "t_mean_diff"] == pytest.approx(np.mean([0.2, 0.1]))


def test_vectorised_rank_biserial_equals_the_direct_one():
    from analysis.stats import _rank_biserial, _rank_biserial_rows

    rng = np.random.default_rng(2)
    d = np.round(rng.normal(0.1, 1, size=(300, 9)), 1)  # ties and zeros
    d[::7, :3] = 0
    fast = _rank_biserial_rows(d)
    slow = np.array([_rank_biserial(row) for row in d])
    assert np.allclose(fast, slow, equal_nan=True) and np.isfinite(slow).sum() > 250


# lme4's sleepstudy data (Belenky et al. 2003): average reaction time (ms) of 18 subjects on days
# 0-9 of sleep deprivation, one row of ten days per subject; from R's lme4 package (via the
# Rdatasets CSV).
SLEEP_SUBJECTS = "308 309 310 330 331 332 333 334 335 337 349 350 351 352 369 370 371 372".split()
SLEEPSTUDY = """
249.56 258.7047 250.8006 321.4398 356.8519 414.6901 382.2038 290.1486 430.5853 466.3535
222.7339 205.2658 202.9778 204.707 207.7161 215.9618 213.6303 217.7272 224.2957 237.3142
199.0539 194.3322 234.32 232.8416 229.3074 220.4579 235.4208 255.7511 261.0125 247.5153
321.5426 300.4002 283.8565 285.133 285.7973 297.5855 280.2396 318.2613 305.3495 354.0487
287.6079 285 301.8206 320.1153 316.2773 293.3187 290.075 334.8177 293.7469 371.5811
234.8606 242.8118 272.9613 309.7688 317.4629 309.9976 454.1619 346.8311 330.3003 253.8644
283.8424 289.555 276.7693 299.8097 297.171 338.1665 332.0265 348.8399 333.36 362.0428
265.4731 276.2012 243.3647 254.6723 279.0244 284.1912 305.5248 331.5229 335.7469 377.299
241.6083 273.9472 254.4907 270.8021 251.4519 254.6362 245.4523 235.311 235.7541 237.2466
312.3666 313.8058 291.6112 346.1222 365.7324 391.8385 404.2601 416.6923 455.8643 458.9167
236.1032 230.3167 238.9256 254.922 250.7103 269.7744 281.5648 308.102 336.2806 351.6451
256.2968 243.4543 256.2046 255.5271 268.9165 329.7247 379.4445 362.9184 394.4872 389.0527
250.5265 300.0576 269.8939 280.5891 271.8274 304.6336 287.7466 266.5955 321.5418 347.5655
221.6771 298.1939 326.8785 346.8555 348.7402 352.8287 354.4266 360.4326 375.6406 388.5417
271.9235 268.4369 257.2424 277.6566 314.8222 317.2135 298.1353 348.1229 340.28 366.5131
225.264 234.5235 238.9008 240.473 267.5373 344.1937 281.1481 347.5855 365.163 372.2288
269.8804 272.4428 277.8989 281.7895 279.1705 284.512 259.2658 304.6306 350.7807 369.4692
269.4117 273.474 297.5968 310.6316 287.1726 329.6076 334.4818 343.2199 369.1417 364.1236"""


def _sleepstudy():
    rows = np.array(SLEEPSTUDY.split(), float).reshape(18, 10)
    return pd.DataFrame([(rows[i, d], d, s) for i, s in enumerate(SLEEP_SUBJECTS) for d in range(10)],
                        columns=["Reaction", "Days", "Subject"])


def test_random_slopes_match_lme4_sleepstudy():
    """lme4: lmer(Reaction ~ Days + (Days || Subject), sleepstudy), REML (Bates et al., "Fitting
    Linear Mixed-Effects Models Using lme4", J. Stat. Softw. 67(1), 2015; Bates, "lme4:
    Mixed-effects modeling with R", 2010, ch. 4): variances Subject 627.57, Days 35.86, residual
    653.58; fixed effects 251.405 (SE 6.885) and 10.467 (SE 1.559); REML criterion 1743.7. The
    random-slope form analysis.models.mixed uses: a slope as an uncorrelated variance component
    (analysis.models.lmm)."""
    from analysis.models.lmm import fit_reml

    d = _sleepstudy()
    subject = pd.factorize(d["Subject"])[0]
    r = fit_reml(d["Reaction"], np.column_stack([np.ones(180), d["Days"]]), ["Intercept", "Days"],
                 {"Subject": (subject, None), "Days": (subject, d["Days"].to_numpy(float))})
    var = r.variances
    assert var["Subject"] == pytest.approx(627.57, rel=2e-4) and var["Days"] == pytest.approx(35.86, rel=5e-4)
    assert r.sigma2 == pytest.approx(653.58, rel=2e-4)
    assert r.beta == pytest.approx([251.405, 10.467], abs=6e-4)
    assert r.se == pytest.approx([6.885, 1.559], abs=1e-3)
    assert r.reml_criterion == pytest.approx(1743.7, abs=0.05) and r.converged


def test_correlated_random_slopes_match_lme4_sleepstudy():
    """lme4: lmer(Reaction ~ Days + (Days | Subject), sleepstudy), REML (the same sources; also
    Dale Barr's lme4 course notes): variances 612.10 and 35.07, correlation 0.07 (0.0656),
    residual 654.94; SEs 6.825 and 1.546; REML criterion 1743.6."""
    from analysis.models.lmm import fit_reml

    d = _sleepstudy()
    subject = pd.factorize(d["Subject"])[0]
    r = fit_reml(d["Reaction"], np.column_stack([np.ones(180), d["Days"]]), ["Intercept", "Days"],
                 {"Subject": (subject, None), "Days": (subject, d["Days"].to_numpy(float))}, correlated=True)
    var = r.variances
    assert var["Subject"] == pytest.approx(612.10, rel=2e-4) and var["Days"] == pytest.approx(35.07, rel=5e-4)
    assert r.correlations[("Days", "Subject")] == pytest.approx(0.0656, abs=5e-4)
    assert r.sigma2 == pytest.approx(654.94, rel=2e-4)
    assert r.se == pytest.approx([6.825, 1.546], abs=6e-4)
    assert r.reml_criterion == pytest.approx(1743.6, abs=0.05) and r.converged and not r.singular


def test_a_variance_the_data_do_not_support_lands_on_zero():
    """Penicillin's plates with the sample means removed: nothing is left for a sample intercept,
    and the bounded fit puts its variance at exactly 0, as lme4's does (isSingular)."""
    from analysis.models.lmm import fit_reml

    d = np.array(PENICILLIN.split(), float).reshape(24, 6)
    d = d - d.mean(axis=0) + d.mean()
    plate, sample = np.repeat(np.arange(24), 6), np.tile(np.arange(6), 24)
    r = fit_reml(d.ravel(), np.ones((144, 1)), ["Intercept"], {"plate": (plate, None), "sample": (sample, None)})
    assert r.theta["sample"] == 0.0 and r.theta["plate"] > 0.5
