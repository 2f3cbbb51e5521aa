"""The statistical models of the scores: linear and logistic mixed models (:mod:`.lmm`,
:mod:`.glmm`, their optimizer :mod:`.optimum`, the report's model choices :mod:`.mixed`), the
cumulative link mixed model (:mod:`.clmm`), likelihood-ratio tests (:mod:`.lrt`), the cluster
and parametric bootstraps (:mod:`.bootstrap`, :mod:`.pboot`, run in parallel by
:mod:`.parallel`), detection by speech state (:mod:`.speech_state`) and the observer estimates
(:mod:`.estimates`). Builds on the scoring wing."""
