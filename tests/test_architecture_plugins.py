"""Each test type is one plugin per layer (issue 37): outside the plugins and their registries, no
line compares a value with a test type's name. Checked by reading the source, as a reviewer
greps for it: ``kind == "ab"``, ``"rating" in tests``, ``type in ("ab", "mushra")``, JS
``=== "ab"`` and ``case "ab":``."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAMES = "ab|rating|mushra|real_or_generated|detection"
QUOTED = rf"""["'](?:{NAMES})["']"""
COMPARISONS = [
    re.compile(rf"(?:==|!=|===|!==)\s*{QUOTED}"),  # x == "ab"
    re.compile(rf"{QUOTED}\s*(?:==|!=|===|!==|\bnot in\b|\bin\b)"),  # "ab" == x, "ab" in tests
    re.compile(rf"\bin\s*[\(\[\{{][^\)\]\}}]*{QUOTED}"),  # x in ("ab", "rating")
    re.compile(rf"\bcase\s+{QUOTED}\s*:"),  # JS switch
]
#: the plugins and their registries, where a type's name belongs
PLUGIN_PLACES = ("analysis/judged/paradigms/", "stimuli/paradigms/", "study_app/protocol/paradigms/",
                 "study_app/online/web/paradigms/")


def comparisons(package: str) -> list[str]:
    out = []
    for path in sorted((ROOT / package).rglob("*")):
        rel = path.relative_to(ROOT).as_posix()
        if path.suffix not in (".py", ".js") or "node_modules" in rel or rel.startswith(PLUGIN_PLACES):
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#")[0] if path.suffix == ".py" else line.split("//")[0]
            if any(p.search(code) for p in COMPARISONS):
                out.append(f"{rel}:{n}: {line.strip()}")
    return out


def test_the_check_finds_a_comparison_with_a_type_name():
    assert all(p.search(code) is None for p in COMPARISONS for code in ('df["detection"].mean()',
                                                                       'values=["detection", "ambiguity"]'))
    hits = [code for code in ('if kind == "ab":', 'if "rating" in tests:', 'type in ("ab", "mushra")',
                              'if (t.type === "mushra") {', 'case "ab":', 'elif res.type != "real_or_generated":')
            if any(p.search(code) for p in COMPARISONS)]
    assert len(hits) == 6


def test_analysis_never_branches_on_a_test_type():
    """The judged tests' analysis, figures and plan loop over analysis.judged.paradigms.PLUGINS."""
    assert comparisons("analysis") == []


def test_stimuli_and_the_app_never_branch_on_a_test_type():
    """The build loops over stimuli.paradigms.PLUGINS, the app and the page over
    study_app.protocol.paradigms.PLUGINS (and the page loads each type's screen module by its name)."""
    assert comparisons("stimuli") + comparisons("study_app") == []
