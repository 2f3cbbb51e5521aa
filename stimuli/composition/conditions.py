"""Conditions: the animation systems a study compares, each a source of predicted tracks.

A study's ``[conditions.NAME]`` tables (:class:`stimuli.design.study.ConditionSpec`) name the sources;
without them there is one condition, ``model``, the study's model, and a study builds exactly as
before conditions existed. Each predicted interval of a schedule belongs to one condition
(:mod:`stimuli.design.schedule`); the composed face shows that condition's track inside the interval.

Sources:

- ``model``: this project's model, predicting each clip from the clip's avatar voice (cached by
  checkpoint and voice, :func:`stimuli.cache.predicted_track`).
- ``ridge``: the ridge-regression baseline on the model's features (:mod:`model.speech.ridge`), from the
  clip's avatar voice.
- ``tracks``: a precomputed track per take (:func:`model.tracks.formats.read_track`).
- ``command``: a program run once per take's audio; its output is read as a track and cached
  under ``OUT/cache/conditions/`` by the command, the audio and the output format; its exit status,
  run time and the end of its stderr go to the build log.
- ``mismatched``: a positive control, another take's speech motion (its capture, or the model's
  prediction of its audio) shown with this take's voice.

Take-long tracks are resampled to the study's frame rate and must cover their take: up to
:data:`TOLERANCE_FRAMES` frames shorter (the last frame is held) or longer (trimmed); they must
carry every driven shape, with finite weights in [0, 1]. Every such problem is reported, naming
condition and take, when the study is planned, before anything is rendered.
"""

from __future__ import annotations

import logging
import shlex
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from conventions.errors import FacestudyError, InputError
from conventions.files import atomic_path
from model.tracks.track import WeightTrack
from stimuli.design.study import ConditionSpec

log = logging.getLogger(__name__)

#: How many frames (at the study's rate) a take-long track may be shorter or longer than its take.
TOLERANCE_FRAMES = 3
STDERR_TAIL = 2000  # characters of a command's stderr kept in the build log


class ConditionError(InputError):
    """A condition whose tracks are missing, malformed or do not fit their takes."""


@dataclass(frozen=True, eq=False)
class Condition:
    """A condition ready to compose: its take-long tracks (by the clip's take) or its checkpoint."""

    spec: ConditionSpec
    checkpoint: object | None = None  # sources "model" and "ridge"
    ridge: object | None = None  # source "ridge": a model.speech.ridge.RidgeModel
    tracks: dict[str, WeightTrack] = field(default_factory=dict)  # take -> track at the study's fps
    runs: tuple[dict, ...] = ()  # source "command": one record per take (the build log's)

    @property
    def name(self) -> str:
        return self.spec.name


def mismatched_take(spec: ConditionSpec, take: str, takes: list[str]) -> str:
    """The take whose speech a mismatched control shows with ``take``'s voice: ``spec.take``, or
    the next take of the study file after ``take``, cyclically."""
    if spec.take is not None and spec.take != take:
        return spec.take
    others = takes[takes.index(take) + 1:] + takes[:takes.index(take)]
    if not others:
        raise ConditionError(f"{spec.where}: take {take!r} has no other take to show")
    return others[0]


def fit_to_take(track: WeightTrack, frames: int, fps: float, driven, where: str) -> WeightTrack:
    """``track`` at ``fps`` with exactly ``frames`` frames (see :data:`TOLERANCE_FRAMES`),
    restricted to the ``driven`` shapes."""
    missing = [n for n in driven if n not in track.names]
    if missing:
        raise ConditionError(f"{where}: the track has no {', '.join(missing)} (driven shapes; it has "
                             f"{', '.join(track.names)})")
    t = track.select(driven).resample(fps)
    if abs(t.frames - frames) > TOLERANCE_FRAMES:
        raise ConditionError(f"{where}: the track lasts {t.duration:.3f} s ({t.frames} frames at {fps:g} fps) but "
                             f"the take {frames / fps:.3f} s ({frames} frames); a track must cover its take to "
                             f"within {TOLERANCE_FRAMES} frames")
    if t.frames < frames:
        w = np.concatenate([t.weights, np.repeat(t.weights[-1:], frames - t.frames, axis=0)])
    else:
        w = t.weights[:frames]
    return replace(t, weights=w, aux={})


