"""Every package's command line: --help, clear errors, and the main job on real data."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

PACKAGES = ["model", "stimuli", "study_app", "analysis"]


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=300, **kw)


@pytest.mark.parametrize("package", PACKAGES)
def test_help(package):
    out = run(package, "--help")
    assert out.returncode == 0 and "usage: python -m" in out.stdout


@pytest.mark.parametrize("command", ["report", "simulate", "power"])
def test_analysis_subcommand_help(command):
    out = run("analysis", command, "--help")
    assert out.returncode == 0 and f"usage: python -m analysis {command}" in out.stdout


def test_analysis_report_of_missing_logs_fails_clearly(tmp_path):
    out = run("analysis", "report", "--key", str(tmp_path / "key.json"), "--logs", str(tmp_path / "logs"),
              "--out", str(tmp_path / "report"))
    assert out.returncode == 1 and "key.json: stimulus key not found" in out.stderr
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize("command", ["build", "check", "verify"])
def test_stimuli_subcommand_help(command):
    out = run("stimuli", command, "--help")
    assert out.returncode == 0 and f"usage: python -m stimuli {command}" in out.stdout


def test_stimuli_build_of_a_missing_study_fails_clearly(tmp_path):
    out = run("stimuli", "build", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"))
    assert out.returncode == 1 and "study.toml: 1 problem(s)" in out.stderr and "file not found" in out.stderr
    assert not (tmp_path / "out").exists()


def test_summary_main_job(data_dir, tmp_path):
    out = run("model", "summary", "--take", "1114_2_01", "--out", str(tmp_path / "out"))
    assert out.returncode == 0, out.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["rig"]["arkit_shapes_driven"] == 51 and summary["rig"]["arkit_shapes_missing"] == ["tongueOut"]
    assert summary["take"]["frames"] == 3295 and summary["take"]["jawOpen_rms_correlation"] > 0.6
    from PIL import Image

    img = np.asarray(Image.open(tmp_path / "out" / "weights.png").convert("L"), dtype=float)
    assert img.shape[0] > 500 and img.std() > 20  # a real plot, not a blank page


def test_errors_are_one_line_not_tracebacks(tmp_path):
    out = run("model", "summary", "--take", "1114_2_07", "--out", str(tmp_path), "--data-dir", str(tmp_path))
    assert out.returncode == 1 and "Traceback" not in out.stderr and "fetch-data" in out.stderr


def test_data_dir_command(data_dir):
    out = run("model", "data-dir", env={**os.environ, "FACESTUDY_DATA_DIR": str(data_dir)})
    assert out.returncode == 0 and out.stdout.startswith(str(data_dir))
    out = run("model", "verify-data", "--only", "facegood/", env={**os.environ, "FACESTUDY_DATA_DIR": str(data_dir)})
    assert out.returncode == 0 and "all files verified" in out.stderr
