"""Composition: the face a clip version shows, frame by frame.

For the model-driven shapes the composed weight is ``(1 - a(t)) * captured + a(t) * predicted``
where ``a(t)`` is 1 inside predicted intervals and 0 outside, blended across every boundary by a
raised-cosine crossfade centred on it (``crossfade`` seconds long: the interval's nominal ends are
the crossfades' midpoints, where a = 0.5). ``a`` is continuous with a continuous first derivative,
so a switch shows no jump in position or speed. Every other shape, the idle layer (blinks) and the
head pose are the captured clip's, identical in both conditions.

Catch intervals replace the driven shapes by an obvious artifact: ``freeze`` holds the values of
the interval's first frame; ``av_shift`` shows the face from ``shift`` seconds earlier (the face
lags the voice).

Frame ``i`` shows time ``i / fps``; a frame belongs to an interval [a, b) when a <= i / fps < b.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from model.tracks.track import WeightTrack
from stimuli.design.schedule import Catch, Interval


def raised_cosine(u: np.ndarray) -> np.ndarray:
    """0 for u <= 0, 1 for u >= 1, (1 - cos(pi u)) / 2 between: continuous in value and slope."""
    u = np.clip(u, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def switch_weight(times: np.ndarray, intervals: Sequence[Interval], crossfade: float) -> np.ndarray:
    """a(t) in [0, 1]: the share of the predicted face at each time (seconds)."""
    t = np.asarray(times, np.float64)
    a = np.zeros(len(t))
    for start, end in intervals:
        if crossfade > 0:
            up = raised_cosine((t - (start - crossfade / 2)) / crossfade)
            down = raised_cosine(((end + crossfade / 2) - t) / crossfade)
            a = np.maximum(a, np.minimum(up, down))
        else:
            a = np.maximum(a, ((t >= start) & (t < end)).astype(float))
    return a


def transition_zones(intervals: Sequence[Interval], crossfade: float) -> list[Interval]:
    """The crossfades, (start, end) in seconds, two per predicted interval."""
    h = crossfade / 2
    return [z for a, b in intervals for z in ((a - h, a + h), (b - h, b + h))]


def frame_range(interval: Interval, fps: float) -> tuple[int, int]:
    """Frames [first, stop) whose times i / fps lie in the half-open interval [a, b)."""
    a, b = interval
    return int(np.ceil(a * fps - 1e-9)), int(np.ceil(b * fps - 1e-9))


def compose(captured: WeightTrack, predicted: WeightTrack, driven: Sequence[str], intervals: Sequence[Interval],
            crossfade: float, catches: Sequence[Catch] = (), shift: float = 0.4) -> WeightTrack:
    """The composed track: ``captured`` with the ``driven`` shapes switched to ``predicted`` inside
    ``intervals`` (and artifacts inside ``catches``). Both tracks must have the same frames and fps."""
    if captured.fps != predicted.fps or captured.frames != predicted.frames:
        raise ValueError(f"captured ({captured.frames} frames at {captured.fps:g} fps) and predicted "
                         f"({predicted.frames} frames at {predicted.fps:g} fps) tracks differ in length or rate")
    missing = [n for n in driven if n not in captured.names]
    if missing:
        raise ValueError(f"the captured track lacks driven shape(s) {', '.join(missing)}")
    idx = [captured.names.index(n) for n in driven]
    cap = captured.weights[:, idx].astype(np.float64)
    pred = predicted.select(driven).weights.astype(np.float64)
    a = switch_weight(captured.times(), intervals, crossfade)[:, None]
    mixed = (1 - a) * cap + a * pred
    for c in catches:
        first, stop = frame_range((c.start, c.end), captured.fps)
        if c.kind == "freeze":
            mixed[first:stop] = mixed[first]
        elif c.kind == "av_shift":
            lag = int(round(shift * captured.fps))
            src = np.arange(first, stop) - lag
            mixed[first:stop] = mixed[np.clip(src, 0, None)]
        else:
            raise ValueError(f"unknown catch kind {c.kind!r}")
    weights = captured.weights.copy()
    weights[:, idx] = np.clip(mixed, 0, 1)
    return replace(captured, weights=weights, source=f"{captured.source} composed")


def overlay(track: WeightTrack, layer: WeightTrack) -> WeightTrack:
    """``track`` with ``layer``'s shapes added (or set where ``track`` lacks them), clipped to [0, 1]."""
    if layer.frames != track.frames:
        raise ValueError(f"layer has {layer.frames} frames, track {track.frames}")
    names = list(track.names) + [n for n in layer.names if n not in track.names]
    w = np.zeros((track.frames, len(names)), np.float32)
    w[:, :len(track.names)] = track.weights
    for j, n in enumerate(layer.names):
        k = names.index(n)
        w[:, k] = np.clip(w[:, k] + layer.weights[:, j], 0, 1)
    return replace(track, weights=w, names=tuple(names))


