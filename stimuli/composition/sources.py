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

from conventions.errors import InputError
from model.data.audio import Audio, load_audio
from model.provenance import Fingerprint, fingerprint_files
from model.tracks.track import WeightTrack
from stimuli.composition.compose import raised_cosine
from stimuli.design.study import ClipSpec, TakeSpec

MIX_RATE = 48000
EDGE_FADE_S = 0.01


class SourceError(InputError):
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


def load_take(spec: TakeSpec, data_dir: Path | None, rig=None, fps: float | None = None) -> LoadedTake:
    """Audio and captured track of a take; a vertex capture is fitted to ``rig`` first. ``fps``:
    the study's frame rate, to which a captured track at another rate (a Live Link Face take at
    the iPhone app's 60 fps) is resampled (a vertex capture with head motion is not: its clips
    refuse the mismatch)."""
    from model.data.corpus import FacegoodCorpus, check_lengths, load_capture

    if spec.kind == "facegood":
        take = FacegoodCorpus(data_dir).load(spec.facegood)
        return LoadedTake(spec.name, take.audio, _at(take.track, fps, spec.name), None, take.fingerprint)
    audio = load_audio(spec.audio)
    if spec.kind == "track":
        track = load_capture(spec.capture)
        head = None
    else:
        from model.fitting.capture import load_capture_vertices
        from model.fitting.fit_capture import CaptureFitter
        from model.shapes import shape_set

        if rig is None:
            raise SourceError(f"takes.{spec.name}: a vertex capture needs the rig to be fitted")
        from stimuli.composition.idle import captured_head_motion

        shapes = shape_set(spec.fit_shapes) if isinstance(spec.fit_shapes, str) else spec.fit_shapes
        capture = load_capture_vertices(spec.capture, spec.fps, index_map=spec.index_map)
        fitter = CaptureFitter.for_capture(rig, [n for n in shapes if rig.supports(n)], capture)
        result = fitter.fit(capture)
        track, hp = result.track, result.head_pose
        head = captured_head_motion(hp.rotation, hp.translation) if hp is not None else None
    check_lengths(f"takes.{spec.name}", audio, track, 3.0)
    files = [p for p in (spec.audio, spec.capture, spec.index_map) if p is not None]
    return LoadedTake(spec.name, audio, _at(track, fps, spec.name) if head is None else track, head,
                      fingerprint_files(files))


def _at(track: WeightTrack, fps: float | None, name: str) -> WeightTrack:
    """``track`` at the study's ``fps`` (linear interpolation between frames), said in the log."""
    if fps is None or abs(track.fps - fps) <= 1e-6:
        return track
    import logging

    logging.getLogger(__name__).info("take %s: captured at %g fps, resampled to the study's %g fps", name, track.fps,
                                     fps)
    return track.resample(fps)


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
    voice, mix, weights, heads, segments = [], [], [], [], []
    other48 = other.resample(MIX_RATE) if other is not None else None
    level = _rms(take.audio_mix_rate.samples)
    t_clip = 0.0
    for k, turn in enumerate(clip.turns):
        n = int(round(turn.duration * fps))
        segments.append((turn.speaker, t_clip, t_clip + n / fps))
        t_clip += n / fps
        cut = (_avatar_turn(take, turn, n, fps, f"{where}.turns[{k}]") if turn.speaker == "avatar"
               else _other_turn(take, other48, turn, n, fps, level, f"{where}.turns[{k}]"))
        for parts, part in zip((voice, mix, weights, heads), cut, strict=True):
            parts.append(part)
    w = np.concatenate(weights).astype(np.float32)
    if any(s != "avatar" for s, _, _ in segments):
        w = (w * _speaking(segments, len(w), fps, crossfade, t_clip)[:, None]).astype(np.float32)
    head = None
    if take.head is not None:
        head = np.concatenate([h if h is not None else np.repeat(np.eye(4)[None], int(round((b - a) * fps)), 0)
                               for h, (_, a, b) in zip(heads, segments, strict=True)])
    captured = replace(track, weights=w, aux={}, source=f"{take.name} {where}")
    fp = take.fingerprint | (fingerprint_files([clip.other_audio]) if clip.other_audio else Fingerprint())
    return ClipMaterial(clip.name, fps, len(w), Audio(np.concatenate(voice), take.audio.sr, f"{where} voice"),
                        np.concatenate(mix).astype(np.float32), captured, head, tuple(segments), fp)


