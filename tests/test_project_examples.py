"""The shipped study files are valid: the demo's and the paper template's schedules draw, their
inputs exist in the data directory (no rendering)."""

import pytest

from stimuli.build_plan import plan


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


def test_ab_study_example_checks_and_plans_its_three_tests(data_dir, tmp_path):
    """examples/ab-study.toml: the detection test, then A/B and ratings, on three systems and
    captured motion. It checks and is planned (a plan section per test; the A/B plan pairs all
    four with sides balanced). Its short version for the demo, examples/ab-demo.toml, checks too
    (both build: the demo builds the short one)."""
    import json
    import subprocess
    import sys
    from collections import Counter
    from pathlib import Path

    from conventions.paradigms import ab

    root = Path(__file__).resolve().parents[1]
    p = plan(root / "examples" / "ab-study.toml")
    assert [k for k, _ in p.study.tests] == ["detection", "ab", "rating"]
    assert [c.name for c in p.conditions] == ["lstm", "ridge", "control"]
    study = str(root / "examples" / "ab-study.toml")
    out = subprocess.run([sys.executable, "-m", "analysis", "plan", study, "--out", str(tmp_path / "plan.json"),
                          "--pb-sims", "0", "--participants", "24"], capture_output=True, text=True, cwd=root)
    assert out.returncode == 0, out.stderr
    sections = json.loads((tmp_path / "plan.json").read_text())["perceptual_tests"]
    assert [s["type"] for s in sections] == ["detection", "ab", "rating"]
    compared = ["captured", *(c.name for c in p.conditions)]
    items = sorted({s.item for s in p.stimuli if not s.practice})
    left = Counter(t.a for k in range(24) for t in ab.trials(compared, items, k, p.study.seed))
    assert set(left.values()) == {24 * len(items) * 3 // 2}
    short = plan(root / "examples" / "ab-demo.toml")
    assert [k for k, _ in short.study.tests] == ["ab", "rating", "real_or_generated"]
    assert [c.name for c in short.conditions] == ["lstm", "control"]
