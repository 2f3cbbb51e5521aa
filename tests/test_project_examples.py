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


def test_compare_systems_template_checks_after_its_documented_steps(data_dir, tmp_path):
    """Copied with its tracks written as its comment says (``python -m model predict``), the
    template passes ``stimuli check``: three conditions, balanced schedules."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    shutil.copy(root / "examples" / "compare-systems.toml", tmp_path / "study.toml")
    (tmp_path / "tracks").mkdir()
    for take, name in (("1114_2_01", "t01"), ("1114_2_02", "t02")):
        subprocess.run([sys.executable, "-m", "model", "predict", str(data_dir / "facegood" / "wav" / f"{take}.wav"),
                        "--out", str(tmp_path / "tracks" / f"{name}.csv")], check=True, cwd=root)
    done = subprocess.run([sys.executable, "-m", "stimuli", "check", str(tmp_path / "study.toml")],
                          capture_output=True, text=True, cwd=root)
    assert done.returncode == 0, done.stderr
    p = plan(tmp_path / "study.toml")
    assert [c.name for c in p.conditions] == ["lstm", "ridge", "theirs"]
    for s in p.stimuli:
        assert sorted(s.schedule.conditions) == [0, 1, 2]
