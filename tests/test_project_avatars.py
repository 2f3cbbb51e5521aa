"""Avatars that people bring, rendered as a person would look at them: glTF files written by other
tools (trimesh; glTF-Transform's quantize, meshopt and draco; gltfpack), files of the project's
own making that follow the specification where other tools are not at hand (texture transforms,
VRM 0.x and 1.0 "Perfect Sync" avatars), and the files that must be refused, each with the
message a person needs. Each render is checked for what a person would see: the top of an
asymmetric texture at the top of the face, its left at the viewer's left, the framing of the
uncompressed original, and a named morph moving the avatar's named side."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from gltf_asset import asymmetric_texture, face_mesh, quadrant_texture, write_scene
from gltf_tools import glb_json, gltf_transform, gltfpack, trimesh_glb

from model.rigs.gltf import load_gltf
from model.rigs.rig import RigError
from stimuli.rendering.render import RenderSettings, render_frame

SETTINGS = RenderSettings(width=320, height=240, supersample=1.0, workers=1)
RED, BLUE, GREEN = np.array([220, 40, 40]), np.array([40, 40, 220]), np.array([40, 200, 40])


def _head(img) -> np.ndarray:
    return np.abs(img.astype(int) - img[0, 0].astype(int)).sum(axis=2) > 8


def _hue(img, which) -> np.ndarray:
    """Pixels of the head whose colour is mostly red, blue or green (lit, so not exact)."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return {"red": (r > g + 50) & (r > b + 50), "blue": (b > r + 50) & (b > g + 50),
            "green": (g > r + 50) & (g > b + 50)}[which] & _head(img)


def assert_texture_upright(img) -> None:
    """Red above blue, green at the viewer's left, each covering a good part of the face."""
    rows, cols = np.indices(img.shape[:2])
    red, blue, green = (_hue(img, c) for c in ("red", "blue", "green"))
    head = _head(img).sum()
    assert red.sum() > 0.2 * head and blue.sum() > 0.2 * head and green.sum() > 0.04 * head, \
        (red.sum(), blue.sum(), green.sum(), head)
    assert rows[red].mean() < rows[blue].mean() - 20, "the texture is upside down"
    assert cols[green].mean() < cols[_head(img)].mean() - 20, "the texture is mirrored left to right"


def _moved_side(rig, shape: str) -> float:
    """Mean image x (in [-1, 1], viewer's right positive) of the pixels a shape changes."""
    rest = render_frame(rig, {}, SETTINGS).astype(int)
    moved = render_frame(rig, {shape: 1.0}, SETTINGS).astype(int)
    changed = np.abs(moved - rest).sum(axis=2) > 30
    assert changed.sum() > 30, f"{shape} moves nothing"
    return float((np.indices(changed.shape)[1][changed].mean() / changed.shape[1]) * 2 - 1)


@pytest.fixture(scope="module")
def face(ict_rig):
    return face_mesh(ict_rig)


@pytest.fixture(scope="module")
def original(face, tmp_path_factory):
    """The textured face as this project's test writer (pygltflib) writes it, and its render."""
    path = write_scene(tmp_path_factory.mktemp("avatars") / "face.glb", [{**face, "texture": asymmetric_texture()}])
    rig = load_gltf(path, cache=False)
    return path, rig, render_frame(rig, {}, SETTINGS)


