"""The avatar's speaking time and the schedules' balance over speaking and listening (issue 36):
a voice activity detector on known signals and on the real takes, shares checked by hand, the demo
study's schedules (no condition mostly in listening time), and a study whose balance cannot be met
refused with the clip named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stimuli.design.schedule import ScheduleParams, VersionSchedule
from stimuli.design.speech import balance, problems, speaking_intervals

ROOT = Path(__file__).resolve().parents[1]


class _Voice:
    def __init__(self, samples, sr):
        self.samples, self.sr = samples, sr


def test_speech_bursts_and_pauses_of_a_known_signal():
    """Tone bursts at 0.5-2.0 s and 4.0-5.0 s in silence (and a 0.4 s gap inside the first, which is
    no pause): the speaking time is those two stretches, to 30 ms."""
    sr = 16000
    t = np.arange(int(6.0 * sr)) / sr
    on = ((t >= 0.5) & (t < 2.0) & ~((t >= 1.1) & (t < 1.5))) | ((t >= 4.0) & (t < 5.0))
    y = (0.3 * np.sin(2 * np.pi * 220 * t) * on).astype(np.float32)
    got = speaking_intervals(_Voice(y, sr))
    assert len(got) == 2
    for (a, b), (ea, eb) in zip(got, [(0.5, 2.0), (4.0, 5.0)], strict=True):
        assert abs(a - ea) < 0.03 and abs(b - eb) < 0.03
    # inside the avatar's turns only: a turn that ends at 1.8 s cuts the first stretch there
    got = speaking_intervals(_Voice(y, sr), [("avatar", 0.0, 1.8), ("other", 1.8, 6.0)])
    assert len(got) == 1 and abs(got[0][1] - 1.8) < 1e-9
    assert speaking_intervals(_Voice(np.zeros(sr, np.float32), sr)) == []


def test_shares_of_listening_time_by_hand():
    """Speaking 0-10 s and 14-20 s of a 20 s clip (margins 2 and 1 s: eligible 2-19 s, listening
    10-14 s: 4 of 17 s). Condition a: 8-12 s (2 of its 4 s listening); b: 15-17 s (none)."""
    params = ScheduleParams(count=2, margin_start=2.0, margin_end=1.0, speech_balance=0.3)
    v = VersionSchedule(0, ((8.0, 12.0), (15.0, 17.0)), (), (0, 1))
    b = balance(v, ("a", "b"), [(0.0, 10.0), (14.0, 20.0)], 20.0, params)
    assert b.clip_listening == pytest.approx(4 / 17)
    assert b.listening == pytest.approx({"a": 0.5, "b": 0.0})
    assert b.predicted_s == pytest.approx({"a": 4.0, "b": 2.0})
    assert problems(b, params) == []  # |0.5 - 0.235| and |0 - 0.235| within 0.3, neither above one half
    strict = ScheduleParams(count=2, margin_start=2.0, margin_end=1.0, speech_balance=0.2)
    assert problems(b, strict) == [
        "version 0: 50% of a's predicted time is listening time against the clip's 24% (tolerance 20%)",
        "version 0: 0% of b's predicted time is listening time against the clip's 24% (tolerance 20%)"]
    v2 = VersionSchedule(1, ((10.0, 13.0), (15.0, 17.0)), (), (0, 1))
    b2 = balance(v2, ("a", "b"), [(0.0, 10.0), (14.0, 20.0)], 20.0, ScheduleParams(count=2, speech_balance=None))
    assert b2.listening["a"] == 1.0
    assert problems(b2, ScheduleParams(count=2, speech_balance=None)) == [
        "version 1: a's predicted time lies mostly in listening time (100%)"]
    assert problems(b2, ScheduleParams(count=2, speech_balance=None, listening_majority=True)) == []


@pytest.fixture(scope="module")
def demo_plan(data_dir):
    from stimuli.build_plan import plan

    return plan(ROOT / "examples" / "demo-study.toml")


def test_the_real_takes_speak_where_their_voice_is(demo_plan):
    """A monologue is speaking nearly throughout (its syllables' short silences are no pauses); the
    dialogue's other party's turn is listening time, and the avatar's turns are speaking."""
    by_clip = {p.clip.name: p for p in demo_plan.stimuli if not p.practice and p.version == 0}
    mono, dia = by_clip["monologue"], by_clip["dialogue"]
    spoken = sum(b - a for a, b in mono.speaking)
    assert spoken > 0.8 * mono.material.duration
    other = [(a, b) for sp, a, b in dia.material.segments if sp == "other"]
    assert other and all(min(b, d) <= max(a, c) for a, b in dia.speaking for c, d in other)
    avatar = sum(b - a for sp, a, b in dia.material.segments if sp == "avatar")
    assert sum(b - a for a, b in dia.speaking) > 0.8 * avatar


def test_no_demo_condition_lies_mostly_in_listening_time(demo_plan):
    for p in demo_plan.stimuli:
        if p.practice:
            continue
        assert problems(p.balance, p.clip.schedule) == []
        assert all(share <= 0.5 for share in p.balance.listening.values()), (p.clip.name, p.balance)


def test_a_balance_the_clip_cannot_meet_is_refused_naming_the_clip(data_dir, tmp_path):
    """The demo's dialogue with no tolerance at all: no draw meets it, and the problem names the clip."""
    from stimuli.build_plan import plan
    from stimuli.design.study import StudyError

    text = (ROOT / "examples" / "demo-study.toml").read_text()
    text = text.replace('[[clips]]\nname = "dialogue"',
                        '[[clips]]\nname = "dialogue"\nschedule = { speech_balance = 0.0 }')
    study = tmp_path / "study.toml"
    study.write_text(text)
    with pytest.raises(StudyError) as err:
        plan(study)
    msg = str(err.value)
    assert "clips[2] (dialogue" in msg and "speech balance" in msg and "monologue" not in msg
