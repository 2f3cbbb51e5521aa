"""Rigs from glTF 2.0 (``.gltf`` / ``.glb``) morph targets, the format VR avatars ship in.

Every mesh primitive (triangles) of the default scene becomes part of one rig, with its node's
world transform applied (to positions, and the linear part to morph deltas). Morph targets are
named by ``mesh.extras.targetNames``, the convention Blender, three.js and avatar tools write;
names that are not ARKit names (or known extensions, see :mod:`model.shapes`) are skipped and
listed in the log. A target missing from one primitive is zero there. Sparse accessors are read.

glTF vertices are already split at UV seams, so the rig's vertex order is the file's (primitives
concatenated in node order) and the render mesh maps each vertex to itself. Units are metres.
Parts: one per mesh, named by the mesh (or ``mesh<i>``).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from .provenance import fingerprint_files
from .rig import RenderMesh, Rig, RigError, cached
from .shapes import UnknownShapeError, canonical_name

log = logging.getLogger(__name__)

_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_TRIANGLES = 4


class _Reader:
    def __init__(self, path: Path):
        import pygltflib

        try:
            self.gltf = pygltflib.GLTF2().load(str(path))
        except Exception as exc:  # pygltflib raises bare exceptions for bad files
            raise RigError(f"{path}: not a readable glTF/GLB file ({exc})") from exc
        if self.gltf is None:
            raise RigError(f"{path}: not a readable glTF/GLB file")
        self.path = path
        self._buffers: dict[int, bytes] = {}

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            buf = self.gltf.buffers[index]
            if buf.uri is None:
                data = self.gltf.binary_blob()
            elif buf.uri.startswith("data:"):
                import base64

                data = base64.b64decode(buf.uri.split(",", 1)[1])
            else:
                data = (self.path.parent / buf.uri).read_bytes()
            if data is None or len(data) < buf.byteLength:
                raise RigError(f"{self.path}: buffer {index} holds {0 if data is None else len(data)} bytes, "
                               f"the file declares {buf.byteLength}")
            self._buffers[index] = data
        return self._buffers[index]

    def _view(self, view_index: int, offset: int, count: int, dtype, width: int) -> np.ndarray:
        view = self.gltf.bufferViews[view_index]
        data = self.buffer(view.buffer)
        start = (view.byteOffset or 0) + offset
        item = np.dtype(dtype).itemsize * width
        stride = view.byteStride or item
        need = start + stride * (count - 1) + item if count else start
        if need > (view.byteOffset or 0) + view.byteLength:
            raise RigError(f"{self.path}: an accessor reads past the end of buffer view {view_index}")
        raw = np.frombuffer(data, dtype=np.uint8, count=stride * (count - 1) + item if count else 0, offset=start)
        if stride == item:
            return raw.view(dtype).reshape(count, width).copy()
        rows = np.lib.stride_tricks.as_strided(raw, shape=(count, item), strides=(stride, 1))
        return rows.copy().view(dtype).reshape(count, width)

    def accessor(self, index: int) -> np.ndarray:
        acc = self.gltf.accessors[index]
        dtype = _COMPONENT[acc.componentType]
        width = _WIDTH[acc.type]
        if acc.bufferView is not None:
            out = self._view(acc.bufferView, acc.byteOffset or 0, acc.count, dtype, width)
        else:
            out = np.zeros((acc.count, width), dtype)
        if acc.sparse is not None:
            sp = acc.sparse
            idx = self._view(sp.indices.bufferView, sp.indices.byteOffset or 0, sp.count,
                             _COMPONENT[sp.indices.componentType], 1)[:, 0]
            vals = self._view(sp.values.bufferView, sp.values.byteOffset or 0, sp.count, dtype, width)
            out = out.copy()
            out[idx.astype(np.int64)] = vals
        if acc.normalized and np.issubdtype(dtype, np.integer):
            out = out.astype(np.float32) / np.iinfo(dtype).max
        return out


def _node_matrix(node) -> np.ndarray:
    if node.matrix is not None:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # glTF is column-major
    t = np.asarray(node.translation or [0, 0, 0], dtype=np.float64)
    x, y, z, w = node.rotation or [0, 0, 0, 1]
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
    s = np.asarray(node.scale or [1, 1, 1], dtype=np.float64)
    m = np.eye(4)
    m[:3, :3] = r * s
    m[:3, 3] = t
    return m


def _mesh_nodes(gltf) -> list[tuple[int, np.ndarray]]:
    """(mesh index, world matrix) for every node with a mesh in the default scene."""
    scene_index = gltf.scene if gltf.scene is not None else 0
    roots = gltf.scenes[scene_index].nodes if gltf.scenes else range(len(gltf.nodes))
    out = []
    stack = [(n, np.eye(4)) for n in reversed(list(roots))]
    while stack:
        n, parent = stack.pop()
        node = gltf.nodes[n]
        world = parent @ _node_matrix(node)
        if node.mesh is not None:
            out.append((node.mesh, world))
        stack.extend((c, world) for c in reversed(node.children or []))
    return out


def load_gltf(path: str | os.PathLike, *, cache=True) -> Rig:
    """Load a glTF 2.0 / GLB file's morph targets as a :class:`Rig` (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"glTF file not found: {path}")
    sources = [path]
    if path.suffix.lower() == ".gltf":  # external .bin buffers are sources too
        import json

        try:
            uris = [b.get("uri", "") for b in json.loads(path.read_text()).get("buffers", [])]
        except (ValueError, UnicodeDecodeError) as exc:
            raise RigError(f"{path}: not a readable glTF file ({exc})") from exc
        sources += [path.parent / u for u in uris if u and not u.startswith("data:")]
    fingerprint = fingerprint_files(sources, root=path.parent)
    return cached("gltf", fingerprint, lambda: _parse(path, fingerprint), cache)


