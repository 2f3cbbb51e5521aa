"""The one command-line scaffold: a known error is one line naming the file; a bug shows its
traceback (always, and every error's under -v); every package has -v."""

import importlib
import subprocess
import sys

import pytest

from conventions.errors import InputError

PACKAGES = {"model": "_predict", "stimuli": "_check", "analysis": "_report", "study_app": "_run"}
ARGS = {"model": ["predict", "speech.wav", "--out", "x.csv"], "stimuli": ["check", "study.toml"],
        "analysis": ["report", "--key", "k", "--logs", "l", "--out", "o"], "study_app": ["bundle"]}


def test_a_bug_in_a_real_process_prints_its_traceback(tmp_path):
    """As a user sees it: a subprocess whose command hits a bug (here a monkey-patched one) prints
    the traceback on stderr and exits with 2."""
    code = ("import sys, analysis.__main__ as m\n"
            "def bug(args): raise ZeroDivisionError('division by zero deep inside')\n"
            "m._report = bug\n"
            "sys.exit(m.main(['report', '--key', 'k', '--logs', 'l', '--out', 'o']))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback (most recent call last)" in out.stderr
    assert "ZeroDivisionError: division by zero deep inside" in out.stderr


def run(*args):
    return subprocess.run([sys.executable, "-m", *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("package", PACKAGES)
def test_a_bug_prints_its_traceback(package, monkeypatch, caplog):
    main = importlib.import_module(f"{package}.__main__")

    def bug(args):
        raise ValueError("an unexpected value deep inside")

    monkeypatch.setattr(main, PACKAGES[package], bug)
    assert main.main(ARGS[package]) == 2
    err = caplog.text
    assert "Traceback (most recent call last)" in err and "an unexpected value deep inside" in err
    assert "unexpected error" in err


@pytest.mark.parametrize("package", PACKAGES)
@pytest.mark.parametrize("verbose", [False, True])
def test_a_known_error_is_one_line(package, verbose, monkeypatch, caplog):
    main = importlib.import_module(f"{package}.__main__")

    def known(args):
        raise InputError("/data/study.toml: render.fps = 0: must be in (0, 240]")

    monkeypatch.setattr(main, PACKAGES[package], known)
    assert main.main((["-v"] if verbose else []) + ARGS[package]) == 1
    err = caplog.text
    assert "ERROR" in err and "/data/study.toml: render.fps = 0: must be in (0, 240]" in err
    assert ("Traceback" in err) == verbose


def test_known_errors_of_real_commands_name_the_file(tmp_path):
    cases = [
        (("model", "predict", tmp_path / "missing.wav", "--out", tmp_path / "x.csv"), "missing.wav"),
        (("stimuli", "verify", tmp_path), "manifest.json: bundle manifest not found"),
        (("study_app", tmp_path), "manifest.json: bundle manifest not found"),
        (("analysis", "report", "--key", tmp_path / "key.json", "--logs", tmp_path, "--out", tmp_path / "r"),
         "key.json: stimulus key not found"),
    ]
    for args, text in cases:
        out = run(*args)
        assert out.returncode == 1, (args, out.stderr)
        assert text in out.stderr and "Traceback" not in out.stderr, (args, out.stderr)
        assert len([line for line in out.stderr.splitlines() if line.startswith("ERROR")]) == 1


@pytest.mark.parametrize("package", PACKAGES)
def test_every_command_line_has_verbose(package):
    out = run(package, "--help")
    assert out.returncode == 0 and "-v, --verbose" in out.stdout
