"""Paired stimuli for the paired test types (``PAIRED`` in :mod:`stimuli.paradigms`): two renderings of the same
speech composed into one MP4, side by side (``a`` on the left) or one after the other (``a``
first, then ``gap_s`` seconds of the background colour, then ``b``), so that a plain video player
shows the pair in sync and a participant's browser or app needs no second player.

Both inputs must have the same frame rate and size (they come from one build); side by side, they
must also have the same number of frames. The audio is ``a``'s (both renderings carry the same
speech); sequentially, each rendering keeps its own audio with silence in the gap. The result is
written with :func:`stimuli.rendering.encode.write_mp4` (H.264 yuv420p + AAC 48 kHz mono, no tags).

The build composes every paired test's pairs with them (:mod:`stimuli.composition.renderings`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from conventions.errors import InputError
from stimuli.rendering.encode import AUDIO_RATE, EncodeSettings, probe_mp4, write_mp4

LAYOUTS = ("side_by_side", "sequential")


class PairError(InputError):
    """Two renderings that cannot be composed into a pair (sizes, rates or lengths differ)."""


def _frames(path):
    import av

    with av.open(os.fspath(path)) as c:
        for f in c.decode(c.streams.video[0]):
            yield f.to_ndarray(format="rgb24")


def _audio(path) -> np.ndarray:
    """The file's audio as mono float32 at 48 kHz (empty when it has none)."""
    import av

    with av.open(os.fspath(path)) as c:
        if not c.streams.audio:
            return np.zeros(0, np.float32)
        resampler = av.AudioResampler(format="flt", layout="mono", rate=AUDIO_RATE)
        parts = []
        for frame in c.decode(c.streams.audio[0]):
            for out in resampler.resample(frame):
                parts.append(out.to_ndarray().reshape(-1))
        for out in resampler.resample(None):
            parts.append(out.to_ndarray().reshape(-1))
    return np.concatenate(parts).astype(np.float32) if parts else np.zeros(0, np.float32)


def compose_pair(a, b, out, *, layout: str = "side_by_side", gap_px: int = 16, gap_s: float = 1.0,
                 background: tuple[int, int, int] = (0, 0, 0), settings: EncodeSettings | None = None) -> Path:
    """Write the pair of ``a`` and ``b`` (MP4 paths) to ``out`` (module docstring). ``gap_px``:
    pixels between the two side by side (even, for yuv420p); ``gap_s``: seconds between them
    one after the other."""
    settings = EncodeSettings() if settings is None else settings
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    if gap_px < 0 or gap_px % 2 or gap_s < 0:
        raise ValueError(f"gap_px must be even and >= 0 and gap_s >= 0, got {gap_px}, {gap_s}")
    ia, ib = probe_mp4(a), probe_mp4(b)
    if (ia.width, ia.height) != (ib.width, ib.height) or abs(ia.fps - ib.fps) > 1e-6:
        raise PairError(f"{a} and {b}: a pair needs one size and frame rate (got {ia.width}x{ia.height} at "
                        f"{ia.fps:g} fps and {ib.width}x{ib.height} at {ib.fps:g} fps)")
    colour = np.array(background, np.uint8)
    out = Path(out)
    if layout == "side_by_side":
        if ia.frames != ib.frames:
            raise PairError(f"{a} and {b}: side by side needs the same length (got {ia.frames} and {ib.frames} frames)")
        gap = np.broadcast_to(colour, (ia.height, gap_px, 3))

        def frames():
            for fa, fb in zip(_frames(a), _frames(b), strict=True):
                yield np.concatenate([fa, gap, fb], axis=1)

        write_mp4(out, frames(), ia.frames, ia.fps, _audio(a), AUDIO_RATE, settings)
        return out
    n_gap = int(round(gap_s * ia.fps))
    blank = np.broadcast_to(colour, (ia.height, ia.width, 3))

    def frames():
        yield from _frames(a)
        for _ in range(n_gap):
            yield blank
        yield from _frames(b)

    def fitted(path, n):
        y = _audio(path)
        m = int(round(n / ia.fps * AUDIO_RATE))
        return y[:m] if len(y) >= m else np.pad(y, (0, m - len(y)))

    audio = np.concatenate([fitted(a, ia.frames), np.zeros(int(round(n_gap / ia.fps * AUDIO_RATE)), np.float32),
                            fitted(b, ib.frames)])
    write_mp4(out, frames(), ia.frames + n_gap + ib.frames, ia.fps, audio, AUDIO_RATE, settings)
    return out