def _parse(path: Path, fingerprint) -> Rig:
    r = _Reader(path)
    nodes = _mesh_nodes(r.gltf)
    if not nodes:
        raise RigError(f"{path}: the scene has no meshes")
    shape_names, source_names, per_mesh_names = _shape_names(r.gltf, nodes, path)
    g = _Geometry(len(shape_names))
    for mesh_index, world in nodes:
        mesh = r.gltf.meshes[mesh_index]
        start = g.offset
        for prim in mesh.primitives:
            g.add(r, prim, mesh, mesh_index, world, per_mesh_names[mesh_index], shape_names, path)
        g.parts[mesh.name or f"mesh{mesh_index}"] = np.arange(start, g.offset, dtype=np.int32)
    if not g.positions:
        raise RigError(f"{path}: no triangle primitives")
    faces_arr = np.concatenate(g.faces).astype(np.int32)
    uv, nrm = np.concatenate(g.uvs), np.concatenate(g.normals)
    render = RenderMesh(np.arange(g.offset, dtype=np.int32), faces_arr,
                        None if np.isnan(uv).all() else np.nan_to_num(uv),
                        None if np.isnan(nrm).all() else np.nan_to_num(nrm))
    return Rig(name=path.stem, neutral=np.concatenate(g.positions).astype(np.float32),
               deltas=np.concatenate(g.deltas, axis=1).astype(np.float32), shape_names=tuple(shape_names),
               source_names=tuple(source_names), faces=faces_arr, render=render,
               face_groups=np.zeros(len(faces_arr), np.int16), materials=(), parts=g.parts, units="m",
               fingerprint=fingerprint)


def _shape_names(gltf, nodes, path: Path) -> tuple[list[str], list[str], dict[int, list[str | None]]]:
    """(canonical shape names in order of first appearance, their source names, per mesh the
    canonical name of each morph target or None where it is not an ARKit shape)."""
    shape_names: list[str] = []
    source_names: list[str] = []
    per_mesh_names: dict[int, list[str | None]] = {}
    skipped: set[str] = set()
    for mesh_index, _ in nodes:
        mesh = gltf.meshes[mesh_index]
        raw = (mesh.extras or {}).get("targetNames") if isinstance(mesh.extras, dict) else None
        n_targets = max((len(p.targets or []) for p in mesh.primitives), default=0)
        if n_targets and (raw is None or len(raw) != n_targets):
            raise RigError(f"{path}: mesh {mesh.name or mesh_index} has {n_targets} morph targets but "
                           f"{'no' if raw is None else len(raw)} names in mesh.extras.targetNames")
        names: list[str | None] = []
        for t in raw or []:
            try:
                canon = canonical_name(t)
            except UnknownShapeError:
                skipped.add(t)
                names.append(None)
                continue
            names.append(canon)
            if canon not in shape_names:
                shape_names.append(canon)
                source_names.append(t)
        per_mesh_names[mesh_index] = names
    if skipped:
        log.info("%s: skipped morph targets that are not ARKit shapes: %s", path, ", ".join(sorted(skipped)))
    if not shape_names:
        raise RigError(f"{path}: no morph target has an ARKit name (targetNames: {sorted(skipped)})")
    return shape_names, source_names, per_mesh_names


class _Geometry:
    """Primitives concatenated in node order: positions and deltas in world space, faces, uvs, normals."""

    def __init__(self, n_shapes: int):
        self.n_shapes = n_shapes
        self.positions, self.deltas, self.faces, self.uvs, self.normals = [], [], [], [], []
        self.parts: dict[str, np.ndarray] = {}
        self.offset = 0

    def add(self, r: _Reader, prim, mesh, mesh_index: int, world: np.ndarray, target_names, shape_names,
            path: Path) -> None:
        if prim.mode not in (None, _TRIANGLES):
            log.info("%s: skipping a non-triangle primitive (mode %s) of mesh %s", path, prim.mode, mesh.name)
            return
        attrs, lin, label = prim.attributes, world[:3, :3], mesh.name or mesh_index
        if attrs.POSITION is None:
            raise RigError(f"{path}: a primitive of mesh {label} has no POSITION")
        p = r.accessor(attrs.POSITION).astype(np.float64)
        n = len(p)
        self.positions.append(p @ lin.T + world[:3, 3])
        d = np.zeros((self.n_shapes, n, 3), np.float64)
        for k, target in enumerate(prim.targets or []):
            name = target_names[k]
            pos_acc = target.get("POSITION") if isinstance(target, dict) else getattr(target, "POSITION", None)
            if name is None or pos_acc is None:
                continue
            d[shape_names.index(name)] = r.accessor(pos_acc) @ lin.T
        self.deltas.append(d)
        idx = r.accessor(prim.indices)[:, 0].astype(np.int64) if prim.indices is not None else np.arange(n)
        if len(idx) % 3:
            raise RigError(f"{path}: a triangle primitive of mesh {label} has {len(idx)} indices, not a multiple of 3")
        if idx.size and idx.max() >= n:
            raise RigError(f"{path}: a primitive of mesh {label} indexes vertex {idx.max()} of {n}")
        self.faces.append(idx.reshape(-1, 3) + self.offset)
        self.uvs.append(r.accessor(attrs.TEXCOORD_0).astype(np.float32) if attrs.TEXCOORD_0 is not None
                        else np.full((n, 2), np.nan, np.float32))
        if attrs.NORMAL is not None:
            nrm = r.accessor(attrs.NORMAL) @ np.linalg.inv(lin).T
            self.normals.append((nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32))
        else:
            self.normals.append(np.full((n, 3), np.nan, np.float32))
        self.offset += n