def test_render_frame_shows_the_texture_upright(original, tmp_path):
    """The acceptance test of the texture's orientation, through the command a person runs (it
    fails on the reader that passed glTF's texture coordinates to the renderer unchanged)."""
    from PIL import Image

    path = original[0]
    out = subprocess.run([sys.executable, "-m", "stimuli", "render-frame", str(path), "--out", str(tmp_path / "f.png"),
                          "--width", "320", "--height", "240"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert_texture_upright(np.asarray(Image.open(tmp_path / "f.png").convert("RGB")))


def test_a_trimesh_export_renders_upright(face, original, tmp_path):
    """trimesh keeps OpenGL's texture convention and turns it into glTF's as it writes: its file
    must look like ours (a reader flipping twice, or not at all, fails one of the two)."""
    path = trimesh_glb(tmp_path / "trimesh.glb", face, asymmetric_texture())
    rig = load_gltf(path, cache=False)
    img = render_frame(rig, {}, SETTINGS)
    assert_texture_upright(img)
    head, head0 = _head(img), _head(original[2])  # trimesh writes its own material: the shading differs
    assert (head & head0).sum() / (head | head0).sum() > 0.98


@pytest.mark.parametrize("tool, extensions", [
    ("gltf-transform quantize", {"KHR_mesh_quantization"}),
    ("gltf-transform meshopt", {"EXT_meshopt_compression", "KHR_mesh_quantization"}),
    ("gltf-transform draco", {"KHR_draco_mesh_compression"}),
    ("gltfpack -cc", {"EXT_meshopt_compression", "KHR_mesh_quantization"}),
])
def test_quantized_and_compressed_files_render_as_their_original(original, tmp_path, tool, extensions):
    src, rig0, img0 = original
    dst = tmp_path / "out.glb"
    if tool.startswith("gltfpack"):
        gltfpack(src, dst, "-cc")
    else:
        gltf_transform(tool.split()[1], src, dst)
    doc = glb_json(dst)
    assert extensions <= set(doc.get("extensionsRequired", [])), doc.get("extensionsRequired")
    if tool.startswith("gltfpack"):  # its texture coordinates are integers scaled back by a texture transform
        info = doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
        assert "KHR_texture_transform" in info["extensions"]
    rig = load_gltf(dst, cache=False)
    assert rig.shape_names == rig0.shape_names and rig.n_vertices == rig0.n_vertices
    img = render_frame(rig, {}, SETTINGS)
    assert_texture_upright(img)
    assert np.abs(img.astype(int) - img0.astype(int)).mean() < 1.0  # framing, shading and texture as the original
    jaw0, jaw = (render_frame(r, {"jawOpen": 0.8}, SETTINGS).astype(int) for r in (rig0, rig))
    assert np.abs(jaw - jaw0).mean() < 1.0 and np.abs(jaw - img.astype(int)).mean() > 1.0


def test_a_texture_transform_picks_its_part_of_an_atlas(face, tmp_path):
    """KHR_texture_transform (offset 0.5, 0.5 and scale 0.5): the face shows the atlas's bottom
    right quadrant (yellow) only; rotated a quarter turn about the origin first, the top right
    one (green) instead."""
    tt = {"KHR_texture_transform": {"offset": [0.5, 0.5], "scale": [0.5, 0.5]}}
    path = write_scene(tmp_path / "atlas.glb", [{**face, "texture": quadrant_texture(), "texture_extensions": tt}],
                       used=["KHR_texture_transform"])
    img = render_frame(load_gltf(path, cache=False), {}, SETTINGS).astype(int)
    head = _head(img)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    yellow = head & (r > b + 60) & (g > b + 60)
    assert yellow.sum() > 0.8 * head.sum(), (yellow.sum(), head.sum())
    # a quarter turn: (u, v) -> (v, -u); then scale 0.5 and offset (0.5, 0.5) give u in [0.5, 1], v in [0, 0.5]
    tt = {"KHR_texture_transform": {"offset": [0.5, 0.5], "scale": [0.5, 0.5], "rotation": float(np.pi / 2)}}
    path = write_scene(tmp_path / "turned.glb", [{**face, "texture": quadrant_texture(), "texture_extensions": tt}],
                       used=["KHR_texture_transform"])
    img = render_frame(load_gltf(path, cache=False), {}, SETTINGS).astype(int)
    g_mask = _hue(img, "green")
    assert g_mask.sum() > 0.8 * _head(img).sum(), (g_mask.sum(), _head(img).sum())


def _vrm0(face, teeth, tmp_path, *, perfect_sync=True):
    """A VRM 0.x avatar as UniVRM exports one: facing -Z (a half turn from glTF's +Z), its
    expressions in blendShapeMaster, weights 0-100; with Perfect Sync, JawOpen binds the face and
    the teeth, MouthSmileLeft and EyeBlinkLeft the face; presets (A, Blink) too."""
    def turned(m):
        p = np.asarray(m["positions"]) * [-1, 1, -1]
        return {**m, "positions": p, "targets": {k: np.asarray(d) * [-1, 1, -1] for k, d in m["targets"].items()},
                "target_names": False}
    meshes = [{**turned(face), "texture": asymmetric_texture(),
               "material_extensions": {"KHR_materials_unlit": {}}}, turned(teeth)]
    groups = [{"name": "A", "presetName": "a", "binds": [{"mesh": 0, "index": 0, "weight": 60}]},
              {"name": "Blink_L", "presetName": "blink_l", "binds": [{"mesh": 0, "index": 2, "weight": 100}]}]
    if perfect_sync:
        groups += [{"name": "JawOpen", "presetName": "unknown",
                    "binds": [{"mesh": 0, "index": 0, "weight": 100}, {"mesh": 1, "index": 0, "weight": 100}]},
                   {"name": "MouthSmileLeft", "presetName": "unknown",
                    "binds": [{"mesh": 0, "index": 1, "weight": 100}]},
                   {"name": "EyeBlinkLeft", "presetName": "unknown",
                    "binds": [{"mesh": 0, "index": 2, "weight": 100}]}]
    ext = {"VRM": {"specVersion": "0.0", "meta": {"title": "test"}, "blendShapeMaster": {"blendShapeGroups": groups}}}
    return write_scene(tmp_path / "avatar.vrm", meshes, extensions=ext, used=["KHR_materials_unlit"])


@pytest.fixture(scope="module")
def teeth(ict_rig):
    verts = ict_rig.parts["teeth"]
    inside = np.isin(ict_rig.faces, verts).all(axis=1)
    faces = ict_rig.faces[inside]
    used = np.unique(faces)
    jaw = ict_rig.deltas[ict_rig.resolve("jawOpen")[0]][used] * 0.01
    return {"name": "teeth", "positions": ict_rig.neutral[used] * 0.01, "triangles": np.searchsorted(used, faces),
            "color": [0.9, 0.9, 0.85, 1], "targets": {"jawOpen": jaw}}


def test_a_vrm0_perfect_sync_avatar_is_turned_to_face_the_camera_and_its_expressions_drive_it(face, teeth, original,
                                                                                              tmp_path):
    path = _vrm0(face, teeth, tmp_path)
    rig = load_gltf(path, cache=False)
    assert set(rig.shape_names) == {"jawOpen", "mouthSmileLeft", "eyeBlinkLeft"}  # A and Blink_L are not ARKit's
    assert rig.source_names[rig.shape_names.index("jawOpen")] == "JawOpen"
    img = render_frame(rig, {}, SETTINGS)
    assert_texture_upright(img)  # turned back: the face, not the back of the head, and not mirrored
    assert (_head(img) & _head(original[2])).sum() / (_head(img) | _head(original[2])).sum() > 0.9
    assert _moved_side(rig, "mouthSmileLeft") > 0.05  # the avatar's own left: the viewer's right
    assert _moved_side(rig, "eyeBlinkLeft") > 0.05
    teeth_part = rig.parts["teeth"]
    jaw = rig.deltas[rig.shape_names.index("jawOpen")]
    assert np.abs(jaw[teeth_part]).max() > 0.001  # the expression moves both meshes it binds


def test_a_vrm1_perfect_sync_avatar_with_mtoon_materials(face, original, tmp_path):
    """VRM 1.0 (VRMC_vrm): ARKit-named custom expressions with weights 0-1, presets beside them,
    an MToon material drawn by its base colour and texture; facing +Z as glTF does."""
    mtoon = {"VRMC_materials_mtoon": {"specVersion": "1.0", "shadeColorFactor": [0.5, 0.5, 0.5]}}
    path = write_scene(tmp_path / "avatar1.vrm", [{**face, "texture": asymmetric_texture(), "target_names": False,
                                                    "material_extensions": mtoon}], extensions={"VRMC_vrm": {
        "specVersion": "1.0", "meta": {"name": "test"}, "expressions": {
            "preset": {"aa": {"morphTargetBinds": [{"node": 0, "index": 0, "weight": 0.6}]},
                       "blinkLeft": {"morphTargetBinds": [{"node": 0, "index": 2, "weight": 1.0}]}},
            "custom": {"jawOpen": {"morphTargetBinds": [{"node": 0, "index": 0, "weight": 1.0}]},
                       "mouthSmileLeft": {"morphTargetBinds": [{"node": 0, "index": 1, "weight": 0.5}]}}}}})
    rig = load_gltf(path, cache=False)
    assert set(rig.shape_names) == {"jawOpen", "mouthSmileLeft"}
    img = render_frame(rig, {}, SETTINGS)
    assert_texture_upright(img)
    assert np.abs(img.astype(int) - original[2].astype(int)).mean() < 1.0
    assert _moved_side(rig, "mouthSmileLeft") > 0.05
    half = rig.deltas[rig.shape_names.index("mouthSmileLeft")]
    full = load_gltf(original[0], cache=False)
    assert np.allclose(half, 0.5 * full.deltas[full.shape_names.index("mouthSmileLeft")], atol=1e-7)  # its weight


def test_a_vrm_without_arkit_expressions_is_refused_naming_them(face, teeth, tmp_path):
    path = _vrm0(face, teeth, tmp_path, perfect_sync=False)
    with pytest.raises(RigError, match=r"a VRM 0.x avatar without ARKit expressions .*this one has: A, Blink_L"):
        load_gltf(path, cache=False)
    out = subprocess.run([sys.executable, "-m", "stimuli", "render-frame", str(path), "--out", str(tmp_path / "x.png")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 1 and "without ARKit expressions" in out.stderr and "Traceback" not in out.stderr


def test_files_that_cannot_be_read_are_refused_saying_why(original, face, tmp_path, monkeypatch):
    src = original[0]
    raw = src.read_bytes()
    cut = tmp_path / "cut.glb"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(RigError, match=rf"cut.glb: truncated GLB: its header declares {len(raw):,} bytes, the file "
                                       rf"holds {len(raw) // 2:,}"):
        load_gltf(cut, cache=False)
    short = tmp_path / "short.glb"
    short.write_bytes(raw[:7])
    with pytest.raises(RigError, match="short.glb: truncated GLB: 7 bytes, shorter than its 12-byte header"):
        load_gltf(short, cache=False)
    text = tmp_path / "notes.gltf"
    text.write_text("these are my notes")
    with pytest.raises(RigError, match="notes.gltf: not a glTF or GLB file"):
        load_gltf(text, cache=False)
    basis = write_scene(tmp_path / "basis.glb", [face], required=["KHR_texture_basisu"])
    with pytest.raises(RigError, match="requires the glTF extension\\(s\\) KHR_texture_basisu, which this reader does "
                                       "not support"):
        load_gltf(basis, cache=False)
    packed = gltf_transform("meshopt", src, tmp_path / "packed.glb")
    monkeypatch.setitem(sys.modules, "meshopt", None)  # as if the decoder were not installed
    with pytest.raises(RigError, match="uses EXT_meshopt_compression; install its decoder to read it: pip install "
                                       "meshopt"):
        load_gltf(packed, cache=False)
