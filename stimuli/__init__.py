"""Stimulus generation: switch schedules, composed face tracks, rendered clips and blinded bundles.

Modules, in the order data flows through them:

- :mod:`stimuli.study` - the study definition (TOML) the experimenter writes;
- :mod:`stimuli.sources` - a clip's voice, mix, captured track and head motion;
- :mod:`stimuli.schedule` - seeded, counterbalanced switch schedules and the Latin square;
- :mod:`stimuli.compose` - captured/predicted composition with crossfades and catch artifacts;
- :mod:`stimuli.idle` - blinks and head motion shared by every version;
- :mod:`stimuli.render` - offscreen pyrender rendering of the rig;
- :mod:`stimuli.encode` - MP4 (H.264 + AAC) writing and probing with PyAV;
- :mod:`stimuli.build` - validation, caching and the build itself;
- :mod:`stimuli.bundle` - the manifest and key formats and their readers (standard library only);
- :mod:`stimuli.preview` - experimenter previews beside the key.

Importing this package loads nothing heavy; ``study_app`` and ``analysis`` use only
:mod:`stimuli.bundle`.
"""
