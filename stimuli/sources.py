"""A clip's material on its own timeline: the avatar's voice, the mix participants hear, the
captured face track and the captured head motion.

Each turn is snapped to whole frames (``round(seconds * fps)``) and its audio to exactly that many
frames' worth of samples, so sound and picture stay in step across turns. During the other party's
turns the avatar's voice is silent and its captured mouth rests, blended to and from rest over
``crossfade`` seconds at each turn edge; the audio of every turn fades in and out over 10 ms so
that cuts do not click. The other party's voice is scaled to the avatar's RMS level.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from model.audio import Audio, load_audio
from model.provenance import Fingerprint, fingerprint_files
from model.tracks import WeightTrack

from .compose import raised_cosine
from .study import ClipSpec, TakeSpec

MIX_RATE = 48000
EDGE_FADE_S = 0.01


class SourceError(ValueError):
    """A take or clip whose material is missing, mismatched or out of range."""


@dataclass(frozen=True, eq=False)
class LoadedTake:
    name: str
    audio: Audio
    track: WeightTrack
    head: np.ndarray | None  # (frames, 4, 4) captured head motion, or None
    fingerprint: Fingerprint

    @cached_property
    def audio_mix_rate(self) -> Audio:
        """The take's audio at MIX_RATE, resampled once for all the clips cut from it."""
        return self.audio.resample(MIX_RATE)


@dataclass(frozen=True, eq=False)
class ClipMaterial:
    name: str
    fps: float
    frames: int
    voice: Audio  # the avatar's own voice (model input), at the take's rate
    mix: np.ndarray  # float32 mono at MIX_RATE: what participants hear
    captured: WeightTrack
    head: np.ndarray | None
    segments: tuple[tuple[str, float, float], ...]  # (speaker, start, end) in clip seconds
    fingerprint: Fingerprint = field(default_factory=Fingerprint)

    @property
    def duration(self) -> float:
        return self.frames / self.fps


def load_take(spec: TakeSpec, data_dir: Path | None, rig=None) -> LoadedTake:
    """Audio and captured track of a take; a vertex capture is fitted to ``rig`` first."""
    from model.corpus import FacegoodCorpus, check_lengths, load_capture

    if spec.kind == "facegood":
        take = FacegoodCorpus(data_dir).load(spec.facegood)
        return LoadedTake(spec.name, take.audio, take.track, None, take.fingerprint)
    audio = load_audio(spec.audio)
    if spec.kind == "track":
        track = load_capture(spec.capture)
        head = None
    else:
        from model.capture import load_capture_vertices
        from model.fit_capture import CaptureFitter
        from model.shapes import shape_set

        if rig is None:
            raise SourceError(f"takes.{spec.name}: a vertex capture needs the rig to be fitted")
        from .idle import captured_head_motion

        shapes = shape_set(spec.fit_shapes) if isinstance(spec.fit_shapes, str) else spec.fit_shapes
        capture = load_capture_vertices(spec.capture, spec.fps, index_map=spec.index_map)
        fitter = CaptureFitter.for_capture(rig, [n for n in shapes if rig.supports(n)], capture)
        result = fitter.fit(capture)
        track, hp = result.track, result.head_pose
        head = captured_head_motion(hp.rotation, hp.translation) if hp is not None else None
    check_lengths(f"takes.{spec.name}", audio, track, 3.0)
    files = [p for p in (spec.audio, spec.capture, spec.index_map) if p is not None]
    return LoadedTake(spec.name, audio, track, head, fingerprint_files(files))


