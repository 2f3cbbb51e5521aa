"""Offline prediction: speech audio -> a weight track, one frame per video frame."""

from __future__ import annotations

import numpy as np

from .audio import Audio
from .checkpoint import Checkpoint
from .features import compute_features
from .tracks import WeightTrack


def predict_features(checkpoint: Checkpoint, features: np.ndarray) -> np.ndarray:
    """Weights (frames, shapes) in [0, 1] for raw (unnormalised) features (frames, dim)."""
    import torch

    x = torch.from_numpy(checkpoint.normalizer(features))[None]
    device = next(checkpoint.network.parameters()).device
    return checkpoint.network.predict(x.to(device))[0].cpu().numpy()


def predict_audio(checkpoint: Checkpoint, audio: Audio, frames: int | None = None) -> WeightTrack:
    """The face track the model predicts for ``audio`` (frames: default the audio's duration)."""
    feats = compute_features(audio, checkpoint.features, frames)
    weights = predict_features(checkpoint, feats)
    return WeightTrack(weights, checkpoint.shapes, checkpoint.fps, source=f"prediction for {audio.source}",
                       fingerprint=audio.fingerprint)
