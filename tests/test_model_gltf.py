"""Rigs from glTF morph targets, on an asset built from the real ICT rig."""

import numpy as np
import pytest
import trimesh
from gltf_asset import write_gltf

from model import RigError, load_rig
from model.gltf import load_gltf

SHAPES = {"jawOpen": "jawOpen", "mouthSmile_L": "mouthSmileLeft", "MouthFunnel": "mouthFunnel",
          "eyeBlink_R": "eyeBlinkRight", "viseme_aa": None}


@pytest.fixture(scope="module")
def face(ict_rig):
    """The ICT face area (9409 vertices) and its triangles."""
    keep = ict_rig.part("face")
    tri = ict_rig.faces[np.all(np.isin(ict_rig.faces, keep), axis=1)]
    return keep, tri


def _targets(ict_rig, keep):
    out = {}
    for source, canon in SHAPES.items():
        if canon is None:
            out[source] = np.full((len(keep), 3), 0.01, np.float32)  # a non-ARKit target
        else:
            out[source] = ict_rig.deltas[ict_rig.shape_names.index(canon)][keep] / 100.0  # cm -> m
    return out


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_rig_matches_the_ict_rig(ict_rig, face, tmp_path, suffix):
    keep, tri = face
    path = write_gltf(tmp_path / f"head{suffix}", ict_rig.neutral[keep] / 100.0, tri, _targets(ict_rig, keep),
                      sparse={"jawOpen", "eyeBlink_R"})
    rig = load_gltf(path, cache=False)
    assert rig.shape_names == ("jawOpen", "mouthSmileLeft", "mouthFunnel", "eyeBlinkRight")
    assert rig.source_names[2] == "MouthFunnel" and rig.units == "m"
    assert rig.n_vertices == len(keep) and np.array_equal(rig.faces, tri)
    w = np.array([0.7, 0.2, 0.5, 1.0], np.float32)
    expected = ict_rig.evaluate(w, names=rig.shape_names, vertices=keep) / 100.0
    assert np.abs(rig.evaluate(w) - expected).max() < 1e-6
    # an independent reader sees the same geometry
    mesh = trimesh.load(path, force="mesh", process=False)
    assert np.allclose(mesh.vertices, rig.neutral, atol=1e-7) and np.array_equal(mesh.faces, rig.faces)


def test_node_transform_and_dispatch(ict_rig, face, tmp_path):
    keep, tri = face
    path = write_gltf(tmp_path / "moved.glb", ict_rig.neutral[keep] / 100.0, tri, _targets(ict_rig, keep),
                      translation=(0.0, 1.5, 0.0))
    rig = load_rig(path, cache=False)
    assert np.allclose(rig.neutral - ict_rig.neutral[keep] / 100.0, [0, 1.5, 0], atol=1e-6)
    assert rig.parts["head"].shape == (len(keep),)


def test_cached_gltf_load(ict_rig, face, tmp_path):
    keep, tri = face
    path = write_gltf(tmp_path / "c.glb", ict_rig.neutral[keep] / 100.0, tri, _targets(ict_rig, keep))
    a = load_gltf(path, cache=tmp_path / "cache")
    b = load_gltf(path, cache=tmp_path / "cache")
    assert np.array_equal(a.deltas, b.deltas) and np.array_equal(a.neutral, b.neutral)


def test_targets_without_names(ict_rig, face, tmp_path):
    keep, tri = face
    path = write_gltf(tmp_path / "anon.glb", ict_rig.neutral[keep], tri, _targets(ict_rig, keep), target_names=False)
    with pytest.raises(RigError, match="no names in mesh.extras.targetNames"):
        load_gltf(path, cache=False)


def test_not_a_gltf(tmp_path):
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"\x00" * 64)
    with pytest.raises(RigError, match="not a readable glTF"):
        load_gltf(bad, cache=False)
    with pytest.raises(RigError, match="FaceXModel folder or a .gltf/.glb"):
        load_rig(tmp_path / "x.fbx") if (tmp_path / "x.fbx").write_bytes(b"1") else None