def clip_track(clip: ClipSpec, track: WeightTrack, fps: float, crossfade: float, *, wrap: bool = False,
               where: str = "") -> WeightTrack:
    """A take-long track (another system's prediction, or another take's capture) on the clip's
    timeline, as :func:`clip_material` cuts the captured track: the avatar's turns cut from it, its
    mouth at rest while the other party speaks. ``wrap``: a turn that runs past the track's end
    starts earlier instead (at its start frame modulo the room left), as a mismatched control's
    other take may be shorter; otherwise that is an error."""
    where = where or clip.where or clip.name
    if abs(track.fps - fps) > 1e-6:
        raise SourceError(f"{where}: the track is at {track.fps:g} fps, the study at {fps:g} fps")
    parts, segments, t_clip = [], [], 0.0
    for k, turn in enumerate(clip.turns):
        n = int(round(turn.duration * fps))
        segments.append((turn.speaker, t_clip, t_clip + n / fps))
        t_clip += n / fps
        if turn.speaker != "avatar":
            parts.append(np.zeros((n, len(track.names)), np.float32))
            continue
        first = int(round(turn.start * fps))
        if first + n > track.frames:
            if not wrap or n > track.frames:
                raise SourceError(f"{where}.turns[{k}]: {turn.start:g}-{turn.end:g} s runs past the end of the "
                                  f"track ({track.duration:.2f} s)")
            first %= track.frames - n + 1
        parts.append(track.weights[first:first + n])
    w = np.concatenate(parts).astype(np.float32)
    if any(sp != "avatar" for sp, _, _ in segments):
        w = (w * _speaking(segments, len(w), fps, crossfade, t_clip)[:, None]).astype(np.float32)
    return replace(track, weights=w, aux={}, source=f"{track.source} {where}")


def _avatar_turn(take: LoadedTake, turn, n: int, fps: float, where: str):
    """(voice, mix, weights, head) of a stretch of the take: ``n`` frames from ``turn.start``."""
    track, sr, seconds = take.track, take.audio.sr, n / fps
    first = int(round(turn.start * fps))
    if first + n > track.frames:
        raise SourceError(f"{where}: {turn.start:g}-{turn.end:g} s runs past the end of take "
                          f"{take.name!r} ({track.duration:.2f} s)")
    a0 = int(round(first / fps * sr))
    v = take.audio.samples[a0:a0 + int(round(seconds * sr))]
    m0 = int(round(first / fps * MIX_RATE))
    m = take.audio_mix_rate.samples[m0:m0 + int(round(seconds * MIX_RATE))]
    return (_fade_edges(np.pad(v, (0, int(round(seconds * sr)) - len(v))), sr),
            _fade_edges(np.pad(m, (0, int(round(seconds * MIX_RATE)) - len(m))), MIX_RATE),
            track.weights[first:first + n], take.head[first:first + n] if take.head is not None else None)


def _other_turn(take: LoadedTake, other48: Audio | None, turn, n: int, fps: float, level: float, where: str):
    """(voice, mix, weights, head) of an other-party turn: silent avatar voice, mouth at rest, the
    other voice scaled to the avatar's level."""
    if other48 is None:
        raise SourceError(f"{where}: an other-party turn needs other_audio")
    seconds = n / fps
    m0 = int(round(turn.start * MIX_RATE))
    m1 = m0 + int(round(seconds * MIX_RATE))
    if m1 > len(other48.samples) + MIX_RATE // fps:
        raise SourceError(f"{where}: {turn.start:g}-{turn.end:g} s runs past the end of "
                          f"other_audio ({other48.duration:.2f} s)")
    m = other48.samples[m0:m1]
    m = np.pad(m, (0, m1 - m0 - len(m)))
    gain = level / max(_rms(m), 1e-9) if level > 0 else 1.0
    rest = np.zeros(take.track.weights.shape[1], np.float32)
    return (np.zeros(int(round(seconds * take.audio.sr)), np.float32),
            _fade_edges((m * gain).astype(np.float32), MIX_RATE), np.repeat(rest[None], n, axis=0), None)


def _speaking(segments, frames: int, fps: float, crossfade: float, t_clip: float) -> np.ndarray:
    """Per frame, how much the avatar is speaking (1) or listening with its mouth at rest (0),
    blended over the crossfade at each turn edge."""
    t = np.arange(frames) / fps
    speaking = np.zeros(frames)
    for speaker, a, b in segments:
        if speaker == "avatar":
            ramp_in = raised_cosine((t - a) / crossfade) if crossfade > 0 and a > 0 else (t >= a).astype(float)
            ramp_out = (raised_cosine((b - t) / crossfade) if crossfade > 0 and b < t_clip - 1e-9
                        else (t < b).astype(float))
            speaking = np.maximum(speaking, np.minimum(ramp_in, ramp_out) * ((t >= a - 1e-9) & (t < b)))
    return speaking
