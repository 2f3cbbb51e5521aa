"""The analysis plan of a study of judged tests (issue 37): each type's plugin states its section
(the systems compared, the analysis, the models it fits) and ``report --plan`` lists every
deviation from it, test by test, as it does for the detection test's settings. The study is
planned, then changed before the build (the experimenter moved the ratings to the slider and
planned three participants), and one simulated participant answers it in the real app."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import need_module


def test_report_plan_lists_each_judged_tests_deviations(judged_build, tmp_path):
    need_module("PyQt6.QtMultimedia")
    from tiny_study import judged_study_text, write_study

    from stimuli.bundle.manifest import read_manifest
    from study_app.desktop.simulated import run_session

    planned = judged_study_text().replace('scale = "slider"', 'scale = "acr5"')
    planned += '[[tests]]\ntype = "ccr"\n'  # planned, then left out of the build
    study = write_study(tmp_path / "planned", planned)
    plan = tmp_path / "plan.json"
    r = subprocess.run([sys.executable, "-m", "analysis", "plan", str(study), "--out", str(plan), "--participants",
                        "3"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    sections = json.loads(plan.read_text())["perceptual_tests"]
    assert [s["type"] for s in sections] == ["ab", "rating", "real_or_generated", "mushra", "ccr"]
    assert all(s["systems"] == ["captured", "model"] for s in sections)
    assert sections[0]["models"] == ["logistic mixed model of the choice"]  # no Bradley-Terry with two systems
    assert sections[1]["models"] == ["linear mixed model of the scores", "cumulative link mixed model of the ratings"]
    assert sections[3]["models"] == [] and "BS.1534-3" in sections[3]["analysis"]

    run_session(read_manifest(judged_build / "bundle"), tmp_path / "logs", "P001", seed=2, rate=8.0)
    out = tmp_path / "report"
    r = subprocess.run([sys.executable, "-m", "analysis", "report", "--key", str(judged_build / "key"), "--logs",
                        str(tmp_path / "logs"), "--out", str(out), "--plan", str(plan), "--include-silent",
                        "--pb-sims", "0"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    devs = {d["what"]: d for d in json.loads((out / "stats.json").read_text())["plan"]["deviations"]}
    assert devs["test 2 (rating) parameter scale"] == {"what": "test 2 (rating) parameter scale",
                                                       "planned": "acr5", "actual": "slider", "note": ""}
    for k, kind in enumerate(("ab", "rating", "real_or_generated", "mushra"), 1):
        assert devs[f"test {k} ({kind}) participants analysed"]["actual"] == 1
    glmm = devs["test 1 (ab) logistic mixed model of the choice"]
    assert (glmm["planned"], glmm["actual"]) == ("fitted", "not fitted") and "two participants" in glmm["note"]
    assert devs["test 5 (ccr)"]["actual"] == "not in the key"
    assert "test 3 (real_or_generated) parameter confidence" not in devs  # unchanged: no deviation
    html = (out / "report.html").read_text()
    assert "test 2 (rating) parameter scale: planned acr5, here slider" in html