def run_command(spec: ConditionSpec, take, cache: Path | None) -> tuple[WeightTrack, dict]:
    """Run ``spec.command`` on ``take``'s audio (or reuse its cached output); the track and a
    record of the run for the build log."""
    import soundfile as sf

    from model.tracks.formats import read_track
    from stimuli.cache import digest

    where = f"{spec.where}, take {take.name!r}"
    key = digest("command", spec.command, spec.output, take.audio.samples, take.audio.sr)
    cached = cache / "conditions" / f"{key}.{spec.output}" if cache is not None else None
    record = {"condition": spec.name, "take": take.name, "command": spec.command}
    if cached is not None and cached.is_file():
        return _read(read_track, cached, where), {**record, "cached": True}
    with tempfile.TemporaryDirectory(prefix="facestudy-cmd-") as tmp:
        audio, out = Path(tmp) / f"{take.name}.wav", Path(tmp) / f"{take.name}.{spec.output}"
        sf.write(audio, take.audio.samples, take.audio.sr, subtype="PCM_16")
        argv = [a.format(audio=str(audio), out=str(out)) for a in shlex.split(spec.command)]
        t0 = time.perf_counter()
        try:
            done = subprocess.run(argv, capture_output=True, text=True, timeout=spec.timeout_s, check=False)
        except FileNotFoundError:
            raise ConditionError(f"{where}: command not found: {argv[0]!r}") from None
        except subprocess.TimeoutExpired:
            raise ConditionError(f"{where}: the command did not finish within {spec.timeout_s:g} s "
                                 f"(timeout_s): {spec.command}") from None
        record.update(cached=False, exit_status=done.returncode, seconds=round(time.perf_counter() - t0, 3),
                      stderr=done.stderr[-STDERR_TAIL:])
        log.info("%s: %s exited with %d in %.1f s", where, argv[0], done.returncode, record["seconds"])
        if done.returncode != 0:
            raise ConditionError(f"{where}: the command exited with status {done.returncode}: "
                                 f"{done.stderr.strip()[-300:] or '(no stderr)'}")
        if not out.is_file() or out.stat().st_size == 0:
            raise ConditionError(f"{where}: the command exited with status 0 but wrote nothing to {{out}} "
                                 f"({out.name})")
        track = _read(read_track, out, where)
        if cached is not None:
            cached.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(cached) as dst:
                shutil.copyfile(out, dst)
    return track, record


def _read(reader, path: Path, where: str, **kw) -> WeightTrack:
    try:
        return reader(path, **kw)
    except FacestudyError as exc:
        raise ConditionError(f"{where}: {exc}") from None


def take_prediction(checkpoint, take, cache: Path | None) -> WeightTrack:
    """The model's prediction of a whole take's audio (cached by checkpoint and audio)."""
    from model.speech.predict import predict_audio
    from model.tracks.track import load_npz, save_npz
    from stimuli.cache import checkpoint_digest, digest

    frames = take.track.frames
    key = digest("take prediction", checkpoint_digest(checkpoint), take.audio.samples, take.audio.sr, frames)
    path = cache / "predictions" / f"{key}.npz" if cache is not None else None
    if path is not None and path.is_file():
        return load_npz(path)
    track = predict_audio(checkpoint, take.audio, frames=frames)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_npz(track, path)
    return track


