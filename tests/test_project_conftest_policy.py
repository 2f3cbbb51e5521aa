"""Under CI a test that needs missing data must fail, not skip."""

import pytest
from _pytest.outcomes import Failed, Skipped
from conftest import need_data


def test_missing_data_fails_under_ci(monkeypatch, tmp_path):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(Failed, match="not found"):
        need_data(tmp_path / "absent", "the test data")
    monkeypatch.delenv("CI")
    with pytest.raises(Skipped):
        need_data(tmp_path / "absent", "the test data")
    assert need_data(tmp_path, "present") == tmp_path


def test_a_missing_module_fails_under_ci(monkeypatch):
    from conftest import need_module

    monkeypatch.setenv("CI", "true")
    with pytest.raises(Failed, match="no_such_module_here"):
        need_module("no_such_module_here")
    monkeypatch.delenv("CI")
    with pytest.raises(Skipped):
        need_module("no_such_module_here")
    assert need_module("json").dumps([1]) == "[1]"


def test_no_test_skips_quietly():
    """pytest.importorskip and skipif skip under CI too; the tests use conftest's need_* helpers,
    which fail there instead."""
    from pathlib import Path

    quiet = []
    for path in sorted(Path(__file__).parent.glob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if ("importorskip(" in line or "mark.skipif(" in line) and path.name != Path(__file__).name:
                quiet.append(f"{path.name}:{n}: {line.strip()}")
    assert quiet == []
