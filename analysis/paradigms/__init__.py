"""Scoring of the perceptual tests other than the paper's detection test, one module per test type
(:mod:`conventions.paradigms` declares each type's parameters and records), each over a tidy
table of responses, one row per trial:

- :mod:`.ab`: paired comparisons: preference per pair (exact binomial CIs, Holm), the side
  (position) bias, the Bradley-Terry model, and a logistic mixed model of the choice with
  participant and item random intercepts (:mod:`analysis.glmm`);
- :mod:`.rating`: mean opinion scores with 95% CIs, paired contrasts with Holm, and a linear mixed
  model of the scores;
- :mod:`.mushra`: medians and means with CIs, after the post-screening rule;
- :mod:`.real_or_generated`: d' and c per condition (:mod:`analysis.sdt`).

:mod:`.simulate` draws responses of simulated participants with known preferences and ratings,
from which each analysis recovers them (``tests/test_analysis_paradigms.py``).

Reading the responses from the session logs and placing them in the report: :mod:`analysis.judged`.
"""

#: each test type's analysis as a plan states it (analysis.plan)
PLANS = {
    "detection": "detection rate and ambiguity (eqs. 7-8) per viewing and condition: the planned tests, models "
                 "and families above",
    "ab": "per pair of conditions the share preferring each (exact Clopper-Pearson 95% CI, exact binomial test of "
          "0.5, Holm over the pairs; 'no preference' counted and left out); the side (position) bias; a "
          "Bradley-Terry model of all pairs, and a logistic mixed model of the choice with the side as intercept and "
          "participant and item random intercepts (Laplace)",
    "rating": "mean opinion score per condition over participants' means (t 95% CI); every pair of conditions by "
              "paired t and Wilcoxon tests, Holm over the pairs; score ~ condition + (1 | participant) + (1 | item), "
              "REML (scores treated as interval data)",
    "mushra": "post-screening (ITU-R BS.1534-3: hidden reference below reference_min on more than max_failed_share "
              "of the items); per condition the median of participants' medians (order-statistic 95% CI) and the "
              "mean (t 95% CI)",
    "real_or_generated": "per generated condition d' and c against captured motion (log-linear correction), pooled "
                         "and per participant (mean d' with its t 95% CI), and the share taken for captured",
}
