"""Lip sync without trained weights: the audio-visual offset, the lag (in frames) at which the
speech envelope and the mouth opening's speed correlate best (Pearson), searched over lags of
+-0.5 s; every lag correlates the same envelope frames (all but 0.5 s at each end), so a video
delayed by k frames moves the offset by exactly k. A positive offset means the mouth moves
after the sound (the video lags the audio).

- Speech envelope: the RMS of the audio in windows of one video frame, centred on each frame.
- Mouth opening: per frame, the extent of the lip vertices along the template's vertical axis,
  y (as in FLAME, BIWI and ICT); its speed is the absolute frame-to-frame change.

What it measures: whether the mouth moves with the sound in time, not whether the shapes are
right (a mouth that opens and closes at every syllable with the wrong shapes scores as well as
the right one), and not the size of the motion. SyncNet's LSE-D and LSE-C need trained weights;
the SyncNet package found on the Python registry (``syncnet-python`` 0.2.3, checked 2026-12-22)
is a 37 KB wheel of code without them, so they are not computed, and nothing is downloaded at
run time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_LAG_S = 0.5


@dataclass(frozen=True)
class LipSync:
    offset_frames: int  # positive: the mouth moves after the sound
    offset_s: float
    peak_correlation: float
    max_lag_frames: int


def envelope(audio: np.ndarray, rate: int, fps: float, frames: int) -> np.ndarray:
    """RMS of ``audio`` (mono samples) in a window of one frame centred on each of ``frames``."""
    audio = np.asarray(audio, float)
    half = max(1, int(round(rate / fps / 2)))
    centres = np.round(np.arange(frames) * rate / fps).astype(int)
    csum = np.concatenate([[0.0], np.cumsum(audio ** 2)])
    lo = np.clip(centres - half, 0, len(audio))
    hi = np.clip(centres + half, 0, len(audio))
    width = np.maximum(hi - lo, 1)
    return np.sqrt((csum[hi] - csum[lo]) / width)


def mouth_opening(vertices, lips: np.ndarray, axis: int = 1) -> np.ndarray:
    """Per frame, the extent of the ``lips`` vertices along ``axis`` (1: the template's y)."""
    out = np.empty(len(vertices))
    for a in range(0, len(vertices), 256):
        y = np.asarray(vertices[a:a + 256, lips, axis], float)
        out[a:a + 256] = y.max(axis=1) - y.min(axis=1)
    return out


def _z(x: np.ndarray) -> np.ndarray:
    sd = x.std()
    return (x - x.mean()) / sd if sd > 0 else np.zeros_like(x)


def offset(env: np.ndarray, opening: np.ndarray, fps: float, max_lag_s: float = MAX_LAG_S) -> LipSync:
    """The lag of best correlation between ``env`` and the speed of ``opening`` (both per frame)."""
    n = min(len(env), len(opening))
    speed = np.abs(np.diff(opening[:n], prepend=opening[0]))
    e, s = _z(env[:n]), _z(speed)
    max_lag = int(round(max_lag_s * fps))
    if n <= 2 * max_lag + 2:
        raise ValueError(f"{n} frames; the lag search over +-{max_lag_s:g} s needs more than {2 * max_lag + 2}")
    best, best_r = 0, -np.inf
    a = e[max_lag:n - max_lag]  # the same envelope frames at every lag
    for lag in range(-max_lag, max_lag + 1):  # the speed at t + lag against the envelope at t
        b = s[max_lag + lag:n - max_lag + lag]
        r = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else -np.inf
        if r > best_r:
            best, best_r = lag, r
    if best_r == -np.inf:
        raise ValueError("no lip-sync offset: the mouth does not move or the audio is silent")
    return LipSync(best, best / fps, best_r, max_lag)
