"""Builds small glTF 2.0 test assets from a rig with pygltflib (independently of the project's
reader): dense and sparse morph targets, an optional node transform, GLB or .gltf + .bin."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib as g


def write_gltf(path: Path, positions, triangles, targets: dict[str, np.ndarray], *, sparse=(),
               translation=None, uv=None, target_names=True) -> Path:
    blob = bytearray()
    views, accessors = [], []

    def add(array: np.ndarray, kind: str, target: int | None = None) -> int:
        data = np.ascontiguousarray(array)
        while len(blob) % 4:
            blob.append(0)
        views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes, target=target))
        blob.extend(data.tobytes())
        return len(views) - 1

    def accessor(array: np.ndarray, kind: str, ctype: int, target=None) -> int:
        view = add(array, kind, target)
        acc = g.Accessor(bufferView=view, componentType=ctype, count=len(array), type=kind)
        if kind == "VEC3":
            acc.min, acc.max = array.min(0).tolist(), array.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    pos = accessor(positions.astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER)
    idx = accessor(triangles.astype(np.uint32).reshape(-1, 1), "SCALAR", g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER)
    attrs = g.Attributes(POSITION=pos)
    if uv is not None:
        attrs.TEXCOORD_0 = accessor(uv.astype(np.float32), "VEC2", g.FLOAT, g.ARRAY_BUFFER)
    prim_targets = []
    for name, delta in targets.items():
        delta = delta.astype(np.float32)
        if name in sparse:
            moving = np.nonzero(np.any(delta != 0, axis=1))[0].astype(np.uint32)
            iv = add(moving, "SCALAR")
            vv = add(delta[moving], "VEC3")
            accessors.append(g.Accessor(componentType=g.FLOAT, count=len(delta), type="VEC3",
                                        min=delta.min(0).tolist(), max=delta.max(0).tolist(),
                                        sparse=g.Sparse(count=len(moving),
                                                        indices=g.AccessorSparseIndices(
                                                            bufferView=iv, componentType=g.UNSIGNED_INT),
                                                        values=g.AccessorSparseValues(bufferView=vv))))
            prim_targets.append(g.Attributes(POSITION=len(accessors) - 1))
        else:
            prim_targets.append(g.Attributes(POSITION=accessor(delta, "VEC3", g.FLOAT, g.ARRAY_BUFFER)))
    mesh = g.Mesh(name="head", primitives=[g.Primitive(attributes=attrs, indices=idx, targets=prim_targets)],
                  extras={"targetNames": list(targets)} if target_names else {})
    node = g.Node(mesh=0, name="head")
    if translation is not None:
        node.translation = list(map(float, translation))
    gltf = g.GLTF2(scene=0, scenes=[g.Scene(nodes=[0])], nodes=[node], meshes=[mesh],
                   accessors=accessors, bufferViews=views, buffers=[g.Buffer(byteLength=len(blob))])
    path = Path(path)
    if path.suffix == ".glb":
        gltf.set_binary_blob(bytes(blob))
        gltf.save_binary(str(path))
    else:
        bin_path = path.with_suffix(".bin")
        bin_path.write_bytes(bytes(blob))
        gltf.buffers[0].uri = bin_path.name
        gltf.save_json(str(path))
    return path
