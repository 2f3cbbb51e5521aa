"""Planning a build: every input loaded and checked, every schedule drawn, nothing rendered.

:func:`plan` loads the rig, the model, the takes and each clip's material, checks that they fit
together (frame rates, lengths, shapes the rig or model lacks, schedule constraints), draws the
counterbalanced schedules of every clip and names each stimulus. Every problem found is collected
and raised at once as one :class:`~stimuli.design.study.StudyError`, so an experimenter fixes them all in
one pass before any rendering starts (``python -m stimuli check`` stops here).

Stimulus ids are opaque: an HMAC-SHA256 of item and version under a secret drawn for each build
(:func:`stimulus_id`; the secret is kept in the key only, and a rebuild into the same folder reuses
it so that unchanged stimuli keep their ids). Nothing public (study id, seed) enters them, so the
manifest's ids reveal neither the seed nor the version labels.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
from dataclasses import dataclass

import numpy as np

from conventions.errors import FacestudyError
from stimuli.composition.idle import BLINK_SHAPES
from stimuli.composition.sources import ClipMaterial, LoadedTake, clip_material, load_take
from stimuli.design.schedule import ScheduleError, VersionSchedule, check_balanced, draw_versions
from stimuli.design.speech import balance, speaking_intervals
from stimuli.design.speech import problems as speech_problems
from stimuli.design.study import ClipSpec, Study, StudyError, load_study


@dataclass(frozen=True, eq=False)
class Planned:
    """One stimulus to build: a clip version (or the practice clip)."""

    id: str
    item: str
    clip: ClipSpec
    version: int
    practice: bool
    material: ClipMaterial
    schedule: VersionSchedule
    seed: tuple[int, ...]  # what drew the clip's schedules (the study's seed and the clip's index, and a redraw's)
    speaking: tuple[tuple[float, float], ...] = ()  # the avatar's speaking time (s; stimuli.design.speech)
    balance: object = None  # stimuli.design.speech.Balance of this version


@dataclass(frozen=True, eq=False)
class Plan:
    study: Study
    rig: object
    checkpoint: object
    driven: tuple[str, ...]
    stimuli: tuple[Planned, ...]
    takes: dict[str, LoadedTake]
    id_secret: str = ""  # the build's id secret (hex); kept in the key only
    conditions: tuple = ()  # stimuli.composition.conditions.Condition, in the study's order

    @property
    def condition_names(self) -> tuple[str, ...]:
        return tuple(c.spec.name for c in self.conditions) or tuple(c.name for c in self.study.conditions)


def new_id_secret() -> str:
    """A fresh id secret: 256 bits from the operating system's random source."""
    return secrets.token_hex(32)


def stimulus_id(id_secret: str, item: str, version: int) -> str:
    """Opaque id of a stimulus: ``"s"`` + 12 hex digits of HMAC-SHA256(secret, "item|version")."""
    return "s" + hmac.new(bytes.fromhex(id_secret), f"{item}|{version}".encode(), hashlib.sha256).hexdigest()[:12]


class _Problems(list):
    """The problems found so far; :meth:`attempt` runs a loader and records its error instead of raising."""

    def attempt(self, what: str, fn):
        try:
            return fn()
        except (FacestudyError, OSError) as exc:
            self.append(f"{what}: {exc}")
            return None


def plan(study: Study | str | os.PathLike, *, id_secret: str | None = None, cache: os.PathLike | None = None) -> Plan:
    """Load and check every input of a study, resolve its conditions (tracks read, commands run:
    their outputs cached under ``cache`` when given) and draw its schedules; renders nothing.
    ``id_secret``: the build's (default: a new one, as for ``stimuli check``, whose ids are then
    throwaway)."""
    from model import load_rig
    from model.speech.checkpoint import load_checkpoint
    from stimuli.composition.conditions import resolve_conditions

    if not isinstance(study, Study):
        study = load_study(study)
    id_secret = id_secret or new_id_secret()
    problems = _Problems()
    rig = problems.attempt(f"rig {study.rig}", lambda: load_rig(study.rig))
    checkpoint = problems.attempt("model", lambda: load_checkpoint(study.model))
    driven = _driven(study, rig, checkpoint, problems)
    takes = _takes(study, rig, problems)
    conditions = ()
    if checkpoint is not None and driven:  # also with other problems found: all of them in one list
        from pathlib import Path

        conditions = resolve_conditions(study, takes, checkpoint, driven, Path(cache) if cache else None, problems)
    stimuli: list[Planned] = []
    others: dict = {}
    entries = [(c, False, k) for k, c in enumerate(study.clips)]
    if study.practice:
        entries.append((study.practice, True, len(study.clips)))
    for clip, practice, k in entries:
        stimuli += _plan_clip(study, clip, practice, k, takes, others, rig, driven, problems, id_secret)
    if problems:
        raise StudyError(study.path, problems)
    return Plan(study, rig, checkpoint, tuple(driven), tuple(stimuli), takes, id_secret, conditions)


def _driven_shapes(study: Study, checkpoint) -> tuple[str, ...]:
    from model.shapes import canonical_names, shape_set

    spec = study.driven_shapes
    if spec == "model":
        return tuple(checkpoint.shapes)
    return shape_set(spec) if isinstance(spec, str) else canonical_names(spec, where="driven_shapes")


