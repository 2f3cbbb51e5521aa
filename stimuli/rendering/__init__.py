"""From composed tracks to video files: the offscreen renderer (:mod:`.render`, on pyrender
through :mod:`.pyrender_adapter`, with ``shaders/``), the looks (:mod:`.looks`), the
per-frame kernels (:mod:`.kernels`), the framing (:mod:`.framing`), H.264 + AAC encoding
(:mod:`.encode`) and paired videos (:mod:`.pairs`). Imports no other wing of ``stimuli``."""
