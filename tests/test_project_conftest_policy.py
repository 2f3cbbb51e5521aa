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
