"""Building a study: validate everything, draw schedules, compose, render, encode, bundle.

:func:`plan` loads and checks every input before anything is rendered (files, frame rates,
lengths, shapes the rig or model lacks, schedule constraints) and raises one
:class:`~stimuli.study.StudyError` listing every problem. :func:`build` then renders what is not
already in the build's cache and writes the bundle and key (formats: :mod:`stimuli.bundle`).

Incremental: a rendered clip is stored under ``OUT/cache/renders/<digest>.mp4`` where the digest
covers everything its pixels and sound depend on (composed weights, head motion, mix, rig,
render and encode settings, renderer version), and a prediction under
``OUT/cache/predictions/<digest>.npz`` (checkpoint and voice); an unchanged clip is reused, a
changed input re-renders exactly the clips it reaches. Every file is written to a temporary name
and renamed when complete; the bundle is staged beside the old one and swapped in at the end.

Rebuilding into a folder whose bundle has other stimuli is refused unless ``replace=True``:
participants' logs refer to the old stimuli, so the old key is then kept in ``key/archive/``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from model.files import atomic_path, write_text_atomic
from model.tracks import WeightTrack, load_npz, save_npz

from . import bundle as fmt
from .compose import compose, overlay, transition_zones
from .idle import BLINK_SHAPES, blink_track, synthetic_head_motion
from .schedule import ScheduleError, VersionSchedule, draw_versions, latin_square
from .sources import ClipMaterial, LoadedTake, SourceError, clip_material, load_take
from .study import ClipSpec, Study, StudyError, load_study

log = logging.getLogger(__name__)

#: Bump when rendering or encoding changes what a clip looks like, so cached renders are redone.
RENDERER_VERSION = 1
FIXED_MTIME = 946684800  # 2000-01-01: every bundle file gets it, so mtimes reveal no build order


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
    seed: tuple[int, ...]


@dataclass(frozen=True, eq=False)
class Plan:
    study: Study
    rig: object
    checkpoint: object
    driven: tuple[str, ...]
    stimuli: tuple[Planned, ...]
    takes: dict[str, LoadedTake]


@dataclass
class BuildReport:
    out: Path
    rendered: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    frames_rendered: int = 0

    @property
    def manifest(self) -> Path:
        return self.out / "bundle" / "manifest.json"

    @property
    def key(self) -> Path:
        return self.out / "key" / "key.json"


def stimulus_id(study: Study, item: str, version: int) -> str:
    """Opaque id of a stimulus: a digest of study id, seed, item and version (not of the schedule)."""
    return "s" + hashlib.sha256(f"{study.study_id}|{study.seed}|{item}|{version}".encode()).hexdigest()[:12]


def _driven_shapes(study: Study, checkpoint) -> tuple[str, ...]:
    from model.shapes import canonical_names, shape_set

    spec = study.driven_shapes
    if spec == "model":
        return tuple(checkpoint.shapes)
    return shape_set(spec) if isinstance(spec, str) else canonical_names(spec, where="driven_shapes")


def plan(study: Study | str | os.PathLike) -> Plan:
    """Load and check every input of a study and draw its schedules; renders nothing."""
    from model import load_rig
    from model.audio import load_audio
    from model.checkpoint import load_checkpoint

    if not isinstance(study, Study):
        study = load_study(study)
    problems: list[str] = []

    def attempt(what, fn):
        try:
            return fn()
        except (ValueError, KeyError, OSError) as exc:
            problems.append(f"{what}: {exc}")
            return None

    rig = attempt(f"rig {study.rig}", lambda: load_rig(study.rig))
    checkpoint = attempt("model", lambda: load_checkpoint(study.model))
    driven: tuple[str, ...] = ()
    if checkpoint is not None:
        driven = attempt("driven_shapes", lambda: _driven_shapes(study, checkpoint)) or ()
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
    used = {c.take for c in study.clips + ((study.practice,) if study.practice else ())}
    takes = {}
    for name in sorted(used):
        if name in study.takes:
            t = attempt(f"takes.{name}", lambda name=name: load_take(study.takes[name], study.data_dir, rig))
            if t is not None:
                takes[name] = t
    others = {}
    stimuli: list[Planned] = []
    entries = [(c, False, k) for k, c in enumerate(study.clips)]
    if study.practice:
        entries.append((study.practice, True, len(study.clips)))
    for clip, practice, k in entries:
        if clip.take not in takes:
            continue
        other = None
        if clip.other_audio is not None:
            if clip.other_audio not in others:
                others[clip.other_audio] = attempt(f"{clip.where}.other_audio", lambda c=clip: load_audio(c.other_audio))
            other = others[clip.other_audio]
            if other is None:
                continue
        crossfade = clip.schedule.crossfade
        material = attempt(clip.where, lambda: clip_material(clip, takes[clip.take], other, study.render.fps, crossfade))
        if material is None:
            continue
        _check_captured_shapes(material, rig, driven, clip.where, problems)
        versions = 1 if practice else study.versions
        seed = (int(study.seed), int(k))
        try:
            speech = [(a, b) for speaker, a, b in material.segments if speaker == "avatar"]
            schedules = draw_versions(material.duration, clip.schedule, versions, seed, catch_within=speech)
        except ScheduleError as exc:
            problems.append(f"{clip.where} ({clip.name}, {material.duration:.2f} s): {exc}")
            continue
        item = f"p{1:02d}" if practice else f"c{k + 1:02d}"
        for s in schedules:
            stimuli.append(Planned(stimulus_id(study, item, s.version), item, clip, s.version, practice, material,
                                   s, seed))
    if problems:
        raise StudyError(study.path, problems)
    return Plan(study, rig, checkpoint, tuple(driven), tuple(stimuli), takes)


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


# --- digests and caches ---

def _digest(*parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(str(p.dtype).encode() + str(p.shape).encode())
            h.update(np.ascontiguousarray(p).tobytes())
        else:
            h.update(json.dumps(p, sort_keys=True, default=str).encode())
        h.update(b"\x00")
    return h.hexdigest()


def _checkpoint_digest(checkpoint) -> str:
    from model.provenance import sha256_file

    return sha256_file(checkpoint.path) if checkpoint.path else "bundled"


def predicted_track(plan_: Plan, material: ClipMaterial, cache: Path) -> WeightTrack:
    """The model's prediction from the clip's avatar voice (cached by checkpoint and voice)."""
    from model.predict import predict_audio

    key = _digest("prediction", _checkpoint_digest(plan_.checkpoint), material.voice.samples, material.voice.sr,
                  material.frames)
    path = cache / "predictions" / f"{key}.npz"
    if path.is_file():
        return load_npz(path)
    track = predict_audio(plan_.checkpoint, material.voice, frames=material.frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    save_npz(track, path)
    return track


@dataclass(frozen=True, eq=False)
class Composed:
    """What one stimulus shows: weights (all shapes), predicted track, head poses and sound."""

    planned: Planned
    captured: WeightTrack
    predicted: WeightTrack
    shown: WeightTrack
    poses: np.ndarray
    mix: np.ndarray
    rig_weights: np.ndarray  # (frames, rig shapes): what is rendered, computed once


def compose_stimulus(plan_: Plan, p: Planned, predicted: WeightTrack) -> Composed:
    """Composed track with the idle layer, and head poses, for one planned stimulus."""
    m = p.material
    sched = p.clip.schedule
    shown = compose(m.captured, predicted, plan_.driven, p.schedule.predicted, sched.crossfade, p.schedule.catch,
                    shift=sched.catch_shift)
    idle_rng = np.random.default_rng(np.random.SeedSequence((*p.seed, 1)))  # same for every version
    blinks = blink_track(m.frames, m.fps, plan_.study.idle, idle_rng)
    shown = overlay(shown, blinks)
    poses = m.head if m.head is not None else synthetic_head_motion(m.frames, m.fps, plan_.study.idle, idle_rng)
    return Composed(p, m.captured, predicted, shown, poses, m.mix, rig_weights(plan_.rig, shown))


def rig_weights(rig, track: WeightTrack) -> np.ndarray:
    """(frames, rig shapes) weights for a track; shapes the rig lacks are dropped (checked to be 0)."""
    names = [n for n in track.names if rig.supports(n)]
    return (track.select(names).weights @ rig.shape_matrix(names)).astype(np.float32)


def render_digest(plan_: Plan, c: Composed) -> str:
    st = plan_.study
    return _digest("render", RENDERER_VERSION, plan_.rig.fingerprint.sha256, asdict(replace(st.render, workers=0)),
                   asdict(st.encode), c.rig_weights, c.poses.astype(np.float32), c.mix)


def render_stimulus(plan_: Plan, c: Composed, path: Path, pool, *, progress: bool = True) -> None:
    """Render (with a :class:`~stimuli.render.RenderPool`) and encode one stimulus to ``path``
    (written under a temporary name first)."""
    from tqdm.auto import tqdm

    from .encode import write_mp4
    from .sources import MIX_RATE

    st = plan_.study
    w = c.rig_weights
    frames = pool.frames(w, c.poses)
    bar = tqdm(frames, total=len(w), unit="frame", desc=f"rendering {c.planned.id}", disable=not progress, leave=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        write_mp4(tmp, bar, len(w), st.render.fps, c.mix, MIX_RATE, st.encode)


# --- bundle and key ---

def _stimulus_record(p: Planned, path: Path, bundle_file: str) -> dict:
    m = p.material
    return {"id": p.id, "item": p.item, "file": bundle_file, "duration_s": round(m.duration, 6), "frames": m.frames,
            "fps": m.fps, "sha256": fmt.sha256_path(path), "bytes": path.stat().st_size}


def _key_record(p: Planned) -> dict:
    m, fps, s = p.material, p.material.fps, p.schedule
    params = p.clip.schedule
    return {"id": p.id, "item": p.item, "clip": p.clip.name, "version": p.version, "practice": p.practice,
            "duration_s": round(m.duration, 6), "frames": m.frames, "fps": fps, "seed": list(p.seed),
            "schedule": params.as_dict(),
            "predicted": [fmt.interval_record(a, b, fps) for a, b in s.predicted],
            "transitions": [fmt.interval_record(a, b, fps) for a, b in transition_zones(s.predicted, params.crossfade)],
            "catch": [{**fmt.interval_record(c.start, c.end, fps), "kind": c.kind} for c in s.catch],
            "segments": [{"speaker": sp, "start_s": round(a, 6), "end_s": round(b, 6)} for sp, a, b in m.segments]}


def _created_by() -> dict:
    from importlib.metadata import version

    from model import __version__

    return {"package": "facestudy", "version": __version__, "pyrender": version("pyrender"), "av": version("av")}


def _refuse_other_build(out: Path, digests: dict[str, str]) -> None:
    """Before rendering: refuse if ``out`` holds a bundle built from other inputs (its key's render
    digests differ), so that a mistaken build neither renders for nothing nor replaces stimuli
    that sessions may already have used."""
    key = out / "key" / "key.json"
    if not (out / "bundle" / "manifest.json").is_file() or not key.is_file():
        return
    try:
        old = {s["id"]: s.get("render_digest") for s in json.loads(key.read_text())["stimuli"]}
    except (ValueError, KeyError):
        old = None
    if old != digests:
        raise FileExistsError(
            f"{out / 'bundle'} holds a build of other stimuli (its inputs or settings differ from this study's); "
            "sessions run with it need its key. Build into a new folder, or pass --replace to replace it "
            f"(its key is kept in {out / 'key' / 'archive'})")


def write_bundle(plan_: Plan, renders: dict[str, Path], out: Path, *, replace_existing: bool = False,
                 digests: dict[str, str] | None = None) -> None:
    """Stage ``OUT/bundle`` and ``OUT/key`` from rendered files and swap them in."""
    st = plan_.study
    created = _created_by()
    records, practice, checksums = [], None, {}
    for p in plan_.stimuli:
        rec = _stimulus_record(p, renders[p.id], f"clips/{p.id}.mp4")
        checksums[p.id] = rec["sha256"]
        if p.practice:
            practice = rec
        else:
            records.append(rec)
    set_id = fmt.stimulus_set_id(records + ([practice] if practice else []))
    items = sorted({p.item for p in plan_.stimuli if not p.practice})
    square = latin_square(len(items), st.versions)
    by_item_version = {(p.item, p.version): p.id for p in plan_.stimuli if not p.practice}
    groups = [{"group": g + 1, "stimuli": [by_item_version[(item, v)] for item, v in zip(items, row)]}
              for g, row in enumerate(square)]
    manifest = {"format": fmt.MANIFEST_FORMAT, "schema_version": fmt.SCHEMA_VERSION, "study_id": st.study_id,
                "stimulus_set": set_id, "created_by": created, "width": st.render.width, "height": st.render.height,
                "fps": st.render.fps, "stimuli": sorted(records, key=lambda r: r["id"]), "groups": groups,
                "practice": practice, "instructions": st.instructions, "consent": st.consent,
                "session": asdict(st.session)}
    key = {"format": fmt.KEY_FORMAT, "schema_version": fmt.SCHEMA_VERSION, "study_id": st.study_id,
           "stimulus_set": set_id, "seed": st.seed, "versions": st.versions, "created_by": created,
           "study_file": str(st.path),
           "inputs": {"model": {"path": str(plan_.checkpoint.path), "sha256": _checkpoint_digest(plan_.checkpoint)},
                      "rig": plan_.rig.fingerprint.as_dict(),
                      "takes": {n: t.fingerprint.as_dict() for n, t in sorted(plan_.takes.items())}},
           "driven_shapes": list(plan_.driven),
           "settings": {"render": asdict(st.render), "encode": asdict(st.encode), "idle": asdict(st.idle)},
           "latin_square": square, "groups": groups,
           "stimuli": [{**_key_record(p), "sha256": checksums[p.id], "render_digest": (digests or {}).get(p.id)}
                       for p in plan_.stimuli]}
    bundle_dir, key_dir = out / "bundle", out / "key"
    old = bundle_dir / "manifest.json"
    if old.is_file():
        try:
            old_set = json.loads(old.read_text())["stimulus_set"]
        except (ValueError, KeyError):
            old_set = None
        if old_set != set_id:
            if not replace_existing:
                raise FileExistsError(
                    f"{bundle_dir} holds another build of stimuli (stimulus set {str(old_set)[:12]}...); sessions run "
                    "with it need its key. Build into a new folder, or pass --replace to replace it (its key is "
                    f"kept in {key_dir / 'archive'})")
            if (key_dir / "key.json").is_file():
                (key_dir / "archive").mkdir(parents=True, exist_ok=True)
                shutil.copy2(key_dir / "key.json", key_dir / "archive" / f"key-{str(old_set)[:16]}.json")
    staging = out / f"bundle.{os.getpid()}.part"
    shutil.rmtree(staging, ignore_errors=True)
    try:
        (staging / "clips").mkdir(parents=True)
        for p in plan_.stimuli:
            target = staging / "clips" / f"{p.id}.mp4"
            try:
                os.link(renders[p.id], target)
            except OSError:
                shutil.copyfile(renders[p.id], target)
        (staging / "manifest.json").write_text(json.dumps(manifest, indent=2))
        for f in [*(staging / "clips").iterdir(), staging / "manifest.json"]:
            os.utime(f, (FIXED_MTIME, FIXED_MTIME))
        key_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(key_dir / "key.json", json.dumps(key, indent=2))
        retired = out / f"bundle.{os.getpid()}.old"
        if bundle_dir.exists():
            os.replace(bundle_dir, retired)
        os.replace(staging, bundle_dir)
        shutil.rmtree(retired, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def build(study_path, out, *, replace_existing: bool = False, progress: bool = True, previews: bool = True,
          workers: int | None = None) -> BuildReport:
    """Build the study at ``study_path`` into ``out`` (see the module docstring)."""
    out = Path(out)
    report = BuildReport(out)
    t0 = time.perf_counter()
    study = load_study(study_path)
    if workers is not None:
        study = replace(study, render=replace(study.render, workers=workers))
    p = plan(study)
    report.seconds["plan"] = time.perf_counter() - t0
    cache = out / "cache"
    composed: dict[str, Composed] = {}
    renders: dict[str, Path] = {}
    t1 = time.perf_counter()
    predictions: dict[str, WeightTrack] = {}
    for s in p.stimuli:
        if s.clip.where not in predictions:
            predictions[s.clip.where] = predicted_track(p, s.material, cache)
        composed[s.id] = compose_stimulus(p, s, predictions[s.clip.where])
    report.seconds["predict+compose"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    todo = []
    digests = {s.id: render_digest(p, composed[s.id]) for s in p.stimuli}
    if not replace_existing:
        _refuse_other_build(out, digests)
    for s in p.stimuli:
        renders[s.id] = cache / "renders" / f"{digests[s.id]}.mp4"
        if renders[s.id].is_file():
            report.reused.append(s.id)
        else:
            todo.append(s)
    if todo:
        from .render import RenderPool

        with RenderPool(p.rig, study.render) as pool:
            for s in todo:
                log.info("rendering %s (%s version %d, %d frames)", s.id, s.clip.name, s.version, s.material.frames)
                render_stimulus(p, composed[s.id], renders[s.id], pool, progress=progress)
                report.rendered.append(s.id)
                report.frames_rendered += s.material.frames
    report.seconds["render"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    write_bundle(p, renders, out, replace_existing=replace_existing, digests=digests)
    report.seconds["bundle"] = time.perf_counter() - t3
    if previews:
        from .preview import write_previews

        t4 = time.perf_counter()
        write_previews(p, composed, renders, out / "key")
        report.seconds["previews"] = time.perf_counter() - t4
    _log_build(out, report)
    return report


def _log_build(out: Path, report: BuildReport) -> None:
    """Append one line per build to ``OUT/key/builds.jsonl`` (when, what was rendered or reused)."""
    import datetime

    rec = {"time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "rendered": report.rendered, "reused": report.reused, "frames_rendered": report.frames_rendered,
           "seconds": {k: round(v, 3) for k, v in report.seconds.items()}}
    with open(out / "key" / "builds.jsonl", "a") as f:
        f.write(json.dumps(rec) + "\n")


__all__ = ["build", "plan", "Plan", "Planned", "BuildReport", "StudyError", "SourceError"]
