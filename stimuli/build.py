"""Building a study: plan, predict and compose, render what the cache lacks, assemble the bundle.

:func:`build` runs the steps, each in its own module: :mod:`stimuli.build_plan` (load and check every
input, draw the schedules; one :class:`~stimuli.design.study.StudyError` lists every problem before
anything is rendered), :mod:`stimuli.cache` (predictions and renders stored under digests of what
they depend on, so an unchanged clip is reused), :mod:`stimuli.composition.compose` (what each stimulus
shows), :mod:`stimuli.rendering.render` and :mod:`stimuli.rendering.encode` (the clip files) and
:mod:`stimuli.composition.renderings` (the judged tests' whole-clip renderings and pairs),
:mod:`stimuli.assemble` (bundle and key, staged and swapped in; a folder that holds another build
is refused unless ``replace_existing``). Every file is written under a temporary name and renamed
when complete.

**Build log** ``OUT/key/builds.jsonl``: one JSON line appended per build::

    time (UTC, ISO 8601), rendered [stimulus ids], reused [stimulus ids], frames_rendered,
    seconds {plan, predict+compose, render, bundle, previews},
    commands [{condition, take, command, cached, exit_status, seconds, stderr (its last 2000
    characters)}]   (only when a command condition ran or was reused)
"""

from __future__ import annotations

import datetime
import json
import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from conventions.files import atomic_path
from stimuli.assemble import check_replaceable, existing_id_secret, write_bundle
from stimuli.build_plan import Plan, Planned, plan
from stimuli.cache import predicted_track, render_digest, render_path
from stimuli.composition.compose import Composed, compose_stimulus
from stimuli.composition.renderings import (
    TestsPlan,
    WholeClip,
    compose_whole,
    make_pair,
    pair_digest,
    pair_path,
    plan_tests,
)
from stimuli.composition.sources import SourceError
from stimuli.design.study import StudyError, load_study

log = logging.getLogger(__name__)


@dataclass
class BuildReport:
    out: Path
    rendered: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    frames_rendered: int = 0
    commands: list[dict] = field(default_factory=list)  # runs of command conditions (stimuli.composition.conditions)

    @property
    def manifest(self) -> Path:
        return self.out / "bundle" / "manifest.json"

    @property
    def key(self) -> Path:
        return self.out / "key" / "key.json"


