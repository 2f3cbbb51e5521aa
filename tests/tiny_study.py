"""A tiny real study (FACEGOOD takes, a LibriSpeech voice as the other party, the bundled model,
the ICT rig at 160 x 120): two clips of 7 and 8.5 s, one a dialogue, two versions, a practice clip.
Shared by the build tests and the end-to-end test."""

from __future__ import annotations

from pathlib import Path

STUDY = """
study_id = "test-study"
seed = 11
versions = 2
rig = "data:ict-facekit/FaceXModel"
model = "bundled"
consent = "Consent text."
instructions = "Instructions text."

[takes.a]
facegood = "1114_2_01"
[takes.b]
facegood = "1114_2_03"

[schedule]
count = 1
min_duration = 1.5
max_duration = 2.0
min_gap = 1.0
margin_start = 1.0
margin_end = 0.5
catch = 1
catch_duration = 0.6

[render]
width = 160
height = 120
supersample = 1.0
workers = 2
frame_top = 2.0
frame_bottom = -12.0

[encode]
crf = 12

[practice]
name = "practice"
take = "a"
start = 40.0
end = 44.0
schedule = { catch = 0 }

[[clips]]
name = "mono"
take = "a"
start = 15.0
end = 22.0

[[clips]]
name = "dia"
take = "b"
other_audio = "data:librispeech/198-209-0000.ogg"
turns = [{speaker = "avatar", start = 5.0, end = 8.0}, {speaker = "other", start = 0.0, end = 2.5},
         {speaker = "avatar", start = 17.0, end = 20.0}]
"""


def write_study(folder: Path, text: str = STUDY) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "study.toml"
    path.write_text(text)
    return path


#: The judged tests alone (no detection test in the session): A/B side by side, ratings on the
#: slider, real-or-generated with a confidence (every clip may be played twice), and MUSHRA (no
#: anchor: the study has one condition).
JUDGED_TESTS = """
[[tests]]
type = "ab"
question = "Which face moves more naturally?"
[[tests]]
type = "rating"
scale = "slider"
[[tests]]
type = "real_or_generated"
confidence = true
max_plays = 2
[[tests]]
type = "mushra"
anchor = ""
"""


def judged_study_text(tests: str = JUDGED_TESTS) -> str:
    """The tiny study with its clips cut to 2 s, one version each and no practice (a session of
    judged trials stays short), and ``tests``."""
    short = ("schedule = { catch = 0, min_duration = 0.6, max_duration = 0.8, min_gap = 0.5, margin_start = 0.3, "
             "margin_end = 0.2 }")
    text = STUDY.replace('start = 15.0\nend = 22.0', f'start = 15.0\nend = 17.0\n{short}')
    text = text.replace('versions = 2', 'versions = 1')
    text = text.replace('turns = [{speaker = "avatar", start = 5.0, end = 8.0}, {speaker = "other", start = 0.0, '
                        'end = 2.5},\n         {speaker = "avatar", start = 17.0, end = 20.0}]',
                        'start = 5.0\nend = 7.0\n' + short)
    text = text.replace('other_audio = "data:librispeech/198-209-0000.ogg"\n', '')
    practice = '[practice]\nname = "practice"\ntake = "a"\nstart = 40.0\nend = 44.0\nschedule = { catch = 0 }\n'
    text = text.replace(practice, '')  # judged tests alone show no practice
    return text + tests
