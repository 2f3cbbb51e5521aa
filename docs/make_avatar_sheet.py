"""Draw docs/images/avatars-files.png: one frame of each kind of avatar file the reader takes, made
as the tests make them (tests/gltf_asset.py, tests/gltf_tools.py: the project's test writer,
trimesh, glTF-Transform, gltfpack, VRM 0.x and 1.0), rendered with the study pipeline's camera,
lights and shader, each labelled, with the texture that tells up from down (top red, bottom blue,
a green stripe down its left edge).

    .venv/bin/python docs/make_avatar_sheet.py   # needs the data directory and tests/tools (setup.sh)
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def main() -> None:
    from gltf_asset import asymmetric_texture, face_mesh, quadrant_texture, write_scene
    from gltf_tools import gltf_transform, gltfpack, trimesh_glb
    from PIL import Image, ImageDraw

    from model import load_rig
    from model.rigs.gltf import load_gltf
    from stimuli.rendering.render import RenderSettings, render_frame

    ict = load_rig()
    face = face_mesh(ict)
    settings = RenderSettings(width=240, height=240, supersample=1.5, workers=1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        own = write_scene(tmp / "face.glb", [{**face, "texture": asymmetric_texture()}])
        turned = {**face, "positions": face["positions"] * [-1, 1, -1], "target_names": False,
                  "targets": {k: v * [-1, 1, -1] for k, v in face["targets"].items()}}
        files = [
            ("glTF (this project's test writer)", own, {}),
            ("trimesh's exporter", trimesh_glb(tmp / "trimesh.glb", face, asymmetric_texture()), {}),
            ("KHR_mesh_quantization\n(gltf-transform quantize)", gltf_transform("quantize", own, tmp / "q.glb"), {}),
            ("EXT_meshopt_compression\n(gltf-transform meshopt)", gltf_transform("meshopt", own, tmp / "m.glb"), {}),
            ("KHR_draco_mesh_compression\n(gltf-transform draco)", gltf_transform("draco", own, tmp / "d.glb"), {}),
            ("meshopt + KHR_texture_transform\n(gltfpack -cc)", gltfpack(own, tmp / "p.glb", "-cc"), {}),
            ("KHR_texture_transform: an atlas's\nbottom-right quadrant", write_scene(
                tmp / "atlas.glb", [{**face, "texture": quadrant_texture(), "texture_extensions": {
                    "KHR_texture_transform": {"offset": [0.5, 0.5], "scale": [0.5, 0.5]}}}],
                used=["KHR_texture_transform"]), {}),
            ("VRM 0.x Perfect Sync (faces -Z),\nMouthSmileLeft = 1", write_scene(
                tmp / "a.vrm", [{**turned, "texture": asymmetric_texture()}], extensions={"VRM": {
                    "blendShapeMaster": {"blendShapeGroups": [
                        {"name": n, "binds": [{"mesh": 0, "index": k, "weight": 100}]}
                        for k, n in enumerate(("JawOpen", "MouthSmileLeft", "EyeBlinkLeft"))]}}}),
             {"mouthSmileLeft": 1.0}),
            ("VRM 1.0 Perfect Sync, MToon,\njawOpen = 0.6, eyeBlinkLeft = 1", write_scene(
                tmp / "b.vrm", [{**face, "texture": asymmetric_texture(), "target_names": False,
                                 "material_extensions": {"VRMC_materials_mtoon": {"specVersion": "1.0"}}}],
                extensions={"VRMC_vrm": {"specVersion": "1.0", "expressions": {"custom": {
                    n: {"morphTargetBinds": [{"node": 0, "index": k, "weight": 1.0}]}
                    for k, n in enumerate(("jawOpen", "mouthSmileLeft", "eyeBlinkLeft"))}}}}),
             {"jawOpen": 0.6, "eyeBlinkLeft": 1.0}),
        ]
        tiles = []
        for label, path, weights in files:
            img = Image.fromarray(render_frame(load_gltf(path, cache=False), weights, settings))
            tile = Image.new("RGB", (240, 290), (250, 250, 250))
            tile.paste(img, (0, 0))
            ImageDraw.Draw(tile).multiline_text((6, 244), label, fill=(20, 20, 20), spacing=2)
            tiles.append(tile)
    cols = 3
    sheet = Image.new("RGB", (cols * 240, -(-len(tiles) // cols) * 290), (250, 250, 250))
    for k, tile in enumerate(tiles):
        sheet.paste(tile, ((k % cols) * 240, (k // cols) * 290))
    out = ROOT / "docs" / "images" / "avatars-files.png"
    sheet.save(out)
    print(out, np.asarray(sheet).shape)


if __name__ == "__main__":
    main()
