"""The participant app (PyQt6): sessions, marking unnatural moments, crash-proof logs.

- :mod:`study_app.log`: the session log format, its durable writer and the reader ``analysis`` uses;
- :mod:`study_app.session`: groups, the seeded clip order and the resume rule (no Qt);
- :mod:`study_app.app`: the window and its screens (PyQt6, Qt Multimedia);
- :mod:`study_app.timing`: the mark-timing harness (index clips, measurement);
- :mod:`study_app.simulate`: a simulated participant driving the real window (input plans, their
  format, faster playback) for the demo, tests and screenshots.

The package reads only a bundle's ``manifest.json`` and videos (through :mod:`stimuli.bundle`)
and imports without torch, pyrender or the rig. Importing it loads nothing heavy; the Qt modules
load with :mod:`study_app.app`.
"""
