"""The bundle's one validator (stimuli/bundle/manifest.py): every setting and path the app uses is checked by
``read_manifest``, which ``stimuli verify`` and the app call; files that have no place in a bundle
are refused, anything that looks like the key loudly; group bundles."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from tiny_bundle import make_bundle

from stimuli.bundle.manifest import BundleError, read_manifest, verify_bundle


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    return make_bundle(tmp_path_factory.mktemp("b") / "bundle")


@pytest.fixture
def bundle(source, tmp_path):
    root = tmp_path / "bundle"
    shutil.copytree(source.root, root)
    return root


def edit(root, change):
    doc = json.loads((root / "manifest.json").read_text())
    change(doc)
    (root / "manifest.json").write_text(json.dumps(doc))


def run(*args):
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    return subprocess.run([sys.executable, "-m", *map(str, args)], capture_output=True, text=True, timeout=120,
                          env=env)


BAD = [
    (lambda d: d["session"].update(mark_key="Spacebar"), "session.mark_key = 'Spacebar': must be one of 'Space'"),
    (lambda d: d["session"].update(phases=["third"]), "session.phases = ['third']"),
    (lambda d: d["session"].update(break_every="never"), "session.break_every = 'never'"),
    (lambda d: d.update(groups=[]), "groups must list at least one participant group"),
    (lambda d: d["stimuli"][0].update(duration_s=float("nan")), "duration_s = nan: must be a number of seconds"),
    (lambda d: d["stimuli"][0].update(frames=0), "frames = 0: must be a whole number >= 1"),
    (lambda d: d.update(instructions="x" * 20_001), "instructions: 20,001 characters; at most 20,000"),
    (lambda d: d["stimuli"][0].update(file="../outside.mp4"), "file = '../outside.mp4': must be clips/"),
    (lambda d: d["stimuli"][0].update(file="/etc/passwd"), "file = '/etc/passwd': must be clips/"),
    (lambda d: d["groups"][0]["stimuli"].append(d["groups"][0]["stimuli"][0]), "shows one clip's content twice"),
]


@pytest.mark.parametrize("change,message", BAD)
def test_settings_and_paths_the_app_cannot_run_are_refused_by_one_validator(bundle, change, message):
    edit(bundle, change)
    with pytest.raises(BundleError, match="manifest.json: .*problem") as err:
        read_manifest(bundle)
    assert message in str(err.value)


def test_verify_and_the_app_refuse_them_in_one_line(bundle):
    edit(bundle, lambda d: d["session"].update(mark_key="Spacebar"))
    for args in (("stimuli", "verify", bundle), ("study_app", bundle, "--without-audio")):
        out = run(*args)
        assert out.returncode == 1 and "mark_key = 'Spacebar'" in out.stderr and "Traceback" not in out.stderr


def test_an_edited_stimulus_set_is_refused_by_verify(bundle):
    verify_bundle(read_manifest(bundle))  # as built: it passes
    edit(bundle, lambda d: d.update(stimulus_set="0" * 64))  # the set another build's logs and key name
    with pytest.raises(BundleError, match="stimulus_set '0000.*is not the SHA-256 of the stimuli's ids and checksums"):
        verify_bundle(read_manifest(bundle))
    out = run("stimuli", "verify", bundle)
    assert out.returncode == 1 and "the manifest was edited" in out.stderr and "Traceback" not in out.stderr


def test_oversized_and_deeply_nested_manifests_are_refused(bundle):
    (bundle / "manifest.json").write_text('{"format": "facestudy.manifest", "schema_version": 1, "x": '
                                          + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(BundleError, match="nested too deeply"):
        read_manifest(bundle)
    (bundle / "manifest.json").write_text(json.dumps({"format": "facestudy.manifest", "schema_version": 1,
                                                      "instructions": "x" * (17 << 20)}))
    with pytest.raises(BundleError, match="bytes; a bundle manifest is at most"):
        read_manifest(bundle)


def test_a_symlinked_clips_folder_is_refused(bundle, tmp_path):
    shutil.move(bundle / "clips", tmp_path / "elsewhere")
    (bundle / "clips").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(BundleError, match="clips is a link"):
        verify_bundle(read_manifest(bundle))


def test_a_clip_linked_from_outside_is_refused(bundle, tmp_path):
    m = read_manifest(bundle)
    clip = bundle / m.stimuli[0].file
    shutil.move(clip, tmp_path / "outside.mp4")
    clip.symlink_to(tmp_path / "outside.mp4")  # same bytes, same SHA-256
    with pytest.raises(BundleError, match=f"clip {m.stimuli[0].file} is a link"):
        verify_bundle(m)


def test_key_material_in_a_bundle_is_refused_loudly(bundle, tmp_path):
    (bundle / "key.json").write_text(json.dumps({"format": "facestudy.key", "schema_version": 1}))
    (bundle / "previews").mkdir()
    (bundle / "previews" / "c01-v0-timeline.png").write_bytes(b"png")
    (bundle / "notes.txt").write_text("hello")
    with pytest.raises(BundleError) as err:
        verify_bundle(read_manifest(bundle))
    text = str(err.value)
    assert "KEY MATERIAL IN THE BUNDLE: key.json, previews" in text and "extra file notes.txt" in text
    out = run("stimuli", "verify", bundle)
    assert out.returncode == 1 and "KEY MATERIAL" in out.stderr


def test_a_group_bundle_holds_one_group_only(source, tmp_path):
    out = run("stimuli", "group-bundle", source.root, "--group", 2, "--out", tmp_path / "g2")
    assert out.returncode == 0, out.stderr
    g = read_manifest(tmp_path / "g2")
    verify_bundle(g)
    assert g.stimulus_set == source.stimulus_set and list(g.groups) == [2]
    assert {s.id for s in g.stimuli} == set(source.groups[2]) and g.practice.id == source.practice.id
    assert g.raw["subset"] == {"groups": [2]}
    files = sorted(p.name for p in (tmp_path / "g2" / "clips").iterdir())
    assert files == sorted([f"{i}.mp4" for i in source.groups[2]] + [f"{source.practice.id}.mp4"])
    again = run("stimuli", "group-bundle", source.root, "--group", 2, "--out", tmp_path / "g2")
    assert again.returncode == 1 and "is not empty" in again.stderr
    assert run("stimuli", "group-bundle", source.root, "--group", 7, "--out", tmp_path / "g7").returncode == 1