def _fade_edges(y: np.ndarray, sr: int) -> np.ndarray:
    n = min(int(EDGE_FADE_S * sr), len(y) // 2)
    if n:
        ramp = raised_cosine(np.arange(n) / n).astype(np.float32)
        y = y.copy()
        y[:n] *= ramp
        y[-n:] *= ramp[::-1]
    return y


def _rms(y: np.ndarray) -> float:
    active = y[np.abs(y) > 1e-4]
    return float(np.sqrt(np.mean(active.astype(np.float64) ** 2))) if len(active) else 0.0


def clip_material(clip: ClipSpec, take: LoadedTake, other: Audio | None, fps: float, crossfade: float) -> ClipMaterial:
    """The clip's voice, mix, captured track and head motion at ``fps``."""
    where = clip.where or clip.name
    track = take.track
    if abs(track.fps - fps) > 1e-6:
        raise SourceError(f"{where}: take {take.name!r} is captured at {track.fps:g} fps but the study renders "
                          f"at {fps:g} fps; resample the capture or set render.fps = {track.fps:g}")
    sr = take.audio.sr
    voice, mix, weights, heads, segments = [], [], [], [], []
    rest = np.zeros(track.weights.shape[1], np.float32)
    other48 = other.resample(MIX_RATE) if other is not None else None
    avatar48 = take.audio_mix_rate
    level = _rms(avatar48.samples)
    t_clip = 0.0
    for k, turn in enumerate(clip.turns):
        n = int(round(turn.duration * fps))
        first = int(round(turn.start * fps))
        seconds = n / fps
        segments.append((turn.speaker, t_clip, t_clip + seconds))
        t_clip += seconds
        if turn.speaker == "avatar":
            if first + n > track.frames:
                raise SourceError(f"{where}.turns[{k}]: {turn.start:g}-{turn.end:g} s runs past the end of take "
                                  f"{take.name!r} ({track.duration:.2f} s)")
            a0 = int(round(first / fps * sr))
            v = take.audio.samples[a0:a0 + int(round(seconds * sr))]
            voice.append(_fade_edges(np.pad(v, (0, int(round(seconds * sr)) - len(v))), sr))
            m0 = int(round(first / fps * MIX_RATE))
            m = avatar48.samples[m0:m0 + int(round(seconds * MIX_RATE))]
            mix.append(_fade_edges(np.pad(m, (0, int(round(seconds * MIX_RATE)) - len(m))), MIX_RATE))
            weights.append(track.weights[first:first + n])
            heads.append(take.head[first:first + n] if take.head is not None else None)
        else:
            if other48 is None:
                raise SourceError(f"{where}.turns[{k}]: an other-party turn needs other_audio")
            m0, m1 = int(round(turn.start * MIX_RATE)), int(round(turn.start * MIX_RATE)) + int(round(seconds * MIX_RATE))
            if m1 > len(other48.samples) + MIX_RATE // fps:
                raise SourceError(f"{where}.turns[{k}]: {turn.start:g}-{turn.end:g} s runs past the end of "
                                  f"other_audio ({other48.duration:.2f} s)")
            m = other48.samples[m0:m1]
            m = np.pad(m, (0, m1 - m0 - len(m)))
            gain = level / max(_rms(m), 1e-9) if level > 0 else 1.0
            mix.append(_fade_edges((m * gain).astype(np.float32), MIX_RATE))
            voice.append(np.zeros(int(round(seconds * sr)), np.float32))
            weights.append(np.repeat(rest[None], n, axis=0))
            heads.append(None)
    w = np.concatenate(weights).astype(np.float32)
    # mouth at rest while listening, blended over the crossfade at each turn edge
    t = np.arange(len(w)) / fps
    speaking = np.zeros(len(w))
    for speaker, a, b in segments:
        if speaker == "avatar":
            ramp_in = raised_cosine((t - a) / crossfade) if crossfade > 0 and a > 0 else (t >= a).astype(float)
            ramp_out = raised_cosine((b - t) / crossfade) if crossfade > 0 and b < t_clip - 1e-9 else (t < b).astype(float)
            speaking = np.maximum(speaking, np.minimum(ramp_in, ramp_out) * ((t >= a - 1e-9) & (t < b)))
    if any(s != "avatar" for s, _, _ in segments):
        w = (w * speaking[:, None]).astype(np.float32)
    head = None
    if take.head is not None:
        head = np.concatenate([h if h is not None else np.repeat(np.eye(4)[None], int(round((b - a) * fps)), 0)
                               for h, (_, a, b) in zip(heads, segments)])
    captured = replace(track, weights=w, aux={}, source=f"{take.name} {where}")
    fp = take.fingerprint | (fingerprint_files([clip.other_audio]) if clip.other_audio else Fingerprint())
    return ClipMaterial(clip.name, fps, len(w), Audio(np.concatenate(voice), sr, f"{where} voice"),
                        np.concatenate(mix).astype(np.float32), captured, head, tuple(segments), fp)
