"""Where the data directory comes from, in order of precedence."""

from pathlib import Path

import pytest

from model import datadir


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    monkeypatch.delenv(datadir.ENV_DATA, raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    monkeypatch.setenv(datadir.ENV_CACHE, str(tmp_path / "cache"))
    return tmp_path


def test_precedence(clean_env, monkeypatch, tmp_path):
    shared = datadir.CHECKOUT.parent / "shared" / "data"
    root, why = datadir.resolve_data_dir()
    if shared.is_dir():
        assert root == shared and "shared" in why
    else:
        assert root == tmp_path / "cache" / "data" and why == "user cache"
    cfg = datadir.config_path()
    cfg.parent.mkdir(parents=True)
    cfg.write_text('data_dir = "~/lab-data"\n')
    assert datadir.resolve_data_dir() == (Path("~/lab-data").expanduser(), str(cfg))
    monkeypatch.setenv(datadir.ENV_DATA, str(tmp_path / "env"))
    assert datadir.data_dir() == tmp_path / "env"
    assert datadir.data_dir(tmp_path / "explicit") == tmp_path / "explicit"


def test_bad_config(clean_env):
    cfg = datadir.config_path()
    cfg.parent.mkdir(parents=True)
    cfg.write_text("data_dir = \n")
    with pytest.raises(ValueError, match="cannot parse the config file"):
        datadir.resolve_data_dir()
    cfg.write_text("data_dir = 3\n")
    with pytest.raises(ValueError, match="data_dir must be a string"):
        datadir.resolve_data_dir()


def test_missing_data_says_how_to_get_it(tmp_path):
    from model import FacegoodCorpus

    with pytest.raises(FileNotFoundError, match="python -m model fetch-data"):
        FacegoodCorpus(tmp_path)