def render_stimulus(plan_: Plan, c: Composed, path: Path, pool, *, progress: bool = True) -> None:
    """Render (with a :class:`~stimuli.rendering.render.RenderPool`) and encode one stimulus to ``path``
    (written under a temporary name first)."""
    from tqdm.auto import tqdm

    from stimuli.composition.sources import MIX_RATE
    from stimuli.rendering.encode import write_mp4

    st = plan_.study
    w = c.rig_weights
    frames = pool.frames(w, c.poses)
    bar = tqdm(frames, total=len(w), unit="frame", desc=f"rendering {c.planned.id}", disable=not progress, leave=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        write_mp4(tmp, bar, len(w), st.render.fps, c.mix, MIX_RATE, st.encode)


def compose_all(p: Plan, cache: Path, tests: TestsPlan | None = None) -> dict[str, Composed]:
    """Every planned stimulus (and every whole-clip rendering of ``tests``) composed; each clip's
    prediction from each condition computed (or read from the cache) once."""
    from stimuli.composition.conditions import clip_prediction

    predictions = {}
    composed = {}
    for s in p.stimuli:
        if s.clip.where not in predictions:
            if p.conditions:
                predictions[s.clip.where] = [clip_prediction(c, s, cache) for c in p.conditions]
            else:
                predictions[s.clip.where] = predicted_track(p.checkpoint, s.material, cache)
        composed[s.id] = compose_stimulus(p, s, predictions[s.clip.where])
    for r in tests.renderings if tests is not None else ():
        composed[r.id] = compose_whole(p, r, predictions[r.planned.clip.where])
    return composed


def _what(c: Composed) -> str:
    s = c.planned
    return (f"{s.planned.clip.name} by {s.condition}, whole clip" if isinstance(s, WholeClip)
            else f"{s.clip.name} version {s.version}")


def _render_missing(p: Plan, composed: dict[str, Composed], renders: dict[str, Path], report: BuildReport,
                    progress: bool) -> None:
    todo = [i for i in composed if not renders[i].is_file()]
    report.reused += [i for i in composed if renders[i].is_file()]
    if not todo:
        return
    from stimuli.rendering.render import RenderPool

    with RenderPool(p.rig, p.study.render) as pool:
        for i in todo:
            c = composed[i]
            frames = len(c.rig_weights)
            log.info("rendering %s (%s, %d frames)", i, _what(c), frames)
            render_stimulus(p, c, renders[i], pool, progress=progress)
            report.rendered.append(i)
            report.frames_rendered += frames


def _make_pairs(p: Plan, tests: TestsPlan, renders: dict[str, Path], digests: dict[str, str], cache: Path,
                report: BuildReport) -> dict[str, Path]:
    """Every pair video (of the paired test types) composed from its renderings (or reused from the
    cache); {id: file}."""
    out = {}
    for q in tests.pairs:
        d = digests[q.id] = pair_digest(digests[q.a.id], digests[q.b.id], q.layout, p.study.encode)
        out[q.id] = pair_path(cache, d)
        if out[q.id].is_file():
            report.reused.append(q.id)
            continue
        log.info("composing pair %s (%s: %s | %s, %s)", q.id, q.a.planned.clip.name, q.a.condition,
                 q.b.condition, q.layout)
        make_pair(q, renders, out[q.id], p.study.encode)
        report.rendered.append(q.id)
    return out


def build(study_path, out, *, replace_existing: bool = False, progress: bool = True, previews: bool = True,
          workers: int | None = None) -> BuildReport:
    """Build the study at ``study_path`` into ``out`` (see the module docstring)."""
    out = Path(out)
    report = BuildReport(out)
    t0 = time.perf_counter()
    study = load_study(study_path)
    if workers is not None:
        study = replace(study, render=replace(study.render, workers=workers))
    p = plan(study, id_secret=existing_id_secret(out, study.study_id), cache=out / "cache")
    report.seconds["plan"] = time.perf_counter() - t0
    from stimuli.design.speech import balance_lines

    for line in balance_lines(p.stimuli):
        log.info("speech balance, %s", line)
    report.commands = [r for c in p.conditions for r in c.runs]
    cache = out / "cache"
    t1 = time.perf_counter()
    tests = plan_tests(p)
    composed = compose_all(p, cache, tests)
    report.seconds["predict+compose"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    all_digests = {i: render_digest(p.study, p.rig, c) for i, c in composed.items()}
    digests = {s.id: all_digests[s.id] for s in p.stimuli}
    check_replaceable(out, digests=digests, replace_existing=replace_existing)
    renders = {i: render_path(cache, d) for i, d in all_digests.items()}
    _render_missing(p, composed, renders, report, progress)
    videos = renders | _make_pairs(p, tests, renders, all_digests, cache, report)
    report.seconds["render"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    write_bundle(p, {s.id: renders[s.id] for s in p.stimuli}, out, replace_existing=replace_existing,
                 digests=digests, tests=tests, videos=videos, video_digests=all_digests)
    report.seconds["bundle"] = time.perf_counter() - t3
    if previews:
        from stimuli.preview import write_previews

        t4 = time.perf_counter()
        write_previews(p, composed, renders, out / "key")
        report.seconds["previews"] = time.perf_counter() - t4
    _log_build(out, report)
    return report


def _log_build(out: Path, report: BuildReport) -> None:
    """Append one line to ``OUT/key/builds.jsonl`` (module docstring)."""
    rec = {"time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
           "rendered": report.rendered, "reused": report.reused, "frames_rendered": report.frames_rendered,
           "seconds": {k: round(v, 3) for k, v in report.seconds.items()}}
    if report.commands:
        rec["commands"] = report.commands
    with open(out / "key" / "builds.jsonl", "a") as f:
        f.write(json.dumps(rec) + "\n")


__all__ = ["build", "plan", "Plan", "Planned", "BuildReport", "StudyError", "SourceError"]
