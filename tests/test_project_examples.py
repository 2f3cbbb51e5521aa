"""The shipped study files are valid: the demo's and the paper template's schedules draw, their
inputs exist in the data directory (no rendering)."""

import pytest

from stimuli.plan import plan


@pytest.mark.parametrize("name,clips,frames", [("demo-study", 3, 4140), ("paper-study", 5, 6696)])
def test_example_study_validates(name, clips, frames, data_dir):
    from pathlib import Path

    p = plan(Path(__file__).resolve().parents[1] / "examples" / f"{name}.toml")
    assert len(p.study.clips) == clips and p.study.versions == 2
    assert any(c.is_dialogue for c in p.study.clips) and p.study.practice is not None
    assert sum(s.material.frames for s in p.stimuli) == pytest.approx(frames, abs=10)
