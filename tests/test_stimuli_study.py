"""The study file's settings: every wrong type or out-of-range value is listed with its table and
key (one checker over the settings dataclasses, conventions/settings.py), before anything loads."""

from __future__ import annotations

import pytest

from stimuli.design.study import StudyError, load_study

STUDY = '''
study_id = "types"
seed = 1
versions = 2
[takes.a]
facegood = "1114_2_01"
fps = "thirty"
[render]
fps = "thirty"
width = 1281
background = [0.5, 0.5]
[idle]
blink_rate_per_min = "often"
[encode]
crf = "high"
preset = "hurry"
[session]
break_every = "never"
mark_key = "Spacebar"
phases = ["third"]
[schedule]
count = 2.5
[[clips]]
name = "m"
take = "a"
start = 1.0
end = nan
'''

EXPECTED = [
    "takes.a.fps = 'thirty': applies to vertex captures (audio + capture) only",
    "render.fps = 'thirty': must be a number (frames/s) in (0, 240]",
    "render.width = 1281: must be a whole number (pixels) in [16, 7680], even",
    "render.background = [0.5, 0.5]: must be a list of 3 numbers (linear RGB) in [0, 1]",
    "idle.blink_rate_per_min = 'often': must be a number (blinks/min) in [0, 60]",
    "encode.crf = 'high': must be a whole number in [0, 51]",
    "encode.preset = 'hurry': must be one of 'ultrafast'",
    "session.break_every = 'never': must be a whole number (clips) in [0, 1000]",
    "session.mark_key = 'Spacebar': must be one of 'Space'",
    "session.phases = ['third']: must be a list of 'first', 'repeated'",
    "schedule.count = 2.5: must be a whole number in [1, 1000]",
    "clips[0].end = nan: must be a finite number",
]


def test_every_wrong_type_is_listed_with_its_table_and_key(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    with pytest.raises(StudyError) as err:
        load_study(path, data_dir=tmp_path)
    text = str(err.value)
    assert text.startswith(f"{path}: ")
    for line in EXPECTED:
        assert line in text, line
    assert "could not convert" not in text and "Traceback" not in text


def test_texts_shown_to_participants_are_bounded(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text('study_id = "t"\nseed = 1\nversions = 1\ninstructions = "' + "x" * 20_001 + '"\nconsent = 3\n')
    with pytest.raises(StudyError) as err:
        load_study(path, data_dir=tmp_path)
    assert "instructions: 20,001 characters; at most 20,000" in str(err.value)
    assert "consent = 3: must be text" in str(err.value)
