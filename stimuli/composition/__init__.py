"""What each stimulus shows: the takes and the clips cut from them (:mod:`.sources`), the
conditions (the systems compared: the model, baselines, tracks, commands; :mod:`.conditions`),
the composed weight tracks with switched intervals and crossfades (:mod:`.compose`), the idle
layer (:mod:`.idle`) and the judged tests' whole-clip renderings and pairs (:mod:`.renderings`).
Builds on the design wing; hands composed tracks to the rendering wing's pair composer only."""
