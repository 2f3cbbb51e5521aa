"""The idle layer: blinks and slight head motion, shared by every version of a clip.

Blinks: spontaneous blinking during conversation runs at about 10-25 per minute with closures of
100-400 ms (Bentivoglio et al., 1997, Movement Disorders 12(6)); inter-blink times are drawn from a
gamma distribution (shape 3) with the configured mean rate and a 0.8 s refractory minimum, and each
blink closes quickly (first third) and reopens more slowly. Head motion: when the take has a
captured head pose it is used; otherwise yaw, pitch and roll are smooth band-limited noise
(below ``head_motion_hz``) with the configured standard deviation in degrees.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt
from scipy.spatial.transform import Rotation

from model.tracks.track import WeightTrack
from stimuli.design.study import IdleParams

BLINK_SHAPES = ("eyeBlinkLeft", "eyeBlinkRight")


def blink_times(duration: float, params: IdleParams, rng: np.random.Generator) -> list[tuple[float, float]]:
    """(start, length) of each blink in seconds within ``duration``."""
    if params.blink_rate_per_min <= 0:
        return []
    mean_gap = 60.0 / params.blink_rate_per_min
    out, t = [], float(rng.uniform(0, mean_gap))
    while t < duration:
        length = float(rng.uniform(params.blink_min_s, params.blink_max_s))
        out.append((t, length))
        t += max(0.8, float(rng.gamma(3.0, mean_gap / 3.0)))
    return out


def blink_track(frames: int, fps: float, params: IdleParams, rng: np.random.Generator) -> WeightTrack:
    """Both eyelids' weights in [0, 1] (frames, 2) for ``eyeBlinkLeft`` and ``eyeBlinkRight``."""
    t = np.arange(frames) / fps
    w = np.zeros(frames)
    for start, length in blink_times(frames / fps, params, rng):
        u = (t - start) / length
        close = np.clip(u / (1 / 3), 0, 1)
        open_ = np.clip((1 - u) / (2 / 3), 0, 1)
        w = np.maximum(w, np.where((u >= 0) & (u <= 1), np.sin(0.5 * np.pi * np.minimum(close, open_)) ** 2, 0))
    return WeightTrack(np.repeat(w[:, None], 2, axis=1), BLINK_SHAPES, fps, source="idle blinks")


def synthetic_head_motion(frames: int, fps: float, params: IdleParams, rng: np.random.Generator) -> np.ndarray:
    """(frames, 4, 4) small head rotations: band-limited noise in yaw, pitch and roll."""
    poses = np.repeat(np.eye(4)[None], frames, axis=0)
    if params.head_motion_deg <= 0 or frames < 2:
        return poses
    pad = int(4 * fps / params.head_motion_hz)  # settle the filter away from the clip's ends
    noise = rng.standard_normal((frames + 2 * pad, 3))
    sos = butter(2, min(params.head_motion_hz / (fps / 2), 0.99), output="sos")
    smooth = sosfiltfilt(sos, noise, axis=0)[pad:pad + frames]
    smooth = smooth / max(smooth.std(axis=0).max(), 1e-12) * params.head_motion_deg
    poses[:, :3, :3] = Rotation.from_euler("YXZ", smooth, degrees=True).as_matrix()
    return poses


def captured_head_motion(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(frames, 4, 4) head motion relative to its mean pose, from a capture's per-frame rotation
    (frames, 3, 3) and translation (frames, 3) (:class:`model.fitting.capture.HeadPose`)."""
    rot = Rotation.from_matrix(rotation)
    mean = rot.mean()
    rel = rot * mean.inv()
    poses = np.repeat(np.eye(4)[None], len(rotation), axis=0)
    poses[:, :3, :3] = rel.as_matrix()
    poses[:, :3, 3] = translation - translation.mean(axis=0)
    return poses