def _driven(study: Study, rig, checkpoint, problems: _Problems) -> tuple[str, ...]:
    """The shapes switched to the prediction, checked against the model, the rig and the idle layer."""
    driven: tuple[str, ...] = ()
    if checkpoint is not None:
        driven = problems.attempt("driven_shapes", lambda: _driven_shapes(study, checkpoint)) or ()
        missing = [n for n in driven if n not in checkpoint.shapes]
        if missing:
            problems.append(f"driven_shapes: the model does not predict {', '.join(missing)}")
        if abs(checkpoint.fps - study.render.fps) > 1e-6:
            problems.append(f"render.fps = {study.render.fps:g} but the model predicts at {checkpoint.fps:g} fps")
    if rig is not None:
        for n in (*driven, *BLINK_SHAPES):
            if not rig.supports(n):
                problems.append(f"the rig {rig.name} has no shape {n!r} (needed to drive "
                                f"{'the model' if n in driven else 'blinks'})")
    clash = [n for n in driven if n in BLINK_SHAPES]
    if clash:
        problems.append(f"driven_shapes include {', '.join(clash)}, which the idle layer animates identically "
                        "in every version; remove them")
    return driven


def _takes(study: Study, rig, problems: _Problems) -> dict[str, LoadedTake]:
    """Every take a clip uses, or a mismatched control shows, loaded (a vertex capture fitted to the rig)."""
    from stimuli.composition.conditions import mismatched_take

    used = {c.take for c in study.clips + ((study.practice,) if study.practice else ())}
    order = list(study.takes)
    for spec in study.conditions:
        if spec.source == "mismatched":
            used |= {mismatched_take(spec, t, order) for t in used if t in order}
    takes = {}
    for name in sorted(used):
        if name in study.takes:
            t = problems.attempt(f"takes.{name}", lambda name=name: load_take(study.takes[name], study.data_dir, rig,
                                                                              fps=study.render.fps))
            if t is not None:
                takes[name] = t
    return takes


def _plan_clip(study: Study, clip: ClipSpec, practice: bool, k: int, takes: dict, others: dict, rig, driven,
               problems: _Problems, id_secret: str) -> list[Planned]:
    """The stimuli of one clip (its versions, or the practice clip), or [] with the problems recorded."""
    from model.data.audio import load_audio

    if clip.take not in takes:
        return []
    other = None
    if clip.other_audio is not None:
        if clip.other_audio not in others:
            others[clip.other_audio] = problems.attempt(f"{clip.where}.other_audio",
                                                        lambda: load_audio(clip.other_audio))
        other = others[clip.other_audio]
        if other is None:
            return []
    material = problems.attempt(clip.where, lambda: clip_material(clip, takes[clip.take], other, study.render.fps,
                                                                  clip.schedule.crossfade))
    if material is None:
        return []
    _check_captured_shapes(material, rig, driven, clip.where, problems)
    versions = 1 if practice else study.versions
    seed = (int(study.seed), int(k))
    n_cond = len(study.conditions)
    try:
        if not practice and clip.schedule.count is not None:
            check_balanced(clip.schedule.count, n_cond, "schedule")
        turns = [(a, b) for speaker, a, b in material.segments if speaker == "avatar"]
        speaking = tuple(speaking_intervals(material.voice, material.segments))
        schedules, seed, balances = _draw(material, clip, versions, seed, turns, speaking,
                                          tuple(c.name for c in study.conditions), practice)
        if not practice and n_cond > 1:
            check_balanced(len(schedules[0].predicted), n_cond, "schedule")
    except ScheduleError as exc:
        problems.append(f"{clip.where} ({clip.name}, {material.duration:.2f} s): {exc}")
        return []
    item = f"p{1:02d}" if practice else f"c{k + 1:02d}"
    return [Planned(stimulus_id(id_secret, item, s.version), item, clip, s.version, practice, material, s, seed,
                    speaking, b) for s, b in zip(schedules, balances, strict=True)]


#: Draws of a clip's schedules tried for the speech balance before the clip is refused.
MAX_DRAWS = 200


def _draw(material, clip: ClipSpec, versions: int, seed: tuple[int, ...], turns, speaking, names, practice: bool):
    """(the clip's schedules, the seed that drew them, each version's speech balance): the first
    draw whose every version meets the speech balance (:mod:`stimuli.design.speech`), the k-th draw from
    ``(*seed, k)`` (the first from ``seed`` itself); the practice clip takes the first draw."""
    params, dur = clip.schedule, material.duration
    names = tuple(names) or ("model",)
    best = None
    for k in range(1 if practice else MAX_DRAWS):
        s = seed if k == 0 else (*seed, k)
        try:
            schedules = draw_versions(dur, params, versions, s, catch_within=turns, conditions=len(names))
        except ScheduleError:
            if k == 0:
                raise  # the constraints themselves (said as before any redraw)
            continue  # this redraw left no room for a catch interval: draw again
        balances = [balance(v, names, speaking, dur, params) for v in schedules]
        bad = [] if practice else [p for b in balances for p in speech_problems(b, params)]
        if not bad:
            return schedules, s, balances
        if best is None or len(bad) < len(best):
            best = bad
    raise ScheduleError(f"no schedule in {MAX_DRAWS} draws meets the speech balance (stimuli.design.speech); the "
                        f"closest: {'; '.join(best)}. Loosen schedule.speech_balance, set "
                        "schedule.listening_majority = true, or choose a clip with more speaking time")


def _check_captured_shapes(material: ClipMaterial, rig, driven, where: str, problems: list[str]) -> None:
    if rig is None:
        return
    track = material.captured
    for n in driven:
        if n not in track.names:
            problems.append(f"{where}: the captured track has no {n!r}, which the model drives")
    for j, n in enumerate(track.names):
        if not rig.supports(n) and np.any(track.weights[:, j] > 0):
            problems.append(f"{where}: the captured track moves {n!r}, which the rig {rig.name} lacks")
