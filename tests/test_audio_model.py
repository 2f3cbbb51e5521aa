"""The audio-to-face model: features, normalisation, training, checkpoints, streaming, prediction."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from model.audio import Audio
from model.augment import add_white_noise, denoise, pattern_copies
from model.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from model.features import FEATURE_SETS, FeatureConfig, Normalizer, compute_features, frame_count
from model.network import AudioToFace
from model.predict import predict_audio
from model.streaming import StreamingPredictor, stream_audio


def burst_audio(sr: int, seconds: float, at: float) -> Audio:
    """Silence with one 10 ms tone burst centred at ``at`` seconds."""
    t = np.arange(int(seconds * sr)) / sr
    y = np.where(np.abs(t - at) < 0.005, np.sin(2 * np.pi * 1000 * t), 0.0).astype(np.float32)
    return Audio(y, sr)


@pytest.mark.parametrize("fps", [24.0, 29.97, 30.0, 60.0])
@pytest.mark.parametrize("sr", [8000, 16000, 44100])
def test_feature_frames_line_up_with_video_frames(fps, sr):
    at = 1.2345
    cfg = FeatureConfig("spectrogram" if False else "aweight", fps=fps, lookahead_s=0.0)
    feats = compute_features(burst_audio(sr, 2.0, at), cfg)
    assert feats.shape == (frame_count(2.0, fps), cfg.dim)
    loudest = int(np.argmax(feats.max(axis=1)))
    assert loudest == int(round(at * fps))  # the frame whose time is nearest the burst
    ahead = compute_features(burst_audio(sr, 2.0, at), FeatureConfig("aweight", fps=fps, lookahead_s=0.1))
    assert int(np.argmax(ahead.max(axis=1))) == int(round((at - 0.1) * fps))  # look-ahead: seen 0.1 s early


def test_feature_sets_and_dimensions():
    audio = burst_audio(16000, 1.0, 0.5)
    for name in FEATURE_SETS:
        cfg = FeatureConfig(name)
        f = compute_features(audio, cfg)
        assert f.shape == (30, cfg.dim) and np.isfinite(f).all()
    assert FeatureConfig("pham").block_sizes() == {"spectrogram": 201, "cepstrum": 20, "mfcc": 13, "chroma": 12}
    with pytest.raises(ValueError, match="unknown feature set 'mel'"):
        FeatureConfig("mel")


@pytest.mark.parametrize("kind", ["silent", "clipped", "short", "noise"])
def test_odd_audio_gives_defined_output(kind, tmp_path):
    rng = np.random.default_rng(0)
    y = {"silent": np.zeros(16000), "clipped": np.clip(rng.normal(scale=5, size=16000), -1, 1),
         "short": rng.normal(scale=0.1, size=200), "noise": rng.normal(scale=0.3, size=16000)}[kind]
    ck = tiny_checkpoint(tmp_path, FeatureConfig("all"))
    track = predict_audio(ck, Audio(y.astype(np.float32), 16000))
    assert track.frames == max(1, frame_count(len(y) / 16000, 30))
    assert np.isfinite(track.weights).all() and track.weights.min() >= 0 and track.weights.max() <= 1
    with pytest.raises(ValueError, match="NaN or infinity"):
        compute_features(Audio(np.full(1000, np.nan, np.float32), 16000), FeatureConfig())


def tiny_checkpoint(tmp_path, cfg=FeatureConfig(), shapes=("jawOpen", "mouthFunnel"), hidden=8, seed=0):
    torch.manual_seed(seed)
    net = AudioToFace(cfg.dim, len(shapes), hidden, 2, 0.0)
    with torch.no_grad():
        net.head.bias.fill_(0.3)  # keep ReLU outputs away from 0 so that comparisons mean something
    norm = Normalizer(np.zeros(cfg.dim, np.float32), np.full(cfg.dim, 3.0, np.float32))
    path = save_checkpoint(tmp_path / f"tiny-{cfg.feature_set}-{seed}.pt", net, cfg, norm, shapes,
                           training={"train_takes": {}}, metrics={})
    return load_checkpoint(path)


def test_normalisation_uses_training_data_only(corpus):
    from model.train import TrainConfig, prepare

    cfg = TrainConfig(train_takes=("1114_2_01",), val_takes=("1114_2_02",), pattern="raw")
    train, val, norm, names, prints = prepare(cfg, corpus)
    raw = compute_features(corpus.load("1114_2_01").audio, cfg.feature_config(), corpus.load("1114_2_01").track.frames)
    assert np.allclose(norm.mean, raw.mean(axis=0), atol=1e-5)
    other = compute_features(corpus.load("1114_2_02").audio, cfg.feature_config())
    both = Normalizer.fit([raw, other])
    assert not np.allclose(norm.mean, both.mean, atol=1e-3)
    assert set(prints) == {"1114_2_01", "1114_2_02"} and len(names) == 27
    with pytest.raises(ValueError, match="in both training and validation"):
        TrainConfig(train_takes=("1114_2_01",), val_takes=("1114_2_01",))


def test_a_tiny_model_overfits_a_short_take(take01):
    cfg = FeatureConfig()
    feats = compute_features(take01.audio, cfg, take01.track.frames)[:150]
    x = torch.from_numpy(Normalizer.fit([feats])(feats))[None]
    y = torch.from_numpy(take01.track.select(["jawOpen", "mouthFunnel", "mouthPucker"]).weights[:150])[None]
    torch.manual_seed(0)
    net = AudioToFace(cfg.dim, 3, hidden=64, layers=2, dropout=0.0)
    opt = torch.optim.Adam(net.parameters(), lr=5e-3)
    losses = []
    for _ in range(250):
        pred, _ = net(x)
        loss = ((pred - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 10


def test_checkpoint_round_trip_and_mismatches(tmp_path, take01):
    ck = tiny_checkpoint(tmp_path)
    audio = Audio(take01.audio.samples[: 16000 * 3], 16000)
    a = predict_audio(ck, audio).weights
    again = load_checkpoint(ck.path)
    assert np.array_equal(predict_audio(again, audio).weights, a)
    half = save_checkpoint(tmp_path / "half.pt", ck.network, ck.features, ck.normalizer, ck.shapes,
                           training={}, metrics={}, half=True)
    assert json.loads(half.with_suffix(".json").read_text())["dtype"] == "float16"
    assert np.abs(predict_audio(load_checkpoint(half), audio).weights - a).max() < 1e-2
    with pytest.raises(CheckpointError, match="trained on 'aweight' features, not 'pham'"):
        load_checkpoint(ck.path, feature_set="pham")
    with pytest.raises(CheckpointError, match="does not predict mouthClose"):
        load_checkpoint(ck.path, shapes=["jawOpen", "mouthClose"])
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nothing.pt")
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not torch")
    broken.with_suffix(".json").write_text(ck.path and open(ck.path.replace(".pt", ".json")).read())
    with pytest.raises(CheckpointError, match="do not load"):
        load_checkpoint(broken)


@pytest.mark.parametrize("feature_set", ["aweight", "all"])
def test_streaming_equals_offline(tmp_path, take01, feature_set):
    ck = tiny_checkpoint(tmp_path, FeatureConfig(feature_set), hidden=16)
    audio = Audio(take01.audio.samples[: 16000 * 4], 16000)
    offline = predict_audio(ck, audio).weights
    for piece in (0.007, 0.05, 0.5):
        streamed = stream_audio(ck, audio, piece_s=piece)
        assert streamed.shape == offline.shape
        assert np.abs(streamed - offline).max() < 1e-4
    sp = StreamingPredictor(ck)
    assert sp.latency_s == pytest.approx(0.1 + 0.0125)
    assert len(sp.push(np.zeros(int(0.1125 * 16000) - 1, np.float32))) == 0  # frame 0 not ready yet
    assert len(sp.push(np.zeros(1, np.float32))) == 1


def test_augmentation(take01):
    audio = Audio(take01.audio.samples[: 16000 * 8], 16000)
    rng = np.random.default_rng(0)
    noisy = add_white_noise(audio, 20.0, rng)
    noise = noisy.samples - audio.samples
    snr = 10 * np.log10(np.mean(audio.samples.astype(float) ** 2) / np.mean(noise.astype(float) ** 2))
    assert abs(snr - 20.0) < 0.2
    hissy = add_white_noise(audio, 10.0, rng)
    clean = denoise(hissy)
    quiet = np.abs(audio.samples) < 1e-3  # near-silent samples of the original
    assert np.mean(clean.samples[quiet] ** 2) < 0.5 * np.mean(hissy.samples[quiet] ** 2)
    assert len(pattern_copies(audio, "mixed")) == 3 and pattern_copies(audio, "raw")[0] is audio
    with pytest.raises(ValueError, match="unknown input pattern"):
        pattern_copies(audio, "loud")


def test_train_resume_and_no_overwrite(data_dir, tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text('train_takes = ["1114_2_01"]\nval_takes = ["1114_2_05"]\npattern = "raw"\nhidden = 8\n'
                   'max_epochs = 1\nwindow_frames = 60\nbatch = 64\nseed = 3\n')
    run = lambda *a: subprocess.run([sys.executable, "-m", "model", *a], capture_output=True, text=True, timeout=600)
    out = run("train", "--config", str(cfg), "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    meta = json.loads((tmp_path / "run" / "model.json").read_text())
    assert meta["training"]["seed"] == 3 and set(meta["training"]["train_takes"]) == {"1114_2_01"}
    assert meta["shapes"][0] == "jawForward" and "torch" in meta["versions"]
    again = run("train", "--config", str(cfg), "--out", str(tmp_path / "run"))
    assert again.returncode == 1 and "already holds a trained model" in again.stderr
    more = run("train", "--config", str(cfg), "--out", str(tmp_path / "run"), "--resume", "--max-epochs", "2")
    assert more.returncode == 0, more.stderr
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(l)["epoch"] for l in lines] == [1, 2]  # epoch 1 kept, epoch 2 added
    assert json.loads((tmp_path / "run" / "model.json").read_text())["training"]["epochs_run"] == 2
    cfg.write_text(cfg.read_text().replace("hidden = 8", "hidden = 9"))
    other = run("train", "--config", str(cfg), "--out", str(tmp_path / "run"), "--resume")
    assert other.returncode == 1 and "hidden differ" in other.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("hiden = 3\n")
    out = run("train", "--config", str(bad), "--out", str(tmp_path / "x"))
    assert out.returncode == 1 and "unknown key(s) hiden" in out.stderr