def resolve_conditions(study, takes: dict, checkpoint, driven, cache: Path | None, problems) -> tuple[Condition, ...]:
    """Every condition of ``study`` with its tracks loaded, run or predicted for the ``takes`` the
    clips use (``takes``: name -> :class:`stimuli.composition.sources.LoadedTake`, including the takes a
    mismatched control shows). Problems are appended to ``problems`` (a
    :class:`stimuli.build_plan._Problems`), one per condition and take."""
    from model.speech.checkpoint import load_checkpoint
    from model.tracks.formats import read_track

    fps = study.render.fps
    used = sorted({c.take for c in (*study.clips, *((study.practice,) if study.practice else ())) if c.take in takes})
    order = [t for t in study.takes if t in takes]
    out = []
    for spec in study.conditions:
        if spec.source == "model":
            cp = checkpoint
            if spec.model is not None:
                cp = problems.attempt(spec.where, lambda spec=spec: load_checkpoint(spec.model))
                if cp is not None:
                    lacking = [n for n in driven if n not in cp.shapes]
                    if lacking:
                        problems.append(f"{spec.where}: the model does not predict {', '.join(lacking)}")
                    if abs(cp.fps - fps) > 1e-6:
                        problems.append(f"{spec.where}: the model predicts at {cp.fps:g} fps, the study renders at "
                                        f"{fps:g} fps")
            out.append(Condition(spec, checkpoint=cp))
            continue
        if spec.source == "ridge":
            out.append(Condition(spec, checkpoint=checkpoint, ridge=_ridge(spec, checkpoint, driven, problems)))
            continue
        tracks, runs = {}, []
        for name in used:
            take = takes[name]
            where = f"{spec.where}, take {name!r}"

            def load(spec=spec, take=take, where=where, runs=runs):
                if spec.source == "tracks":
                    raw = _read(read_track, spec.tracks[take.name], where, fps=spec.fps)
                elif spec.source == "command":
                    raw, rec = run_command(spec, take, cache)
                    runs.append(rec)
                else:  # mismatched
                    other = takes[mismatched_take(spec, take.name, order)]
                    if spec.of == "capture":
                        return other.track.select(driven)
                    if checkpoint is None:
                        return None
                    return take_prediction(checkpoint, other, cache).select(driven)
                return fit_to_take(raw, take.track.frames, fps, driven, where)

            try:
                track = load()
            except (FacestudyError, OSError) as exc:
                problems.append(str(exc) if str(exc).startswith(spec.where) else f"{where}: {exc}")
                continue
            if track is not None:
                tracks[name] = track
        out.append(Condition(spec, tracks=tracks, runs=tuple(runs)))
    return tuple(out)


def _ridge(spec: ConditionSpec, checkpoint, driven, problems):
    """The ridge baseline of a condition, checked to fit the study's model and driven shapes."""
    from model.speech.ridge import load_ridge
    from stimuli.cache import checkpoint_digest

    try:
        r = load_ridge(spec.ridge)
    except (FacestudyError, OSError) as exc:
        problems.append(f"{spec.where}: {exc}")
        return None
    if checkpoint is not None and r.checkpoint_sha256 != checkpoint_digest(checkpoint):
        problems.append(f"{spec.where}: the ridge baseline was fitted for another model's features (checkpoint "
                        f"{r.checkpoint_sha256[:12]}); fit one for this model with python -m model fit-ridge")
    lacking = [n for n in driven if n not in r.shapes]
    if lacking:
        problems.append(f"{spec.where}: the ridge baseline does not predict {', '.join(lacking)}")
    return r


def clip_prediction(cond: Condition, planned, cache: Path) -> WeightTrack:
    """The condition's track on a planned stimulus's clip timeline."""
    from stimuli.cache import predicted_track
    from stimuli.composition.sources import clip_track

    m = planned.material
    if cond.spec.source == "model":
        return predicted_track(cond.checkpoint, m, cache)
    if cond.spec.source == "ridge":
        return cond.ridge.predict(cond.checkpoint, m.voice, frames=m.frames)
    track = clip_track(planned.clip, cond.tracks[planned.clip.take], m.fps, planned.clip.schedule.crossfade,
                       wrap=cond.spec.source == "mismatched", where=f"{cond.spec.where}, {planned.clip.where}")
    return replace(track, source=f"{cond.name} {planned.clip.name}")
