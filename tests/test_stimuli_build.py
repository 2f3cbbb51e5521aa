"""Building a small real study: FACEGOOD takes, a LibriSpeech voice as the other party, the bundled
model and the ICT rig, rendered headless. Checks content, sync, blinding, determinism,
incremental rebuilds, interrupted builds and input validation."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from tiny_study import STUDY, write_study

from stimuli.bundle.key import read_key
from stimuli.bundle.manifest import BundleError, read_manifest, verify_bundle


@pytest.fixture(scope="module")
def built(tmp_path_factory, data_dir):
    from stimuli.build import build

    root = tmp_path_factory.mktemp("study")
    study = write_study(root)
    report = build(study, root / "out", progress=False)
    return root, study, report


def test_bundle_layout_manifest_and_checksums(built):
    root, _, report = built
    bundle = root / "out" / "bundle"
    files = sorted(p.relative_to(bundle).as_posix() for p in bundle.rglob("*") if p.is_file())
    m = read_manifest(bundle)
    assert files == sorted(["manifest.json"] + [s.file for s in m.stimuli] + [m.practice.file])
    verify_bundle(m)  # every clip's SHA-256 matches
    assert len(m.stimuli) == 4 and m.practice is not None
    assert sorted(report.rendered) == sorted([s.id for s in m.stimuli] + [m.practice.id])
    # Latin square: each group sees each item once, and the two groups see different versions
    items = {s.id: s.item for s in m.stimuli}
    assert set(m.groups) == {1, 2}
    for members in m.groups.values():
        assert sorted(items[i] for i in members) == ["c01", "c02"]
    assert set(m.groups[1]).isdisjoint(m.groups[2])
    assert m.consent == "Consent text." and m.instructions == "Instructions text."
    assert m.session.phases == ("first", "repeated")
    assert not (bundle / "key.json").exists() and not list(bundle.rglob("*.png"))


def test_blinding_ids_secret_group_order_and_file_sizes(built):
    """Ids come from a secret kept in the key only (not from study id and seed, which the manifest
    or a guess give away); every version of a clip has the same file size; the key is private."""
    import hashlib

    from stimuli.rendering.encode import probe_mp4

    root, study_path, _ = built
    m = read_manifest(root / "out" / "bundle")
    key = read_key(root / "out" / "key")
    secret = key.raw["id_secret"]
    assert len(secret) == 64 and secret not in (root / "out" / "bundle" / "manifest.json").read_text()
    for sid, e in key.entries.items():
        old = "s" + hashlib.sha256(f"{m.study_id}|{key.seed}|{e.item}|{e.version}".encode()).hexdigest()[:12]
        assert sid != old
    sizes: dict[str, set[int]] = {}
    for s in m.stimuli:
        sizes.setdefault(s.item, set()).add(s.bytes)
        assert s.bytes % 4096 == 0 and probe_mp4(m.path(s)).frames == s.frames  # padded, still whole
    assert all(len(v) == 1 for v in sizes.values()), sizes
    assert (root / "out" / "key" / "key.json").stat().st_mode & 0o777 == 0o600
    assert (root / "out" / "key").stat().st_mode & 0o777 == 0o700


def test_videos_have_exact_frames_and_synchronised_audio(built):
    from stimuli.rendering.encode import probe_mp4

    root = built[0]
    m = read_manifest(root / "out" / "bundle")
    for s in m.stimuli + (m.practice,):
        info = probe_mp4(m.path(s))
        assert info.frames == s.frames == round(s.duration_s * s.fps)
        assert (info.width, info.height, info.pix_fmt, info.video_codec, info.audio_codec) == \
            (160, 120, "yuv420p", "h264", "aac")
        assert info.video_start == 0.0 and info.audio_start == 0.0
        assert abs(info.video_duration - s.duration_s) <= 1 / s.fps
        assert abs(info.audio_duration - s.duration_s) <= 1 / s.fps
    durations = {s.item: s.duration_s for s in m.stimuli}
    assert durations == {"c01": 7.0, "c02": 8.5}


def test_key_records_the_truth(built, data_dir):
    from model.provenance import sha256_file
    from model.speech.checkpoint import bundled_path

    root = built[0]
    key = read_key(root / "out" / "key" / "key.json")
    m = read_manifest(root / "out" / "bundle")
    assert key.stimulus_set == m.stimulus_set
    assert set(key.entries) == {s.id for s in m.stimuli} | {m.practice.id}
    for e in key.entries.values():
        assert len(e.predicted) == 1 and len(e.transitions) == 2
        assert len(e.catch) == (0 if e.practice else 1) and all(c.kind == "freeze" for c in e.catch)
        for iv in e.predicted + e.transitions + e.catch:
            assert iv.start_frame == int(np.ceil(iv.start_s * e.fps - 1e-9))
            assert iv.end_frame == int(np.ceil(iv.end_s * e.fps - 1e-9))
        assert e.raw["seed"][0] == 11
    # the two versions of an item are predicted at different times
    by_item = {}
    for e in key.entries.values():
        by_item.setdefault(e.item, []).append(e)
    for a, b in (v for v in by_item.values() if len(v) == 2):
        (pa,), (pb,) = a.predicted, b.predicted
        assert pa.end_s <= pb.start_s or pb.end_s <= pa.start_s
    inputs = key.raw["inputs"]
    assert inputs["model"]["sha256"] == sha256_file(bundled_path())
    assert "generic_neutral_mesh.obj" in json.dumps(inputs["rig"])
    assert set(inputs["takes"]) == {"a", "b"}
    assert key.raw["schedule" if "schedule" in key.raw else "stimuli"]
    # catch intervals lie in the avatar's speech (a frozen mouth while listening would not show)
    dia = [e for e in key.entries.values() if e.clip == "dia"]
    for e in dia:
        speech = [(s["start_s"], s["end_s"]) for s in e.raw["segments"] if s["speaker"] == "avatar"]
        for c in e.catch:
            assert any(a <= c.start_s and c.end_s <= b for a, b in speech)


def _reference_renders(study_path, out: Path, stimulus_id: str):
    """Uncompressed renders of one stimulus with the captured-only and predicted-only face."""
    from stimuli.build_plan import plan
    from stimuli.bundle.key import read_key
    from stimuli.cache import predicted_track
    from stimuli.composition.compose import compose_stimulus
    from stimuli.design.study import load_study
    from stimuli.rendering.render import RenderPool

    study = load_study(study_path)
    p = plan(study, id_secret=read_key(out / "key").raw["id_secret"])  # the build's ids
    (s,) = [s for s in p.stimuli if s.id == stimulus_id]
    pred = predicted_track(p.checkpoint, s.material, out / "cache")
    captured_only = compose_stimulus(p, replace(s, schedule=replace(s.schedule, predicted=(), catch=())), pred)
    whole = ((0.0, s.material.duration + 1.0),)
    predicted_only = compose_stimulus(p, replace(s, schedule=replace(s.schedule, predicted=whole, catch=())), pred)
    with RenderPool(p.rig, replace(study.render, workers=1)) as pool:
        cap = np.stack(list(pool.frames(captured_only.rig_weights, captured_only.poses)))
        prd = np.stack(list(pool.frames(predicted_only.rig_weights, predicted_only.poses)))
    return cap.astype(float), prd.astype(float)


def test_decoded_frames_follow_the_schedule(built):
    """Inside predicted intervals the video shows the predicted face, outside the captured one
    (transition zones and catch intervals aside), judged on frames where the two differ."""
    from stimuli.rendering.encode import decode_frames

    root, study, _ = built
    key = read_key(root / "out" / "key")
    m = read_manifest(root / "out" / "bundle")
    for item in ("c01", "c02"):
        s = next(s for s in m.stimuli if s.item == item)
        e = key.entries[s.id]
        cap, prd = _reference_renders(study, root / "out", s.id)
        shown = decode_frames(m.path(s))
        video = np.stack([shown[i] for i in range(len(shown))]).astype(float)
        d_cap = np.abs(video - cap).mean(axis=(1, 2, 3))
        d_prd = np.abs(video - prd).mean(axis=(1, 2, 3))
        separation = np.abs(cap - prd).mean(axis=(1, 2, 3))
        inside = np.zeros(len(video), bool)
        excluded = np.zeros(len(video), bool)
        for iv in e.predicted:
            inside[iv.start_frame:iv.end_frame] = True
        for iv in e.transitions + e.catch:
            excluded[iv.start_frame:iv.end_frame] = True
        clear = separation > 0.5  # frames where captured and predicted faces look different
        judged_in = inside & ~excluded & clear
        judged_out = ~inside & ~excluded & clear
        assert judged_in.sum() >= 10 and judged_out.sum() >= 10
        assert np.all(d_prd[judged_in] < d_cap[judged_in])
        assert np.all(d_cap[judged_out] < d_prd[judged_out])
        # outside the predicted intervals the video matches the captured-only render up to coding
        # noise (yuv420p at crf 12 on a 160x120 image: about 1.6 grey levels on average)
        assert d_cap[~inside & ~excluded].max() < 2.5


def test_bundle_leaks_nothing_about_the_schedule(built):
    from stimuli.rendering.encode import probe_mp4

    root = built[0]
    bundle = root / "out" / "bundle"
    key = read_key(root / "out" / "key")
    m = read_manifest(bundle)
    text = (bundle / "manifest.json").read_text()
    # only schedule-free fields; no clip names, condition words or interval times in any value
    keys, values = set(), []

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                keys.add(k)
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, str):
            values.append(x.lower())

    walk(json.loads(text))
    assert keys <= {"format", "schema_version", "study_id", "stimulus_set", "created_by", "package", "version",
                    "pyrender", "PyOpenGL", "av",
                    "width", "height", "fps", "stimuli", "id", "item", "file", "duration_s",
                    "frames", "sha256", "bytes", "groups", "group", "practice", "instructions", "consent",
                    "session", "phases", "break_every", "mark_key"}
    for word in ("mono", "dia", "predicted", "captured", "catch", "transition", "freeze", "schedule"):
        assert not any(word in v for v in values if v not in ("consent text.", "instructions text."))
    for e in key.entries.values():
        for iv in e.predicted + e.catch:
            assert f"{iv.start_s}" not in text and f"{iv.end_s}" not in text
    # stimuli listed by opaque id; file names are the ids
    ids = [s.id for s in m.stimuli]
    assert ids == sorted(ids)
    for s in m.stimuli + (m.practice,):
        assert s.file == f"clips/{s.id}.mp4"
    # the versions of an item have identical records apart from id, file, checksum and size
    records = {r["id"]: r for r in json.loads(text)["stimuli"]}
    for item in ("c01", "c02"):
        a, b = [{k: v for k, v in r.items() if k not in ("id", "file", "sha256", "bytes")}
                for r in records.values() if r["item"] == item]
        assert a == b
    # container tags are the same for every file; all files carry one modification time
    tags = {json.dumps(probe_mp4(m.path(s)).tags, sort_keys=True) for s in m.stimuli + (m.practice,)}
    assert len(tags) == 1
    mtimes = {p.stat().st_mtime for p in bundle.rglob("*") if p.is_file()}
    assert len(mtimes) == 1
    # nothing of the key's side is in the bundle
    for p in bundle.rglob("*"):
        assert p.suffix in ("", ".json", ".mp4")
        assert p.name not in ("key.json", "schedules.csv")


def test_previews_are_written_beside_the_key(built):
    import pandas as pd

    key_dir = built[0] / "out" / "key"
    pngs = sorted(p.name for p in (key_dir / "previews").glob("*.png"))
    assert "mono-v0-timeline.png" in pngs and "dia-v1-frames.png" in pngs and len(pngs) == 10
    from PIL import Image

    for name in pngs:
        img = np.asarray(Image.open(key_dir / "previews" / name).convert("L"))
        assert img.std() > 5  # not blank
    table = pd.read_csv(key_dir / "schedules.csv")
    assert set(table["kind"]) == {"predicted", "transition", "catch:freeze"}
    assert (table["end_s"] > table["start_s"]).all()


def test_rebuild_reuses_everything_and_is_identical(built):
    from stimuli.build import build

    root, study, _ = built
    out = root / "out"
    before = {p.relative_to(out).as_posix(): p.read_bytes() for p in (out / "bundle").rglob("*") if p.is_file()}
    key_before = (out / "key" / "key.json").read_bytes()
    report = build(study, out, progress=False, previews=False)
    assert report.rendered == [] and len(report.reused) == 5
    after = {p.relative_to(out).as_posix(): p.read_bytes() for p in (out / "bundle").rglob("*") if p.is_file()}
    assert after == before and (out / "key" / "key.json").read_bytes() == key_before
    log = [json.loads(line) for line in (out / "key" / "builds.jsonl").read_text().splitlines()]
    assert len(log) >= 2 and log[-1]["rendered"] == []


def test_build_is_deterministic_from_scratch(built, tmp_path):
    """A fresh build (own cache, so a new id secret) of the same study gives the same key and
    manifest but for the opaque ids, the group order and the checksums, renders the same inputs
    (the same render digests: weights, poses, settings, renderer), and videos whose decoded frames
    agree to at least 38 dB PSNR. (Mesa's llvmpipe is not bit-reproducible across processes: about
    one frame in a hundred differs in one pixel by one level, and the codec's decisions, once they
    differ, spread that over the following frames at 43-50 dB; a blink a frame off would be about
    35 dB. A rebuild in the same folder reuses the cached files and is byte-identical.)"""
    from stimuli.build import build
    from stimuli.rendering.encode import decode_frames

    root, study, _ = built
    build(study, tmp_path / "again", progress=False, previews=False)

    def labels(out):
        key = read_key(out / "key")
        return {i: f"{e.item}v{e.version}" for i, e in key.entries.items()}

    def scrub(doc, names):
        text = json.dumps(doc)
        for sid, label in names.items():
            text = text.replace(sid, label)
        doc = json.loads(text)
        for k in ("study_file", "stimulus_set", "id_secret", "latin_square"):
            doc.pop(k, None)
        for r in doc["stimuli"] + ([doc["practice"]] if doc.get("practice") else []):
            r.pop("sha256", None), r.pop("bytes", None)
        doc["stimuli"].sort(key=lambda r: r["id"])
        doc["groups"] = sorted(g["stimuli"] for g in doc["groups"])
        return doc

    a_names, b_names = labels(root / "out"), labels(tmp_path / "again")
    assert set(a_names.values()) == set(b_names.values()) and not set(a_names) & set(b_names)  # other secret
    for rel in ("bundle/manifest.json", "key/key.json"):
        a = scrub(json.loads((root / "out" / rel).read_text()), a_names)
        b = scrub(json.loads((tmp_path / "again" / rel).read_text()), b_names)
        assert a == b
    renders = [sorted(p.name for p in (out / "cache" / "renders").iterdir())
               for out in (root / "out", tmp_path / "again")]
    assert renders[0] == renders[1] and len(renders[0]) == 5
    b_file = {label: sid for sid, label in b_names.items()}
    for p in (root / "out" / "bundle" / "clips").iterdir():
        other = tmp_path / "again" / "bundle" / "clips" / f"{b_file[a_names[p.stem]]}.mp4"
        x, y = decode_frames(p), decode_frames(other)
        assert len(x) == len(y)
        mse = np.array([np.mean((x[i].astype(float) - y[i]) ** 2) for i in x])
        psnr = 10 * np.log10(255**2 / np.maximum(mse, 1e-10))
        assert psnr.min() >= 38, (p.name, np.round(psnr, 1).tolist())


def test_changed_input_rerenders_exactly_what_depends_on_it(built, tmp_path):
    from stimuli.build import build

    root, _, _ = built
    out = tmp_path / "out"
    shutil.copytree(root / "out", out)
    study = write_study(tmp_path, STUDY.replace('name = "dia"\ntake = "b"',
                                                'name = "dia"\ntake = "b"\nschedule = { min_gap = 1.2 }'))
    manifest_before = (out / "bundle" / "manifest.json").read_bytes()
    renders_before = set((out / "cache" / "renders").iterdir())
    with pytest.raises(FileExistsError, match="a build of other stimuli"):
        build(study, out, progress=False, previews=False)
    assert (out / "bundle" / "manifest.json").read_bytes() == manifest_before  # nothing replaced
    assert set((out / "cache" / "renders").iterdir()) == renders_before  # refused before rendering
    old_key = read_key(out / "key")
    report = build(study, out, progress=False, previews=False, replace_existing=True)
    new_key = read_key(out / "key")
    dia = {i for i, e in new_key.entries.items() if e.clip == "dia"}
    changed = {i for i, e in new_key.entries.items()
               if e.raw["render_digest"] != old_key.entries[i].raw["render_digest"]}
    assert changed and changed <= dia  # only the clip whose schedule changed
    assert set(report.rendered) == changed and len(report.reused) == 5 - len(changed)
    for i, e in new_key.entries.items():
        if e.clip != "dia":
            assert e.raw == old_key.entries[i].raw
    archived = list((out / "key" / "archive").glob("key-*.json"))
    assert len(archived) == 1 and read_key(archived[0]).stimulus_set == old_key.stimulus_set
    verify_bundle(read_manifest(out / "bundle"))


def test_interrupted_build_leaves_nothing_that_looks_complete(built, tmp_path, monkeypatch):
    import stimuli.rendering.encode
    from stimuli.build import build

    root, _, _ = built
    out = tmp_path / "out"
    shutil.copytree(root / "out", out)
    study = write_study(tmp_path, STUDY.replace("seed = 11", "seed = 12"))
    real = stimuli.rendering.encode.write_mp4

    def dies_midway(path, frames, n, *a, **kw):
        def some():
            for i, f in enumerate(frames):
                if i == 40:
                    raise KeyboardInterrupt("power cut")
                yield f
        return real(path, some(), n, *a, **kw)

    monkeypatch.setattr(stimuli.rendering.encode, "write_mp4", dies_midway)
    renders_before = set((out / "cache" / "renders").iterdir())
    manifest_before = (out / "bundle" / "manifest.json").read_bytes()
    with pytest.raises(KeyboardInterrupt):
        build(study, out, progress=False, previews=False, replace_existing=True)
    assert set((out / "cache" / "renders").iterdir()) == renders_before  # no partial render kept
    assert not list(out.rglob("*.part"))
    assert (out / "bundle" / "manifest.json").read_bytes() == manifest_before
    verify_bundle(read_manifest(out / "bundle"))


def test_tampered_bundle_is_named(built, tmp_path):
    bundle = tmp_path / "bundle"
    shutil.copytree(built[0] / "out" / "bundle", bundle)
    m = read_manifest(bundle)
    victim = m.path(m.stimuli[0])
    victim.write_bytes(victim.read_bytes()[:-10] + b"0123456789")
    (bundle / "clips" / "stray.mp4").write_bytes(b"x")
    m.path(m.stimuli[1]).unlink()
    with pytest.raises(BundleError) as err:
        verify_bundle(m)
    msg = str(err.value)
    assert f"altered clip {m.stimuli[0].file}" in msg and f"missing clip {m.stimuli[1].file}" in msg
    assert "extra file clips/stray.mp4" in msg


@pytest.mark.parametrize("change, needles", [
    (('facegood = "1114_2_03"', 'facegood = "1114_2_09"'), ["takes.b", "1114_2_09"]),
    (("end = 22.0", "end = 200.0"), ["runs past the end of take 'a'"]),
    (("min_gap = 1.0", "min_gap = 1.0\ncount_of_things = 3"), ["schedule.count_of_things: unknown key"]),
    (("count = 1", "count = 4"), ["clips[0] (mono", "need at least"]),
    (("width = 160", "width = 161"), ["render.width = 161"]),
    (("min_duration = 1.5", 'min_duration = "long"'), ["schedule.min_duration = 'long': must be a number (seconds)"]),
    (('model = "bundled"', 'model = "bundled"\ndriven_shapes = ["tongueOut", "jawOpen"]'),
     ["the model does not predict tongueOut", "has no shape 'tongueOut'"]),
    (("workers = 2", "workers = 2\nfps = 25.0"), ["render.fps = 25 but the model predicts at 30 fps"]),
    (('"data:librispeech/198-209-0000.ogg"', '"missing.ogg"'), ["clips[1].other_audio", "file not found"]),
    (('take = "b"', 'take = "c"'), ["clips[1].take = 'c': no such take"]),
])
def test_invalid_inputs_are_refused_before_rendering(tmp_path, data_dir, change, needles):
    from stimuli.build import build
    from stimuli.design.study import StudyError

    old, new = change
    assert old in STUDY
    study = write_study(tmp_path, STUDY.replace(old, new, 1))
    with pytest.raises(StudyError) as err:
        build(study, tmp_path / "out", progress=False)
    for needle in needles:
        assert needle in str(err.value)
    assert not (tmp_path / "out" / "bundle").exists()
    assert not (tmp_path / "out" / "cache" / "renders").exists()


def test_cli_check_and_verify(built, capsys, caplog):
    import logging

    from stimuli.__main__ import main

    root, study, _ = built
    caplog.set_level(logging.INFO)
    assert main(["check", str(study)]) == 0
    assert "nothing was rendered" in caplog.text
    assert main(["verify", str(root / "out" / "bundle")]) == 0
    assert main(["check", str(root / "nope.toml")]) == 1
    assert "file not found" in caplog.text


def test_a_vertex_capture_take_is_fitted_and_keeps_its_head_motion(tmp_path, ict_rig, take01):
    """A take whose capture is a vertex sequence (Kinect-like, simulated here) is fitted to the
    rig before composition, and its captured head motion drives the render."""
    import soundfile as sf

    from model.fitting.simulate import KinectNoise, simulate_capture
    from model.shapes import shape_set
    from stimuli.build_plan import plan
    from stimuli.design.study import load_study

    seconds = 8.0
    frames = int(seconds * 30)
    track = take01.track.select([n for n in shape_set("facegood27") if n in take01.track.names])
    sim = simulate_capture(ict_rig, track.slice_frames(0, frames), noise=KinectNoise(seed=3))
    np.save(tmp_path / "capture.npy", sim.capture.vertices)
    np.savetxt(tmp_path / "index_map.txt", sim.capture.rig_index, fmt="%d")
    sf.write(tmp_path / "voice.wav", take01.audio.samples[:int(seconds * take01.audio.sr)], take01.audio.sr)
    text = STUDY.replace('[takes.a]\nfacegood = "1114_2_01"',
                         '[takes.a]\naudio = "voice.wav"\ncapture = "capture.npy"\nindex_map = "index_map.txt"')
    text = text.replace("start = 15.0\nend = 22.0", "start = 0.5\nend = 7.5").replace(
        "start = 40.0\nend = 44.0", "start = 1.0\nend = 5.0")
    p = plan(load_study(write_study(tmp_path, text)))
    (mono,) = {s.material for s in p.stimuli if s.clip.name == "mono"}
    truth = track.slice_frames(15, 15 + mono.frames)
    fitted = mono.captured.select(truth.names).weights
    assert np.abs(fitted - truth.weights).mean() < 0.02
    assert mono.head is not None and mono.head.shape == (mono.frames, 4, 4)
    from scipy.spatial.transform import Rotation

    angles = Rotation.from_matrix(mono.head[:, :3, :3]).magnitude()
    assert np.degrees(angles).max() > 0.5  # the simulated head moves
