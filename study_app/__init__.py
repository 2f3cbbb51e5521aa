"""The participant app (PyQt6): sessions, marking unnatural moments, crash-proof logs.

Not implemented yet (the participant-app issue). It reads only a bundle's ``manifest.json`` and
videos, and must import without torch, pyrender or the rig.
"""
