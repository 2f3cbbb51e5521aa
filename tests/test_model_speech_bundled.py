"""The bundled audio-to-face model: shipped, documented, better than the baselines, one command."""

import subprocess
import sys

import numpy as np
import pytest

from model.data.audio import Audio, load_audio
from model.speech.checkpoint import bundled_path, load_checkpoint
from model.speech.predict import predict_audio
from model.speech.streaming import stream_audio
from model.tracks.livelink import read_livelink_csv


@pytest.fixture(scope="module")
def bundled():
    return load_checkpoint()


def test_shipped_and_documented(bundled):
    pt = bundled_path()
    assert pt.stat().st_size <= 10_000_000
    meta = bundled.metadata
    assert meta["dtype"] == "float16" and meta["network"]["hidden"] == 600 and meta["network"]["layers"] == 2
    assert set(meta["training"]["train_takes"]) == {"1114_2_01", "1114_2_02", "1114_2_03", "1114_2_04"}
    assert set(meta["training"]["val_takes"]) == {"1114_2_05"}
    assert all(len(fp["sha256"]) == 64 for fp in meta["training"]["train_takes"].values())
    assert "seed" in meta["training"] and meta["versions"]["torch"] and meta["training"]["command"]
    assert len(bundled.shapes) == 27 and bundled.features.feature_set == "aweight"


@pytest.fixture(scope="module")
def evaluated(data_dir, tmp_path_factory):
    """``python -m model evaluate`` of the bundled model on the validation take, run once: (its
    result, its output folder); both tests below read what it wrote."""
    out = tmp_path_factory.mktemp("evaluate") / "eval"
    run = subprocess.run([sys.executable, "-m", "model", "evaluate", str(bundled_path()), "--takes", "1114_2_05",
                          "--out", str(out)], capture_output=True, text=True, timeout=600)
    return run, out


def test_beats_both_baselines_on_the_validation_take(evaluated):
    import pandas as pd

    run, out = evaluated
    assert run.returncode == 0, run.stderr
    s = pd.read_csv(out / "summary.csv").set_index("method")
    assert s.loc["model", "mse"] < s.loc["mean_pose", "mse"]
    assert s.loc["model", "mse"] < s.loc["ridge", "mse"]
    assert s.loc["model", "jaw_r"] > s.loc["ridge", "jaw_r"]
    assert set(pd.read_csv(out / "per_shape.csv")["method"]) == {"model", "mean_pose", "ridge"}


def test_streaming_equals_offline_for_the_bundled_model(bundled, data_dir):
    audio = load_audio(data_dir / "librispeech" / "198-209-0000.ogg", sr=16000)
    audio = Audio(audio.samples[: 16000 * 4], 16000)
    offline = predict_audio(bundled, audio).weights
    assert np.abs(stream_audio(bundled, audio) - offline).max() < 1e-4


def test_predict_command_on_unseen_english_speech(data_dir, tmp_path):
    ogg = data_dir / "librispeech" / "5703-47212-0000.ogg"
    out = subprocess.run([sys.executable, "-m", "model", "predict", str(ogg), "--out", str(tmp_path / "t.csv")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    track = read_livelink_csv(tmp_path / "t.csv", fps=30)
    duration = load_audio(ogg).duration
    assert track.frames == int(np.ceil(duration * 30 - 1e-9)) and "jawOpen" in track.names
    assert track.column("jawOpen").max() > 0.1  # the mouth moves on speech


def test_evaluate_command(evaluated):
    run, out = evaluated
    assert run.returncode == 0, run.stderr
    assert (out / "summary.csv").is_file() and (out / "1114_2_05.png").is_file()
    assert "ridge" in run.stdout and "mean_pose" in run.stdout
