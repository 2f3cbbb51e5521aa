"""Sizes a newcomer can read (issue 37): no module of the packages over 600 lines, no function
over 80. Counted from the source, as a reviewer would: a module's lines, a function's from its
``def`` to its last line (its docstring and nested functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("conventions", "model", "stimuli", "study_app", "analysis")
MAX_MODULE, MAX_FUNCTION = 600, 80


def _sources():
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def test_the_count_sees_a_long_function():
    body = "\n".join(f"    x{k} = {k}" for k in range(MAX_FUNCTION))
    tree = ast.parse(f"def f():\n{body}\n")
    (fn,) = tree.body
    assert fn.end_lineno - fn.lineno + 1 == MAX_FUNCTION + 1


def test_no_module_over_600_lines():
    long = [f"{p.relative_to(ROOT)}: {n}" for p in _sources()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE]
    assert long == []


def test_no_function_over_80_lines():
    long = []
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION:
                    long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name}: {n} lines")
    assert long == []


def test_no_page_script_over_600_lines():
    """The page's core (study.js), its shared screens and each type's screen module."""
    scripts = sorted((ROOT / "study_app" / "online" / "web").rglob("*.js"))
    assert {"study.js", "trial.js", "mushra.js"} <= {p.name for p in scripts}
    long = [f"{p.relative_to(ROOT)}: {n}" for p in scripts
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE]
    assert long == []
