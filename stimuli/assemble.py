"""Assembling a build's bundle and key from its plan and rendered clips (formats:
:mod:`stimuli.bundle.manifest`, whose writers make every record here).

The bundle is staged beside the old one (``OUT/bundle.<pid>.part``), its files hard-linked (or
copied) from the render cache with one fixed modification time (so that mtimes reveal no build
order), and swapped in with two renames; the key is written atomically and fsync-ed.

**Equal file sizes**: the versions of one clip differ in which stretches are predicted, and the
encoder's output size follows the motion; so every version of an item is padded to one size (the
largest, rounded up to 4 KiB) with an ISO BMFF ``free`` box appended at the file's end, which
players skip. File sizes then say nothing about the versions (``BENCHMARKS.md``: blinding).

The judged tests' videos (:mod:`stimuli.composition.renderings`) are padded alike: the renderings of one item
to one size, and its pair videos to another.

**Group bundles** (:func:`write_group_bundle`): a bundle holding one participant group's clips and
the practice only, for a machine (or the browser server) that serves one group: it holds one
version of each clip, so no two versions can be compared frame by frame. Its manifest is the full
build's with the other groups' stimuli left out and ``subset: {groups: [g]}`` added; its
``stimulus_set`` is the full build's, so its logs are analysed with the same key.

Replacing a build: participants' logs refer to the stimuli of the bundle they saw, so a folder
that holds a build of other stimuli (another stimulus set, or other render digests in its key) is
refused unless ``replace_existing``; then the old key is kept in ``OUT/key/archive/`` (never
deleted). :func:`check_replaceable` is that one rule, applied before rendering (so a mistaken
build does not render for nothing) and again before the swap.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path

from stimuli.bundle import key as key_fmt
from stimuli.bundle import manifest as fmt
from stimuli.cache import checkpoint_digest
from stimuli.composition.compose import transition_zones
from stimuli.design.schedule import latin_square
from stimuli.rendering.encode import probe_mp4

FIXED_MTIME = 946684800  # 2000-01-01: every bundle file gets it
SIZE_QUANTUM = 4096  # bytes: padded file sizes are multiples of it


def _existing(out: Path) -> tuple[str | None, dict | None] | None:
    """(stimulus set, render digests by id) of the build in ``out``, None where unreadable; None if no bundle."""
    manifest = out / "bundle" / "manifest.json"
    if not manifest.is_file():
        return None
    try:
        old_set = json.loads(manifest.read_text())["stimulus_set"]
    except (ValueError, KeyError, TypeError):
        old_set = None
    key = out / "key" / "key.json"
    digests = None
    if key.is_file():
        try:
            digests = {s["id"]: s.get("render_digest") for s in json.loads(key.read_text())["stimuli"]}
        except (ValueError, KeyError, TypeError):
            digests = {}
    return old_set, digests


def check_replaceable(out: Path, *, digests: dict[str, str] | None = None, stimulus_set: str | None = None,
                      replace_existing: bool = False) -> bool:
    """Whether ``out`` holds a build of other stimuli (other render digests or another stimulus set
    than given); raise FileExistsError if it does and ``replace_existing`` is not set."""
    found = _existing(out)
    if found is None:
        return False
    old_set, old_digests = found
    other = (digests is not None and old_digests is not None and old_digests != digests) or \
        (stimulus_set is not None and old_set != stimulus_set)
    if other and not replace_existing:
        raise FileExistsError(
            f"{out / 'bundle'} holds a build of other stimuli (stimulus set {str(old_set)[:12]}...; its inputs or "
            "settings differ from this study's); sessions run with it need its key. Build into a new folder, or "
            f"pass --replace to replace it (its key is kept in {out / 'key' / 'archive'})")
    return other


def group_rows(square: list[list[int]], id_secret: str) -> list[list[int]]:
    """The Latin square's rows in an order drawn from the id secret: which group sees which version
    of a clip is then as secret as the ids (a fixed order would name every stimulus's version)."""
    import hashlib
    import hmac
    import random

    seed = hmac.new(bytes.fromhex(id_secret), b"group order", hashlib.sha256).digest()
    order = list(range(len(square)))
    random.Random(seed).shuffle(order)
    return [square[k] for k in order]


def existing_id_secret(out: Path, study_id: str) -> str | None:
    """The id secret of the build in ``out`` when it is of the same study (a rebuild keeps its ids)."""
    try:
        doc = json.loads((out / "key" / "key.json").read_text())
    except (OSError, ValueError):
        return None
    secret = doc.get("id_secret") if isinstance(doc, dict) and doc.get("study_id") == study_id else None
    return secret if isinstance(secret, str) and len(secret) == 64 else None


def created_by() -> dict:
    """Versions of what made the pixels and the files (the renderer is imported by now)."""
    from importlib.metadata import version

    import pyrender

    from model import __version__

    return {"package": "facestudy", "version": __version__, "pyrender": pyrender.__version__,
            "PyOpenGL": version("PyOpenGL"), "av": version("av")}


def stimulus(p, path: Path) -> fmt.Stimulus:
    """The manifest record of planned stimulus ``p`` rendered to ``path``."""
    m = p.material
    return fmt.Stimulus.from_file(p.id, p.item, path, f"clips/{p.id}.mp4", m.duration, m.frames, m.fps)


def key_entry(p, sha256: str, render_digest: str | None, names: tuple[str, ...] = ("model",)) -> dict:
    """The key record of planned stimulus ``p`` (its schedule, in seconds and frames; ``names``:
    the study's conditions)."""
    m, s, params = p.material, p.schedule, p.clip.schedule
    return key_fmt.key_entry(p.id, p.item, p.clip.name, p.version, p.practice, m.duration, m.frames, m.fps,
                         seed=p.seed, schedule=params.as_dict(), predicted=s.predicted,
                         transitions=transition_zones(s.predicted, params.crossfade),
                         catch=[(c.start, c.end, c.kind) for c in s.catch], segments=m.segments,
                         speaking=p.speaking, sha256=sha256,
                         render_digest=render_digest, conditions=[names[s.condition_of(k)]
                                                                  for k in range(len(s.predicted))])


def _judged(tests, paths: dict[str, Path]) -> tuple[list, list, dict]:
    """(manifest stimuli, manifest test records, key records) of the judged tests' videos placed at
    ``paths[id]`` (:mod:`stimuli.composition.renderings`)."""
    from stimuli.composition.renderings import PairVideo
    from stimuli.paradigms import PLUGINS

    if tests is None:
        return [], [], {}
    records = {}
    for v in tests.bundled():
        m = v.a.material if isinstance(v, PairVideo) else v.material
        info = probe_mp4(paths[v.id])
        records[v.id] = fmt.Stimulus.from_file(v.id, v.item, paths[v.id], f"clips/{v.id}.mp4",
                                               info.frames / info.fps, info.frames, m.fps)
    specs, key_tests = [], []
    for t in tests.tests:
        by_cond = {c: s for s, c in t.slots.items()}
        clips = []
        for v in t.videos:
            if isinstance(v, PairVideo):
                clips.append(fmt.TestClip(v.id, v.item, by_cond[v.a.condition], by_cond[v.b.condition], v.a.id, v.b.id))
            else:
                clips.append(fmt.TestClip(v.id, v.item, by_cond[v.condition], None, v.id, None))
        reference = {v.item: v.id for v in t.videos if getattr(v, "condition", None) == fmt.CAPTURED} \
            if PLUGINS[t.type].REFERENCE else {}
        spec = fmt.TestSpec(t.type, t.params, tuple(sorted(t.slots)), tuple(clips), reference)
        specs.append((t.index, spec))
        key_tests.append((t.index, {**spec.as_record(), "params": asdict(t.params), "conditions": dict(t.slots)}))
    return list(records.values()), specs, dict(key_tests)


def _test_records(plan_, judged_specs: list) -> tuple[list, list]:
    """(manifest tests, key tests) in the study's order (detection's record where it runs)."""
    by_index = dict(judged_specs[0]) if judged_specs else {}
    key_by_index = judged_specs[1] if judged_specs else {}
    manifest, key = [], []
    for k, (test_type, _params) in enumerate(plan_.study.tests):
        if k in by_index:
            manifest.append(by_index[k])
            key.append(key_by_index[k])
        else:
            manifest.append(fmt.TestSpec(test_type, fmt.TYPES[test_type].Params()))
            key.append({"type": test_type})
    return manifest, key


def documents(plan_, renders: dict[str, Path], digests: dict[str, str] | None = None, tests=None,
              videos: dict[str, Path] | None = None, video_digests: dict[str, str] | None = None
              ) -> tuple[dict, dict]:
    """(manifest, key) of a plan whose stimuli are rendered to ``renders[id]``; ``tests``: its
    judged tests (:class:`stimuli.composition.renderings.TestsPlan`) whose videos are at ``videos[id]``."""
    st = plan_.study
    made = created_by()
    records = {p.id: stimulus(p, renders[p.id]) for p in plan_.stimuli}
    practice = next((records[p.id] for p in plan_.stimuli if p.practice), None)
    judged_stimuli, specs, key_specs = _judged(tests, videos or {})
    test_specs, key_tests = _test_records(plan_, (specs, key_specs))
    clips = [records[p.id] for p in plan_.stimuli if not p.practice] + judged_stimuli
    items = sorted({p.item for p in plan_.stimuli if not p.practice})
    square = group_rows(latin_square(len(items), st.versions), plan_.id_secret)
    groups = fmt.group_records(items, square, {(p.item, p.version): p.id for p in plan_.stimuli if not p.practice})
    manifest = fmt.manifest_document(st.study_id, clips, groups, practice=practice, instructions=st.instructions,
                                     consent=st.consent, session=st.session, created_by=made, width=st.render.width,
                                     height=st.render.height, fps=st.render.fps, tests=test_specs)
    inputs = {"model": {"path": str(plan_.checkpoint.path), "sha256": checkpoint_digest(plan_.checkpoint)},
              "rig": plan_.rig.fingerprint.as_dict(),
              "takes": {n: t.fingerprint.as_dict() for n, t in sorted(plan_.takes.items())}}
    names = tuple(c.name for c in st.conditions)
    entries = [key_entry(p, records[p.id].sha256, (digests or {}).get(p.id), names) for p in plan_.stimuli]
    key = key_fmt.key_document(st.study_id, manifest["stimulus_set"], st.seed, st.versions, entries,
                               latin_square=square,
                               groups=groups, id_secret=plan_.id_secret, created_by=made, study_file=str(st.path),
                               conditions=[{"name": c.name, "source": c.source} for c in st.conditions],
                               inputs=inputs,
                               driven_shapes=list(plan_.driven),
                               settings={"render": asdict(st.render), "encode": asdict(st.encode),
                                         "idle": asdict(st.idle)})
    if tests is not None and tests.tests:
        sizes = {r["id"]: r for r in manifest["stimuli"]}
        key["tests"] = key_tests
        key["renderings"] = [{"id": r.id, "item": r.item, "clip": r.planned.clip.name, "condition": r.condition,
                              "sha256": sizes[r.id]["sha256"] if r.id in sizes else None,
                              "render_digest": (video_digests or {}).get(r.id)} for r in tests.renderings]
        key["pairs"] = [{"id": q.id, "item": q.item, "a": q.a.id, "b": q.b.id, "layout": q.layout,
                         "sha256": sizes[q.id]["sha256"], "pair_digest": (video_digests or {}).get(q.id)}
                        for q in tests.pairs]
    return manifest, key


def padded_sizes(items: dict[str, str], sizes: dict[str, int]) -> dict[str, int]:
    """Per stimulus id, the size its file is padded to: every stimulus of an item (``items[id]``)
    gets the item's largest size rounded up to :data:`SIZE_QUANTUM`, leaving room for a ``free``
    box's 8-byte header wherever padding is needed."""
    out = {}
    for item in set(items.values()):
        ids = [i for i in items if items[i] == item]
        target = -(-max(sizes[i] for i in ids) // SIZE_QUANTUM) * SIZE_QUANTUM
        while any(0 < target - sizes[i] < 8 for i in ids):
            target += SIZE_QUANTUM
        out.update({i: target for i in ids})
    return out


def place_clip(source: Path, target: Path, size: int) -> None:
    """``target`` as ``source`` padded to ``size`` bytes with a trailing ``free`` box (a hard link
    when no padding is needed)."""
    gap = size - source.stat().st_size
    if gap == 0:
        try:
            os.link(source, target)
            return
        except OSError:
            pass
    shutil.copyfile(source, target)
    if gap:
        with open(target, "ab") as f:
            f.write(gap.to_bytes(4, "big") + b"free" + bytes(gap - 8))


def _stage_clips(plan_, renders: dict[str, Path], staging: Path, tests=None,
                 videos: dict[str, Path] | None = None) -> tuple[dict[str, Path], dict[str, Path]]:
    """(detection stimuli, judged videos) placed in ``staging/clips``, padded per item and kind."""
    from stimuli.composition.renderings import PairVideo

    (staging / "clips").mkdir(parents=True)
    groups = {p.id: p.item for p in plan_.stimuli}
    sources = {p.id: renders[p.id] for p in plan_.stimuli}
    judged = tests.bundled() if tests is not None else []
    for v in judged:
        groups[v.id] = f"{v.item}|{'pair ' + v.layout if isinstance(v, PairVideo) else 'whole'}"
        sources[v.id] = videos[v.id]
    sizes = padded_sizes(groups, {i: f.stat().st_size for i, f in sources.items()})
    staged = {}
    for i, f in sources.items():
        staged[i] = staging / "clips" / f"{i}.mp4"
        place_clip(f, staged[i], sizes[i])
    ids = {v.id for v in judged}
    return {i: f for i, f in staged.items() if i not in ids}, {i: f for i, f in staged.items() if i in ids}


def write_bundle(plan_, renders: dict[str, Path], out: Path, *, replace_existing: bool = False,
                 digests: dict[str, str] | None = None, tests=None, videos: dict[str, Path] | None = None,
                 video_digests: dict[str, str] | None = None) -> None:
    """Stage ``OUT/bundle`` and ``OUT/key`` from rendered files and swap them in (module docstring);
    ``tests``, ``videos``: the judged tests and their videos' files (:func:`documents`)."""
    bundle_dir, key_dir = out / "bundle", out / "key"
    staging = out / f"bundle.{os.getpid()}.part"
    shutil.rmtree(staging, ignore_errors=True)
    try:
        staged, staged_videos = _stage_clips(plan_, renders, staging, tests, videos)
        manifest, key = documents(plan_, staged, digests, tests, staged_videos, video_digests)
        problems, _ = fmt.manifest_problems(manifest, "the manifest to be written")
        if problems:  # the study's checks should have caught these: the app's validator is the last word
            raise fmt.BundleError("; ".join(problems))
        if check_replaceable(out, stimulus_set=manifest["stimulus_set"], replace_existing=replace_existing):
            _archive_key(key_dir)
        fmt.write_manifest(staging, manifest)
        _fix_mtimes(staging)
        key_fmt.write_key(key_dir, key)
        _swap(staging, bundle_dir, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _fix_mtimes(bundle: Path) -> None:
    for f in [*(bundle / "clips").iterdir(), bundle / "manifest.json"]:
        os.utime(f, (FIXED_MTIME, FIXED_MTIME))


def write_group_bundle(bundle_dir: Path, group: int, out: Path) -> Path:
    """A bundle in ``out`` holding only ``group``'s clips and the practice (module docstring); the
    source bundle is verified first; ``out`` must not exist or be empty."""
    manifest = fmt.read_manifest(bundle_dir)
    fmt.verify_bundle(manifest)
    if group not in manifest.groups:
        raise fmt.BundleError(f"{bundle_dir}: no group {group} (groups: {', '.join(map(str, manifest.groups))})")
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} is not empty; a group bundle is written into a new folder")
    members = [manifest.stimulus(i) for i in manifest.groups[group]]
    doc = dict(manifest.raw)
    doc["stimuli"] = [s.as_record() for s in sorted(members, key=lambda s: s.id)]
    doc["groups"] = [{"group": group, "stimuli": list(manifest.groups[group])}]
    doc["subset"] = {"groups": [group]}
    staging = out.with_name(f"{out.name}.{os.getpid()}.part")
    shutil.rmtree(staging, ignore_errors=True)
    try:
        (staging / "clips").mkdir(parents=True)
        for s in members + ([manifest.practice] if manifest.practice else []):
            place_clip(manifest.path(s), staging / s.file, s.bytes)
        fmt.write_manifest(staging, doc)
        _fix_mtimes(staging)
        if out.exists():
            out.rmdir()
        os.replace(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    fmt.verify_bundle(fmt.read_manifest(out))
    return out


def _archive_key(key_dir: Path) -> None:
    """Copy the key being replaced to ``key/archive/key-<its stimulus set>.json``."""
    old = key_dir / "key.json"
    if not old.is_file():
        return
    try:
        old_set = json.loads(old.read_text())["stimulus_set"]
    except (ValueError, KeyError, TypeError):
        old_set = "unreadable"
    (key_dir / "archive").mkdir(parents=True, exist_ok=True)
    shutil.copy2(old, key_dir / "archive" / f"key-{str(old_set)[:16]}.json")


def _swap(staging: Path, bundle_dir: Path, out: Path) -> None:
    retired = out / f"bundle.{os.getpid()}.old"
    if bundle_dir.exists():
        os.replace(bundle_dir, retired)
    os.replace(staging, bundle_dir)
    shutil.rmtree(retired, ignore_errors=True)
