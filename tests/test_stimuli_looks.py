"""Avatars fit for a perception study: ICT's eyes with their layers (no socket or opaque lash card
in sight, eyes that read as eyes, blinks that close them), and glTF avatars rendered with their own
materials, textures, meshes, node transforms and framing. Real renders of the real ICT rig."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_asset import write_scene

from stimuli.rendering.render import FaceRenderer, RenderSettings, render_frame, visible_parts

SETTINGS = RenderSettings(width=320, height=240, supersample=1.0, workers=1)


def _weights(rig, **named) -> np.ndarray:
    w = np.zeros(rig.n_shapes, np.float32)
    for name, value in named.items():
        w[list(rig.resolve(name))] = value
    return w


def _head(image: np.ndarray, background) -> np.ndarray:
    return np.abs(image.astype(int) - np.asarray(background)).sum(axis=2) > 8


BIG = RenderSettings(width=640, height=480, workers=1)


def test_no_eye_socket_and_no_opaque_lash_card_reaches_the_image(ict_rig):
    parts = visible_parts(ict_rig, BIG)
    counts = parts.counts
    socket = counts["eye_socket_left"] + counts["eye_socket_right"]
    lashes = counts["eyelashes_left"] + counts["eyelashes_right"]
    assert socket + lashes <= 0.0001 * parts.head.sum(), counts  # near zero: none at all here
    assert counts["eyeball_left"] > 200 and counts["eyeball_right"] > 200  # the eyes themselves show


def test_the_id_render_sees_lash_cards_drawn_opaque(ict_rig, monkeypatch):
    """The check above can fail: with every layer drawn opaque, as before, the lash cards show."""
    import dataclasses

    import stimuli.rendering.looks as looks

    real = looks.draw_groups
    monkeypatch.setattr(looks, "draw_groups", lambda rig, **kw: [dataclasses.replace(g, transparent=False)
                                                                 for g in real(rig, **kw)])
    counts = visible_parts(ict_rig, BIG).counts
    assert counts["eyelashes_left"] + counts["eyelashes_right"] > 100, counts


def test_the_eyes_read_as_eyes_and_no_dark_grey_rim_remains(ict_rig):
    image = render_frame(ict_rig, {}, BIG)
    a = image.astype(int)
    head = _head(image, a[0, 0])
    ys, xs = np.nonzero(head)
    box = a[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    mx, mn = box.max(axis=2), box.min(axis=2)
    dark_grey = (mx < 120) & (mx - mn < 30) & (mn > 25)  # the lash cards drawn opaque: 0.63% of the box
    assert dark_grey.mean() < 0.002, dark_grey.mean()
    parts = visible_parts(ict_rig, BIG)
    for side in ("left", "right"):  # in each eye: white sclera, a brown iris, a dark pupil
        px = a[parts.mask(f"eyeball_{side}")]
        luma = px.mean(axis=1)
        assert (luma > 150).sum() > 20, side  # sclera
        assert (luma < 62).sum() > 5, side  # pupil (the darkest at 640x480, after supersampling: ~50)
        brown = (px[:, 0] > px[:, 2] + 25) & (luma > 60) & (luma < 150)
        assert brown.sum() > 40, side  # iris


def test_blinks_close_the_eyes_and_brows_still_move(ict_rig):
    open_ = visible_parts(ict_rig, BIG).counts
    shut = visible_parts(ict_rig, BIG, _weights(ict_rig, eyeBlinkLeft=1.0, eyeBlinkRight=1.0)).counts
    for side in ("left", "right"):
        assert shut[f"eyeball_{side}"] < 0.1 * open_[f"eyeball_{side}"], (side, shut, open_)
    with FaceRenderer(ict_rig, BIG) as r:
        rest = r.render(_weights(ict_rig)).astype(int)
        raised = r.render(_weights(ict_rig, browInnerUp=1.0)).astype(int)
        closed = r.render(_weights(ict_rig, eyeBlinkLeft=1.0, eyeBlinkRight=1.0)).astype(int)
    brows = slice(120, 190), slice(240, 400)
    assert np.abs(raised - rest)[brows].mean() > 1.0  # the brows move the image there
    mx, mn = closed.max(axis=2), closed.min(axis=2)
    assert ((mx < 120) & (mx - mn < 30) & (mn > 25))[140:220, 200:440].mean() < 0.02  # no grey band when shut


@pytest.fixture(scope="module")
def ict_metres(ict_rig, tmp_path_factory):
    """The ICT head exported as glTF in metres with its look (python -m stimuli export-gltf)."""
    from model.rigs.gltf import write_gltf
    from stimuli.rendering.looks import export_materials

    path = tmp_path_factory.mktemp("gltf") / "ict-metres.glb"
    return write_gltf(ict_rig, path, export_materials(ict_rig), scale=0.01,
                      shapes=["jawOpen", "eyeBlinkLeft", "eyeBlinkRight", "mouthSmileLeft", "browInnerUp"])


def test_an_ict_export_in_metres_renders_like_the_ict_folder(ict_rig, ict_metres):
    from model.rigs.gltf import load_gltf

    gl = load_gltf(ict_metres, cache=False)
    assert gl.units == "m" and abs(np.ptp(gl.neutral[:, 1]) - np.ptp(ict_rig.neutral[:, 1]) / 100) < 1e-4
    assert set(gl.materials) >= {"M_Face", "M_IrisLeft", "M_EyeLashes"}
    assert {p["alpha_mode"] for p in gl.material_props if p} == {"OPAQUE", "BLEND"}
    st = RenderSettings(width=320, height=240, workers=1)
    for weights in ({}, {"jawOpen": 0.6, "eyeBlinkLeft": 1.0}):
        a = render_frame(ict_rig, weights, st)
        b = render_frame(gl, weights, st)
        ma, mb = _head(a, a[0, 0]), _head(b, b[0, 0])
        iou = (ma & mb).sum() / (ma | mb).sum()
        assert iou >= 0.95, (weights, iou)
        assert np.abs(a.astype(int) - b).mean() < 3.0  # its materials and eyes came along


def test_the_export_passes_the_khronos_gltf_validator(ict_metres):
    """What other tools will read: no error and no warning from the reference validator
    (tests/tools, installed by setup.sh)."""
    import json
    import subprocess
    from pathlib import Path

    tools = Path(__file__).parent / "tools"
    assert (tools / "node_modules" / "gltf-validator").is_dir(), "run setup.sh (npm ci in tests/tools)"
    out = subprocess.run(["node", str(tools / "validate-gltf.js"), str(ict_metres)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"]


def test_a_textured_gltf_shows_its_texture(ict_rig, tmp_path):
    keep = np.unique(ict_rig.faces[:9000])  # the face's front
    tri = np.searchsorted(keep, ict_rig.faces[:9000])
    render = ict_rig.render
    uv = np.zeros((ict_rig.n_vertices, 2), np.float32)
    uv[render.vertex] = render.uv  # one uv per rig vertex is enough for a checker
    checker = np.zeros((64, 64, 3), np.uint8)
    checker[:] = (220, 40, 40)
    checker[(np.add.outer(np.arange(64) // 8, np.arange(64) // 8) % 2).astype(bool)] = (40, 40, 220)
    jaw = ict_rig.deltas[ict_rig.resolve("jawOpen")[0]][keep] * 0.01
    path = write_scene(tmp_path / "textured.glb", [{"name": "face", "positions": ict_rig.neutral[keep] * 0.01,
                                                     "triangles": tri, "uv": uv[keep], "texture": checker,
                                                     "targets": {"jawOpen": jaw}}])
    from model.rigs.gltf import load_gltf

    rig = load_gltf(path, cache=False)
    assert len(rig.textures) == 1 and rig.textures[0].shape == (64, 64, 3)
    img = render_frame(rig, {}, SETTINGS).astype(int)
    head = _head(img, img[0, 0])
    px = img[head]
    red = (px[:, 0] > px[:, 2] + 40).sum()
    blue = (px[:, 2] > px[:, 0] + 40).sum()
    assert red > 0.15 * len(px) and blue > 0.15 * len(px), (red, blue, len(px))


def test_several_meshes_with_their_materials_and_a_node_transform(ict_rig, tmp_path):
    """Head skin, eyes and teeth as three meshes with their own colours, under a parent node that
    scales centimetres to metres and moves the avatar: the framing follows the avatar, the colours
    are the file's, and the silhouette is the ICT head's."""
    from model.rigs.gltf import load_gltf

    parts = {"skin": np.arange(0, 11248), "eyes": np.r_[ict_rig.parts["eyeball_left"], ict_rig.parts["eyeball_right"]],
             "teeth": ict_rig.parts["teeth"]}
    colors = {"skin": [0.6, 0.45, 0.35, 1], "eyes": [0.1, 0.2, 0.8, 1], "teeth": [0.9, 0.9, 0.85, 1]}
    meshes = []
    for name, verts in parts.items():
        inside = np.isin(ict_rig.faces, verts).all(axis=1)
        faces = ict_rig.faces[inside]
        used = np.unique(faces)
        jaw = ict_rig.deltas[ict_rig.resolve("jawOpen")[0]][used]
        meshes.append({"name": name, "positions": ict_rig.neutral[used], "triangles": np.searchsorted(used, faces),
                       "color": colors[name], "targets": {"jawOpen": jaw}})
    path = write_scene(tmp_path / "multi.glb", meshes,
                       parent={"translation": [0.4, 1.5, -0.2], "scale": [0.01, 0.01, 0.01]},
                       extra_nodes=[("Neck", (0.0, -6.0, -2.0))])
    rig = load_gltf(path, cache=False)
    assert sorted(rig.parts) == ["eyes", "skin", "teeth"] and len(rig.material_props) == 4
    assert np.allclose(rig.neutral[:, 1].max(), 1.5 + ict_rig.neutral[:11248, 1].max() * 0.01, atol=1e-4)
    assert np.allclose(rig.joints["Neck"], (0.4, 1.5 - 0.06, -0.2 - 0.02), atol=1e-6)  # parent transform applied
    from stimuli.rendering.framing import framing

    f = framing(rig, SETTINGS)
    assert "'Neck' node" in f.source and np.allclose(f.pivot, rig.joints["Neck"])
    img = render_frame(rig, {}, SETTINGS).astype(int)
    head = _head(img, img[0, 0])
    px = img[head]
    assert ((px[:, 2] > px[:, 0] + 40) & (px[:, 2] > 90)).sum() > 20  # the eyes' blue
    skin = render_frame(ict_rig, {}, SETTINGS)
    ict_head = _head(skin, skin[0, 0])
    assert (head & ict_head).sum() / (head | ict_head).sum() > 0.9  # framed like the ICT head, moved and scaled
    jaw = render_frame(rig, {"jawOpen": 0.8}, SETTINGS).astype(int)
    assert np.abs(jaw - img)[head].mean() > 0.5  # its morph target drives it


def test_render_frame_command(tmp_path, data_dir):
    import subprocess
    import sys

    from PIL import Image

    ict = data_dir / "ict-facekit" / "FaceXModel"

    def run(*args):
        return subprocess.run([sys.executable, "-m", "stimuli", "render-frame", str(ict), *map(str, args)],
                              capture_output=True, text=True, timeout=300)

    out = run("--out", tmp_path / "rest.png", "--width", 320, "--height", 240)
    assert out.returncode == 0, out.stderr
    assert "framed y -14.5 to 15.01, pivot (0, -6, -2) cm" in out.stderr
    out = run("--out", tmp_path / "jaw.png", "--width", 320, "--height", 240, "--weights", "jawOpen=0.7,eyeBlinkLeft=1")
    assert out.returncode == 0, out.stderr
    rest = np.asarray(Image.open(tmp_path / "rest.png")).astype(int)
    jaw = np.asarray(Image.open(tmp_path / "jaw.png")).astype(int)
    assert rest.shape == (240, 320, 3) and np.abs(jaw - rest)[130:200, 120:200].mean() > 2
    bad = run("--out", tmp_path / "x.png", "--weights", "jawOpen=2")
    assert bad.returncode == 1 and "jawOpen" in bad.stderr and "Traceback" not in bad.stderr
    bad = run("--out", tmp_path / "x.png", "--weights", "tongueOut=0.5")
    assert bad.returncode == 1 and "tongueOut" in bad.stderr and "Traceback" not in bad.stderr
