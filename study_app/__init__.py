"""The participant app (PyQt6): sessions, marking unnatural moments, crash-proof logs.

Built so far (the participant-app issue is in progress): :mod:`study_app.log`, the session log
format with its durable writer and the reader ``analysis`` uses, and :mod:`study_app.session`,
groups, the seeded clip order and the resume rule. The Qt screens, playback and timing are not
built yet; ``python -m study_app`` says so. The package reads only a bundle's ``manifest.json``
and videos (through :mod:`stimuli.bundle`) and imports without torch, pyrender or the rig.
"""
