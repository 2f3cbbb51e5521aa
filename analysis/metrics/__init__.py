"""The field's objective metrics of vertex animation, beside what people notice: reading vertex
sequences, templates and regions (:mod:`.sequences`), LVE, MVE and FDD streamed over chunks of
frames (:mod:`.vertex`), the audio-visual lip-sync offset (:mod:`.lipsync`), blendshape systems'
weight tracks through a rig (:mod:`.rig`, the one module that loads ``model``, when a command
names a rig) and systems compared against captured motion into metrics.json (:mod:`.compare`,
``python -m analysis metrics``). Imports nothing of ``analysis`` (numpy only; trimesh for
.ply/.obj templates, soundfile for the audio, each where used)."""
