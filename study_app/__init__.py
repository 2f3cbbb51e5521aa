"""The participant's side: sessions, marking unnatural moments, judged trials, crash-proof logs.

Three wings, each a sub-package whose docstring says what it holds and imports:

- :mod:`study_app.protocol`: the session plan, the machine that enforces it, the log format, the
  judged tests' screen texts and keys (one plugin per type), the input plan; no Qt, no server.
  ``analysis`` imports this wing only;
- :mod:`study_app.desktop`: the Qt app, its screens, its driver and the simulated participant;
- :mod:`study_app.online`: the HTTP server, the online sessions and their rules, the participant
  store, the page (``web/``) and a simulated participant in headless Chromium.

Imports run one way: desktop -> protocol, online -> protocol (``tests/test_project_imports.py``).
The package reads only a bundle's ``manifest.json`` and videos (through :mod:`stimuli.bundle`) and
imports without torch, pyrender or the rig; the Qt modules load with :mod:`study_app.desktop.app`.
"""