def merge_conditions(tracks: Sequence[WeightTrack], intervals: Sequence[Interval], labels: Sequence[int],
                     crossfade: float) -> WeightTrack:
    """One predicted track showing, around each interval (its crossfades included), the track of
    that interval's condition (``labels[k]`` indexes ``tracks``); ``tracks[0]`` elsewhere, where
    the switch weight is 0. With one track, that track."""
    if len(tracks) == 1 or not labels:
        return tracks[0]
    out = tracks[0].weights.copy()
    fps = tracks[0].fps
    for (a, b), c in zip(intervals, labels, strict=True):
        first, stop = frame_range((a - crossfade / 2, b + crossfade / 2), fps)
        out[max(first, 0):stop] = tracks[c].weights[max(first, 0):stop]
    return replace(tracks[0], weights=out, source="predicted (conditions)")


# --- one planned stimulus ---

@dataclass(frozen=True, eq=False)
class Composed:
    """What one stimulus shows: weights (all shapes), predicted track, head poses and sound."""

    planned: object  # stimuli.build_plan.Planned
    captured: WeightTrack
    predicted: WeightTrack
    shown: WeightTrack
    poses: np.ndarray  # (frames, 4, 4) head poses
    mix: np.ndarray  # float32 mono at stimuli.composition.sources.MIX_RATE
    rig_weights: np.ndarray  # (frames, rig shapes): what is rendered, computed once


def compose_stimulus(plan_, p, predicted: WeightTrack | Sequence[WeightTrack]) -> Composed:
    """The composed track of planned stimulus ``p`` (a :class:`stimuli.build_plan.Planned` of ``plan_``),
    with the idle layer (the same blinks and head motion in every version of the clip).
    ``predicted``: the clip's track from each condition, in the study's order (or the one track)."""
    m = p.material
    sched = p.clip.schedule
    if not isinstance(predicted, WeightTrack) and len(predicted) == 1:
        predicted = predicted[0]
    if not isinstance(predicted, WeightTrack):
        driven = list(plan_.driven)
        predicted = merge_conditions([t.select(driven) for t in predicted], p.schedule.predicted,
                                     p.schedule.conditions, sched.crossfade)
    shown = compose(m.captured, predicted, plan_.driven, p.schedule.predicted, sched.crossfade, p.schedule.catch,
                    shift=sched.catch_shift)
    return with_idle(plan_, p, shown, predicted)


def with_idle(plan_, p, shown: WeightTrack, predicted: WeightTrack, stimulus=None) -> Composed:
    """``shown`` with the idle layer of planned stimulus ``p``'s clip (the same blinks and head
    motion in every version and rendering of the clip: drawn from the clip's seed); ``stimulus``:
    what the result is of (default ``p``; a whole-clip rendering: ``stimuli.composition.renderings``)."""
    from stimuli.composition.idle import blink_track, synthetic_head_motion

    m = p.material
    idle_rng = np.random.default_rng(np.random.SeedSequence((*p.seed, 1)))  # same for every version
    blinks = blink_track(m.frames, m.fps, plan_.study.idle, idle_rng)
    shown = overlay(shown, blinks)
    poses = m.head if m.head is not None else synthetic_head_motion(m.frames, m.fps, plan_.study.idle, idle_rng)
    return Composed(stimulus if stimulus is not None else p, m.captured, predicted, shown, poses, m.mix,
                    rig_weights(plan_.rig, shown))


def rig_weights(rig, track: WeightTrack) -> np.ndarray:
    """(frames, rig shapes) weights for a track; shapes the rig lacks are dropped (checked to be 0)."""
    names = [n for n in track.names if rig.supports(n)]
    return (track.select(names).weights @ rig.shape_matrix(names)).astype(np.float32)
