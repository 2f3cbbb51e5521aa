"""The session protocol, without Qt or a web server: the session plan (:mod:`.session`: which
screens a session shows, in which order, where it resumes), the machine that enforces it
(:mod:`.machine`), the session log's format (:mod:`.log`), what a judged test's screens say and
which keys answer them (:mod:`.screens`, from each type's plugin in :mod:`.paradigms`), and the
simulated participant's input plan (:mod:`.input_plan`). The desktop app, the online server and
the analysis (which replays every log through the plan) all follow it; this wing imports from
``conventions`` and ``stimuli.bundle`` only, and ``analysis`` imports nothing else of
``study_app``."""
