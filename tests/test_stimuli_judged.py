"""The judged tests' stimuli in a real build (tests/tiny_study.py's judged build): whole-clip
renderings that show each system's motion over the whole clip with the clip's own idle layer, A/B
pairs of both orders, and a bundle that names no condition (the key holds the mapping)."""

from __future__ import annotations

import json

import numpy as np

from stimuli.bundle.key import read_key
from stimuli.bundle.manifest import read_manifest, verify_bundle
from stimuli.rendering.encode import decode_frames, probe_mp4


def _walk(x, keys, values, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            keys.add(k)
            _walk(v, keys, values, f"{path}.{k}")
    elif isinstance(x, list):
        for v in x:
            _walk(v, keys, values, path)
    elif isinstance(x, str):
        values.append((path, x.lower()))


def test_the_bundle_names_no_condition(judged_build):
    bundle = judged_build / "bundle"
    m = read_manifest(bundle)
    verify_bundle(m)
    key = read_key(judged_build / "key")
    doc = json.loads((bundle / "manifest.json").read_text())
    keys, values = set(), []
    _walk(doc, keys, values)
    assert keys <= {"format", "schema_version", "study_id", "stimulus_set", "created_by", "package", "version",
                    "pyrender", "PyOpenGL", "av", "width", "height", "fps", "stimuli", "id", "item", "file",
                    "duration_s", "frames", "sha256", "bytes", "groups", "group", "practice", "instructions",
                    "consent", "session", "phases", "break_every", "mark_key",
                    "tests", "type", "params", "question", "layout", "no_preference", "max_plays", "scale", "labels",
                    "confidence", "slots", "clips", "clip", "a", "b", "stimulus_a", "stimulus_b", "reference",
                    "c01", "c02"}
    shown = [v for p, v in values if not p.endswith(".question")]  # the questions are the experimenter's words
    for word in ("captured", "model", "mono", "dia", "whole", "pair", "condition", "ridge", "control"):
        assert not any(word in v for v in shown), word
    # slots are opaque labels; the key says which system each is, drawn per test
    for t in m.tests:
        assert t.slots == ("v1", "v2")
    assert {frozenset(t.conditions.values()) for t in key.tests} == {frozenset({"captured", "model"})}
    # every rendering of an item, and every pair video of an item, has one file size (padded)
    sizes: dict[tuple[str, str], set[int]] = {}
    ab = next(t for t in m.tests if t.type == "ab")
    pairs = {c.clip for c in ab.clips}
    for s in m.stimuli:
        if s.id in key.renderings or s.id in pairs:
            sizes.setdefault((s.item, "pair" if s.id in pairs else "whole"), set()).add(s.bytes)
    assert len(sizes) == 4 and all(len(v) == 1 for v in sizes.values())
    # both orders of each pair: the same two renderings, swapped
    by_item = {}
    for c in ab.clips:
        by_item.setdefault(c.item, []).append((c.stimulus_a, c.stimulus_b))
    for orders in by_item.values():
        assert len(orders) == 2 and orders[0] == orders[1][::-1]


def test_a_whole_clip_rendering_is_its_systems_motion_with_the_clips_idle_layer(judged_build):
    """The captured rendering shows what the detection version shows outside its predicted
    interval (same captured face, blinks and head: the same pixels up to encoding), and the model's
    rendering what the version shows inside it; inside, captured and model differ."""
    m = read_manifest(judged_build / "bundle")
    key = read_key(judged_build / "key")
    item = "c02"  # the clip whose mouth moves most differently in the two systems (c01's differs by less)
    entry = next(e for e in key.entries.values() if e.item == item and not e.practice)
    whole = {r.condition: r.id for r in key.renderings.values() if r.item == item}
    [iv] = entry.predicted
    fps = entry.fps
    inside = list(range(iv.start_frame + int(0.3 * fps), iv.end_frame - int(0.3 * fps)))  # clear of the crossfades
    outside = [i for i in range(entry.frames) if i < iv.start_frame - int(0.3 * fps) or i > iv.end_frame + 0.3 * fps]
    version = decode_frames(m.path(m.stimulus(entry.id)))
    captured = decode_frames(m.path(m.stimulus(whole["captured"])))
    model = decode_frames(m.path(m.stimulus(whole["model"])))
    assert probe_mp4(m.path(m.stimulus(whole["captured"]))).frames == entry.frames

    # where the two systems' faces differ (the mouth): the pixels that differ between their
    # whole-clip renderings outside the version's predicted interval; the differences below are
    # measured inside it, on other frames, so that the mask's own threshold does not make them large
    moving = np.mean([np.abs(captured[i].astype(int) - model[i].astype(int)).mean(-1) for i in outside], 0) > 8
    assert moving.sum() > 50

    def diff(a, b, frames):
        return float(np.mean([np.abs(a[i].astype(int) - b[i].astype(int)).mean(-1)[moving].mean() for i in frames]))

    other = diff(captured, model, inside)
    assert other > 8
    assert diff(version, model, inside) < other / 3  # inside its predicted interval the version is the model's
    assert diff(version, captured, outside) < other / 3  # outside it, the captured motion, blinks and head


def test_a_rebuild_reuses_every_rendering_and_pair(judged_build, tmp_path):
    import shutil

    from stimuli.build import build

    out = tmp_path / "out"
    shutil.copytree(judged_build, out)
    study = judged_build.parent / "study.toml"
    report = build(study, out, progress=False, previews=False)
    assert report.rendered == [] and report.frames_rendered == 0
    assert read_manifest(out / "bundle").stimulus_set == read_manifest(judged_build / "bundle").stimulus_set
