"""MP4 encoding and probing with PyAV (FFmpeg's libraries, from PyPI wheels).

:func:`write_mp4` streams frames into an MP4: H.264 (libx264), yuv420p, constant frame rate
(video time base 1/fps, frame i at pts i), AAC-LC audio at 48 kHz mono; both streams start at
time 0 and the audio is padded or cut to exactly the video's duration. No metadata tags are
written beyond what FFmpeg's muxer writes for every file (``encoder``), and the muxer's
``creation_time`` is left unset, so two clips differ only in their content.

:func:`probe_mp4` reads back what a player sees: frame count (by decoding), stream start times and
durations in seconds, codec, pixel format and tags.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from conventions.settings import setting

AUDIO_RATE = 48000


PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower", "veryslow")


@dataclass(frozen=True)
class EncodeSettings:
    crf: int = setting(18, ge=0, le=51)  # x264 constant rate factor: 18 is visually lossless for this content
    preset: str = setting("veryfast", choices=PRESETS)
    audio_bitrate: int = setting(128_000, ge=32_000, le=512_000, unit="bits/s")
    threads: int = setting(0, ge=0, le=64)  # x264 threads, 0 = automatic


def _fps_fraction(fps: float) -> Fraction:
    return Fraction(fps).limit_denominator(1001)


def write_mp4(path: str | os.PathLike, frames: Iterable[np.ndarray], n_frames: int, fps: float,
              audio: np.ndarray, sr: int, settings: EncodeSettings = EncodeSettings()) -> None:
    """Encode ``n_frames`` RGB frames (height, width, 3) uint8 and mono ``audio`` (float, [-1, 1]
    at ``sr`` Hz) into ``path``. The audio is resampled to 48 kHz (soxr) and fitted to
    ``n_frames / fps`` seconds. Raises ValueError if ``frames`` yields a different count."""
    import av

    rate = _fps_fraction(fps)
    samples = _fit_audio(audio, sr, n_frames / float(rate))
    with av.open(os.fspath(path), mode="w", format="mp4") as out:
        out.metadata.clear()
        video = audio_stream = None
        count = 0
        for frame in frames:
            if video is None:
                h, w = frame.shape[:2]
                video = out.add_stream("libx264", rate=rate)
                video.width, video.height, video.pix_fmt = w, h, "yuv420p"
                video.time_base = 1 / rate
                video.codec_context.time_base = 1 / rate
                video.options = {"crf": str(settings.crf), "preset": settings.preset}
                video.thread_count = settings.threads
                audio_stream = out.add_stream("aac", rate=AUDIO_RATE, layout="mono")
                audio_stream.bit_rate = settings.audio_bitrate
            vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame), format="rgb24")
            vf.pts = count
            out.mux(video.encode(vf))
            count += 1
        if video is None:
            raise ValueError(f"{path}: no frames to encode")
        if count != n_frames:
            raise ValueError(f"{path}: {count} frames were rendered but {n_frames} were expected")
        out.mux(video.encode(None))
        _encode_audio(out, audio_stream, samples)


def _fit_audio(audio: np.ndarray, sr: int, seconds: float) -> np.ndarray:
    y = np.asarray(audio, np.float32)
    if sr != AUDIO_RATE:
        import soxr

        y = soxr.resample(y, sr, AUDIO_RATE, quality="HQ").astype(np.float32)
    n = int(round(seconds * AUDIO_RATE))
    y = y[:n] if len(y) >= n else np.pad(y, (0, n - len(y)))
    return np.clip(y, -1.0, 1.0)


def _encode_audio(out, stream, samples: np.ndarray, block: int = 1024) -> None:
    import av

    for start in range(0, len(samples), block):
        chunk = samples[start:start + block]
        af = av.AudioFrame.from_ndarray(chunk[None, :], format="flt", layout="mono")
        af.sample_rate = AUDIO_RATE
        af.pts = start
        af.time_base = Fraction(1, AUDIO_RATE)
        out.mux(stream.encode(af))
    out.mux(stream.encode(None))


@dataclass(frozen=True)
class MediaInfo:
    frames: int  # decoded video frames
    fps: float
    width: int
    height: int
    video_codec: str
    pix_fmt: str
    video_start: float  # seconds
    video_duration: float
    audio_codec: str | None
    audio_rate: int | None
    audio_start: float | None
    audio_duration: float | None
    tags: dict

    @property
    def duration(self) -> float:
        return self.frames / self.fps


def probe_mp4(path: str | os.PathLike) -> MediaInfo:
    """What a player sees in ``path`` (decodes the video to count frames)."""
    import av

    with av.open(os.fspath(path)) as c:
        v = c.streams.video[0]
        a = c.streams.audio[0] if c.streams.audio else None

        def seconds(x, tb):
            return None if x is None else float(x * tb)

        frames = sum(1 for _ in c.decode(v))
        return MediaInfo(
            frames=frames, fps=float(v.average_rate), width=v.codec_context.width, height=v.codec_context.height,
            video_codec=v.codec_context.name, pix_fmt=v.codec_context.pix_fmt,
            video_start=seconds(v.start_time, v.time_base) or 0.0, video_duration=seconds(v.duration, v.time_base),
            audio_codec=a.codec_context.name if a else None, audio_rate=a.codec_context.sample_rate if a else None,
            audio_start=seconds(a.start_time, a.time_base) if a else None,
            audio_duration=seconds(a.duration, a.time_base) if a else None,
            tags={**dict(c.metadata), **{f"video:{k}": x for k, x in v.metadata.items()},
                  **({f"audio:{k}": x for k, x in a.metadata.items()} if a else {})})


def decode_frames(path: str | os.PathLike, indices: Iterable[int] | None = None) -> dict[int, np.ndarray]:
    """Decoded RGB frames (height, width, 3) uint8 by index (all when ``indices`` is None)."""
    import av

    wanted = None if indices is None else set(int(i) for i in indices)
    out = {}
    with av.open(os.fspath(path)) as c:
        for i, f in enumerate(c.decode(c.streams.video[0])):
            if wanted is None or i in wanted:
                out[i] = f.to_ndarray(format="rgb24")
            if wanted is not None and len(out) == len(wanted):
                break
    return out
