"""The preregistered plan: ``python -m analysis plan STUDY.toml --out plan.json`` before any data,
then ``report --plan plan.json``, which states the plan's SHA-256 and lists every deviation."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import pytest

from stimuli.synthetic import write_key

STUDY = """study_id = "plan-test"
seed = 73914
versions = 2
rig = "data:ict-facekit/FaceXModel"
[takes.a]
facegood = "1114_2_01"
[conditions.model]
source = "model"
[[clips]]
name = "monologue"
take = "a"
start = 5.0
end = 25.0
[session]
phases = ["first", "repeated"]
"""


def run(*args):
    return subprocess.run([sys.executable, "-m", "analysis", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("plan")
    (root / "study.toml").write_text(STUDY)
    key = write_key(root / "key" / "key.json", n_items=6)
    out = run("plan", "--pb-sims", 0, root / "study.toml", "--out", root / "plan.json", "--participants", 10, "--rule",
              "power 0.8 (python -m analysis power)")
    assert out.returncode == 0, out.stderr
    out = run("simulate", "--key", root / "key", "--participants", 10, "--out", root / "logs", "--seed", 2, "-q")
    assert out.returncode == 0, out.stderr
    return root, key


def test_the_plan_holds_what_a_preregistration_needs_and_no_secret(study):
    root, key = study
    text = (root / "plan.json").read_text()
    plan = json.loads(text)
    assert plan["format"] == "facestudy.analysis-plan" and plan["participants"]["planned"] == 10
    assert plan["study"] == {"file": "study.toml", "study_id": "plan-test", "versions": 2, "conditions": ["model"],
                             "clips": 1, "practice": False, "phases": ["first", "repeated"], "break_every": 4}
    assert plan["margin"] == 0.05 and plan["alpha"] == 0.05 and plan["lags"]["sensitivity_s"][0] == 0.3
    assert {f["family"] for f in plan["tests"]} == {"pooled contrasts", "conditions"}
    assert "binomial" in plan["models"]["glmm"] and "type" in plan["model_comparison"]
    assert any("catch" in x for x in plan["exclusions"])
    # nothing from which the schedules derive, and no interval of the key
    assert "73914" not in text and "seed = " not in text and "takes" not in text
    first = next(iter(key.entries.values())).predicted[0]
    assert f"{first.start_s}" not in text


def test_a_plan_is_never_overwritten(study):
    root, _ = study
    before = (root / "plan.json").read_bytes()
    out = run("plan", "--pb-sims", 0, root / "study.toml", "--out", root / "plan.json", "--participants", 20)
    assert out.returncode == 1 and "written once" in out.stderr and str(root / "plan.json") in out.stderr
    assert (root / "plan.json").read_bytes() == before


def test_the_report_states_the_plan_and_each_deviation(study, tmp_path):
    root, _ = study
    sha = hashlib.sha256((root / "plan.json").read_bytes()).hexdigest()
    out = run("report", "--key", root / "key", "--logs", root / "logs", "--out", tmp_path / "same", "--plan",
              root / "plan.json", "--pb-sims", 0)
    assert out.returncode == 0, out.stderr
    stats = json.loads((tmp_path / "same" / "stats.json").read_text())
    assert stats["plan"]["sha256"] == sha and stats["plan"]["deviations"] == []
    assert "No deviation from it." in (tmp_path / "same" / "report.html").read_text()
    # the analyst changes one setting: the report lists it, planned against used
    out = run("report", "--key", root / "key", "--logs", root / "logs", "--out", tmp_path / "changed", "--plan",
              root / "plan.json", "--pb-sims", 0, "--margin", 0.1, "--bootstrap", 100)
    assert out.returncode == 0, out.stderr
    devs = json.loads((tmp_path / "changed" / "stats.json").read_text())["plan"]["deviations"]
    assert [(d["what"], d["planned"], d["actual"]) for d in devs] == [("setting margin", 0.05, 0.1),
                                                                        ("setting n_boot", 2000, 100)]
    html = (tmp_path / "changed" / "report.html").read_text()
    assert sha in html and "2 deviation(s) from it" in html and "setting margin: planned 0.05, here 0.1" in html


def test_the_planned_n_is_compared(study, tmp_path):
    root, _ = study
    out = run("report", "--pb-sims", 0, "--key", root / "key", "--logs", root / "logs" / "S001", root / "logs" / "S002",
              root / "logs" / "S003", "--out", tmp_path / "few", "--plan", root / "plan.json")
    assert out.returncode == 0, out.stderr
    devs = json.loads((tmp_path / "few" / "stats.json").read_text())["plan"]["deviations"]
    assert {"what": "participants analysed", "planned": 10, "actual": 3, "note": ""} in devs


@pytest.mark.parametrize("doc,needle", [("not json", "not a JSON analysis plan"),
                                        ('{"format": "facestudy.report"}', "not an analysis plan"),
                                        ('{"format": "facestudy.analysis-plan", "schema_version": 1, "settings": '
                                         '{"margn": 0.1}, "study": {"conditions": []}, "participants": '
                                         '{"planned": 10}, "tests": []}', "settings.margn: unknown setting")])
def test_a_file_that_is_not_a_plan_is_refused_before_any_work(study, tmp_path, doc, needle):
    root, _ = study
    (tmp_path / "bad.json").write_text(doc)
    out = run("report", "--key", root / "key", "--logs", root / "logs", "--out", tmp_path / "rep", "--plan",
              tmp_path / "bad.json", "--pb-sims", 0)
    assert out.returncode == 1 and needle in out.stderr and str(tmp_path / "bad.json") in out.stderr
    assert not (tmp_path / "rep").exists()


def test_each_perceptual_test_has_its_section_in_the_plan_in_the_study_order(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY + '[[tests]]\ntype = "detection"\n[[tests]]\ntype = "ab"\nquestion = "Which lips match?"\n'
                            '[[tests]]\ntype = "mushra"\nanchor = ""\n')
    out = run("plan", "--pb-sims", 0, path, "--out", tmp_path / "plan.json", "--participants", 12)
    assert out.returncode == 0, out.stderr
    sections = json.loads((tmp_path / "plan.json").read_text())["perceptual_tests"]
    assert [s["type"] for s in sections] == ["detection", "ab", "mushra"]
    assert sections[1]["parameters"]["question"] == "Which lips match?"
    assert "Bradley-Terry" in sections[1]["analysis"] and "BS.1534-3" in sections[2]["analysis"]
    path.write_text(STUDY + '[[tests]]\ntype = "ab"\nlayout = "diagonal"\n')
    out = run("plan", "--pb-sims", 0, path, "--out", tmp_path / "plan2.json", "--participants", 12)
    assert out.returncode == 1 and "tests[1].layout = 'diagonal'" in out.stderr
    assert not (tmp_path / "plan2.json").exists()
