"""Rigs from glTF 2.0 (``.gltf`` / ``.glb``) morph targets, the format VR avatars ship in, and a
writer of them (:func:`write_gltf`).

Every mesh primitive (triangles) of the default scene becomes part of one rig, with its node's
world transform applied (to positions, and the linear part to morph deltas), so several meshes
(head, eyes, teeth) and nested node transforms come out where the file puts them. Units are the
file's, metres by the glTF specification. Morph targets are named, in this order of precedence, by
``mesh.extras.targetNames`` (Blender, three.js and most avatar tools), the first primitive's
``extras.targetNames``, the names of the targets' POSITION accessors, or, in a VRM file, the
expression (blend shape group) bound to the target when it has an ARKit name (VRM "Perfect Sync"
avatars); names that are not ARKit names (or known extensions, see :mod:`model.shapes`) are skipped
and listed in the log. A target missing from one primitive is zero there. Sparse accessors are read.

Appearance is kept: each glTF material becomes one of the rig's materials (its ``face_groups``),
with ``Rig.material_props`` (base colour factor, roughness, metallic, alpha mode, double-sidedness
and its base-colour and normal textures, decoded into ``Rig.textures``); vertex colours
(``COLOR_0``) are kept in the render mesh. Named nodes' world positions are kept in ``Rig.joints``
(the framing of :mod:`stimuli.framing` looks for a neck there).

glTF vertices are already split at UV seams, so the rig's vertex order is the file's (primitives
concatenated in node order) and the render mesh maps each vertex to itself. Parts: one per mesh,
named by the mesh (or ``mesh<i>``).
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


def _scene_nodes(gltf) -> list[tuple[int, np.ndarray]]:
    """(node index, world matrix) for every node of the default scene, depth first."""
    scene_index = gltf.scene if gltf.scene is not None else 0
    roots = gltf.scenes[scene_index].nodes if gltf.scenes else range(len(gltf.nodes))
    out = []
    stack = [(n, np.eye(4)) for n in reversed(list(roots))]
    while stack:
        n, parent = stack.pop()
        world = parent @ _node_matrix(gltf.nodes[n])
        out.append((n, world))
        stack.extend((c, world) for c in reversed(gltf.nodes[n].children or []))
    return out


def _mesh_nodes(gltf) -> list[tuple[int, np.ndarray]]:
    """(mesh index, world matrix) for every node with a mesh in the default scene."""
    return [(gltf.nodes[n].mesh, w) for n, w in _scene_nodes(gltf) if gltf.nodes[n].mesh is not None]


def _joints(gltf) -> dict[str, tuple[float, float, float]]:
    """World positions of the default scene's named nodes (a skeleton's Head, Neck, ...)."""
    return {gltf.nodes[n].name: tuple(float(c) for c in w[:3, 3]) for n, w in _scene_nodes(gltf)
            if gltf.nodes[n].name}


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
    uv, nrm, col = np.concatenate(g.uvs), np.concatenate(g.normals), np.concatenate(g.colors)
    render = RenderMesh(np.arange(g.offset, dtype=np.int32), faces_arr,
                        None if np.isnan(uv).all() else np.nan_to_num(uv),
                        None if np.isnan(nrm).all() else np.nan_to_num(nrm),
                        None if np.isnan(col).all() else np.nan_to_num(col, nan=1.0))
    materials, props, textures = _materials(r, path)
    return Rig(name=path.stem, neutral=np.concatenate(g.positions).astype(np.float32),
               deltas=np.concatenate(g.deltas, axis=1).astype(np.float32), shape_names=tuple(shape_names),
               source_names=tuple(source_names), faces=faces_arr, render=render,
               face_groups=np.concatenate(g.groups).astype(np.int16), materials=materials, parts=g.parts,
               units="m", fingerprint=fingerprint, material_props=props, textures=textures, joints=_joints(r.gltf))


def _materials(r: _Reader, path: Path) -> tuple[tuple[str, ...], tuple[dict, ...], tuple[np.ndarray, ...]]:
    """(names, properties, decoded textures) of the file's materials, plus a last default one for
    primitives without a material."""
    textures: list[np.ndarray] = []
    index: dict[int, int] = {}

    def texture(info) -> int:
        if info is None or info.index is None:
            return -1
        if info.index not in index:
            image = _image(r, r.gltf.textures[info.index].source, path)
            if image is None:
                return -1
            index[info.index] = len(textures)
            textures.append(image)
        return index[info.index]

    names, props = [], []
    for k, m in enumerate(r.gltf.materials or []):
        pbr = m.pbrMetallicRoughness
        names.append(m.name or f"material{k}")
        props.append({"base_color": list(pbr.baseColorFactor if pbr and pbr.baseColorFactor else [1, 1, 1, 1]),
                      "roughness": float(pbr.roughnessFactor if pbr and pbr.roughnessFactor is not None else 1.0),
                      "metallic": float(pbr.metallicFactor if pbr and pbr.metallicFactor is not None else 1.0),
                      "alpha_mode": m.alphaMode or "OPAQUE", "double_sided": bool(m.doubleSided),
                      "texture": texture(pbr.baseColorTexture if pbr else None),
                      "normal_texture": texture(m.normalTexture)})
    names.append("default")
    props.append({})
    return tuple(names), tuple(props), tuple(textures)


def _image(r: _Reader, source: int | None, path: Path) -> np.ndarray | None:
    """A glTF image decoded to (H, W, C) uint8 (PNG or JPEG, from a buffer view, a data URI or a file)."""
    import io

    from PIL import Image

    if source is None:
        return None
    img = r.gltf.images[source]
    try:
        if img.bufferView is not None:
            view = r.gltf.bufferViews[img.bufferView]
            data = r.buffer(view.buffer)[(view.byteOffset or 0):(view.byteOffset or 0) + view.byteLength]
        elif img.uri and img.uri.startswith("data:"):
            import base64

            data = base64.b64decode(img.uri.split(",", 1)[1])
        elif img.uri:
            data = (path.parent / img.uri).read_bytes()
        else:
            return None
        with Image.open(io.BytesIO(data)) as im:
            return np.asarray(im.convert("RGBA" if "A" in im.mode else "RGB"))
    except (OSError, ValueError) as exc:
        log.warning("%s: image %d cannot be read (%s); its material is drawn without it", path, source, exc)
        return None


def _target_names(gltf, mesh, mesh_index: int, vrm: dict) -> list | None:
    """A mesh's morph-target names from the places exporters put them (module docstring)."""
    for extras in (mesh.extras, *(p.extras for p in mesh.primitives[:1])):
        if isinstance(extras, dict) and isinstance(extras.get("targetNames"), list):
            return extras["targetNames"]
    targets = mesh.primitives[0].targets if mesh.primitives else None
    if targets:
        names = [gltf.accessors[_position(t)].name if _position(t) is not None else None for t in targets]
        if all(names):
            return names
        if mesh_index in vrm:
            return [vrm[mesh_index].get(k, f"target{k}") for k in range(len(targets))]
    return None


def _position(target):
    return target.get("POSITION") if isinstance(target, dict) else getattr(target, "POSITION", None)


def _vrm_target_names(gltf) -> dict[int, dict[int, str]]:
    """mesh -> target index -> the VRM expression name bound to it alone (VRM 0.x blendShapeMaster,
    VRM 1.0 VRMC_vrm expressions), for files without target names."""
    out: dict[int, dict[int, str]] = {}
    ext = gltf.extensions or {}
    groups = ((ext.get("VRM") or {}).get("blendShapeMaster") or {}).get("blendShapeGroups") or []
    for grp in groups:
        binds = grp.get("binds") or []
        if len(binds) == 1 and grp.get("name"):
            out.setdefault(int(binds[0]["mesh"]), {})[int(binds[0]["index"])] = grp["name"]
    expressions = ((ext.get("VRMC_vrm") or {}).get("expressions") or {})
    for kind in ("preset", "custom"):
        for name, e in (expressions.get(kind) or {}).items():
            binds = e.get("morphTargetBinds") or []
            if len(binds) == 1:
                node = gltf.nodes[int(binds[0]["node"])]
                if node.mesh is not None:
                    out.setdefault(int(node.mesh), {})[int(binds[0]["index"])] = name
    return out


def _shape_names(gltf, nodes, path: Path) -> tuple[list[str], list[str], dict[int, list[str | None]]]:
    """(canonical shape names in order of first appearance, their source names, per mesh the
    canonical name of each morph target or None where it is not an ARKit shape)."""
    shape_names: list[str] = []
    source_names: list[str] = []
    per_mesh_names: dict[int, list[str | None]] = {}
    skipped: set[str] = set()
    vrm = _vrm_target_names(gltf)
    for mesh_index, _ in nodes:
        mesh = gltf.meshes[mesh_index]
        raw = _target_names(gltf, mesh, mesh_index, vrm)
        n_targets = max((len(p.targets or []) for p in mesh.primitives), default=0)
        if n_targets and (raw is None or len(raw) != n_targets):
            raise RigError(f"{path}: mesh {mesh.name or mesh_index} has {n_targets} morph targets but "
                           f"{'no' if raw is None else len(raw)} names (mesh.extras.targetNames, the primitives' "
                           "extras, the targets' accessor names or VRM expressions)")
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
        self.colors, self.groups = [], []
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
            pos_acc = _position(target)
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
        n_materials = len(r.gltf.materials or [])
        self.groups.append(np.full(len(idx) // 3, prim.material if prim.material is not None else n_materials))
        if attrs.COLOR_0 is not None:
            c = r.accessor(attrs.COLOR_0).astype(np.float32)
            self.colors.append(np.c_[c, np.ones(len(c), np.float32)] if c.shape[1] == 3 else c)
        else:
            self.colors.append(np.full((n, 4), np.nan, np.float32))
        self.uvs.append(r.accessor(attrs.TEXCOORD_0).astype(np.float32) if attrs.TEXCOORD_0 is not None
                        else np.full((n, 2), np.nan, np.float32))
        if attrs.NORMAL is not None:
            nrm = r.accessor(attrs.NORMAL) @ np.linalg.inv(lin).T
            self.normals.append((nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32))
        else:
            self.normals.append(np.full((n, 3), np.nan, np.float32))
        self.offset += n


# --- writing ---

def write_gltf(rig: Rig, path: str | os.PathLike, materials: list[dict], *, scale: float = 1.0,
               shapes=None) -> Path:
    """Write ``rig`` as a GLB (or ``.gltf`` + ``.bin``) that this reader, Blender and three.js load:
    one mesh named ``head`` with a primitive per material, vertex colours (``COLOR_0``, linear
    RGBA), normals, texture coordinates, and sparse morph targets named by ARKit names in
    ``mesh.extras.targetNames``. ``materials``: dicts with ``name``, ``faces`` (render-vertex
    triangles), ``color`` ((R, 4) per render vertex), ``roughness``, ``transparent``, ``double_sided``.
    ``scale`` multiplies lengths (0.01 takes ICT's centimetres to glTF's metres); ``shapes``: the
    ARKit names to write (default: every shape of the rig)."""
    import pygltflib as g

    from .shapes import canonical_names

    path = Path(path)
    shapes = canonical_names(shapes, where="export shapes") if shapes is not None else rig.shape_names
    matrix = rig.shape_matrix(shapes)
    deltas = np.tensordot(matrix, rig.deltas, axes=(1, 0)).astype(np.float32) * scale  # (shapes, V, 3)
    w = _Writer()
    render = rig.render
    normals = _vertex_normals(rig.neutral, rig.faces)
    prims, mats = [], []
    for m in materials:
        used = np.unique(m["faces"])
        vid = render.vertex[used]
        attrs = g.Attributes(POSITION=w.accessor(rig.neutral[vid] * scale, "VEC3", g.ARRAY_BUFFER, bounds=True),
                             NORMAL=w.accessor(normals[vid], "VEC3", g.ARRAY_BUFFER),
                             COLOR_0=w.accessor(np.asarray(m["color"], np.float32)[used], "VEC4", g.ARRAY_BUFFER))
        if render.uv is not None:
            attrs.TEXCOORD_0 = w.accessor(render.uv[used], "VEC2", g.ARRAY_BUFFER)
        targets = [g.Attributes(POSITION=w.sparse(d[vid])) for d in deltas]
        idx = w.accessor(np.searchsorted(used, m["faces"]).astype(np.uint32).reshape(-1, 1), "SCALAR",
                         g.ELEMENT_ARRAY_BUFFER, ctype=g.UNSIGNED_INT)
        prims.append(g.Primitive(attributes=attrs, indices=idx, targets=targets, material=len(mats)))
        mats.append(g.Material(name=m["name"], alphaMode="BLEND" if m.get("transparent") else "OPAQUE",
                               doubleSided=bool(m.get("double_sided", True)),
                               pbrMetallicRoughness=g.PbrMetallicRoughness(
                                   baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0,
                                   roughnessFactor=float(m.get("roughness", 0.6)))))
    mesh = g.Mesh(name="head", primitives=prims, extras={"targetNames": list(shapes)})
    gltf = g.GLTF2(asset=g.Asset(generator="facestudy (model.gltf.write_gltf)", version="2.0"), scene=0,
                   scenes=[g.Scene(nodes=[0])], nodes=[g.Node(mesh=0, name="head")], meshes=[mesh],
                   materials=mats, accessors=w.accessors, bufferViews=w.views,
                   buffers=[g.Buffer(byteLength=len(w.blob))])
    path.parent.mkdir(parents=True, exist_ok=True)
    from conventions.files import atomic_path

    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".glb":
            gltf.set_binary_blob(bytes(w.blob))
            gltf.save_binary(str(tmp))
        else:
            bin_path = path.with_suffix(".bin")
            bin_path.write_bytes(bytes(w.blob))
            gltf.buffers[0].uri = bin_path.name
            gltf.save_json(str(tmp))
    return path


def _vertex_normals(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals (V, 3) float32."""
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = np.zeros_like(v, dtype=np.float64)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    return (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)).astype(np.float32)


class _Writer:
    """Accessors and buffer views of one binary buffer."""

    def __init__(self):
        import pygltflib as g

        self.g = g
        self.blob, self.views, self.accessors = bytearray(), [], []

    def view(self, data: np.ndarray, target=None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        data = np.ascontiguousarray(data)
        self.views.append(self.g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=data.nbytes,
                                            target=target))
        self.blob.extend(data.tobytes())
        return len(self.views) - 1

    def accessor(self, array, kind: str, target=None, *, ctype=None, bounds=False) -> int:
        g = self.g
        array = np.asarray(array, np.uint32 if ctype == g.UNSIGNED_INT else np.float32)
        acc = g.Accessor(bufferView=self.view(array, target), componentType=ctype or g.FLOAT, count=len(array),
                         type=kind)
        if bounds:
            acc.min, acc.max = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def sparse(self, delta: np.ndarray) -> int:
        """A morph target's POSITION as a sparse accessor: only the vertices it moves."""
        g = self.g
        moving = np.flatnonzero(np.any(delta != 0, axis=1)).astype(np.uint32)
        lo, hi = (delta.min(axis=0), delta.max(axis=0)) if len(delta) else (np.zeros(3), np.zeros(3))
        acc = g.Accessor(componentType=g.FLOAT, count=len(delta), type="VEC3", min=lo.tolist(), max=hi.tolist(),
                         byteOffset=None)  # no bufferView: zeros but for the sparse values
        if len(moving):
            acc.sparse = g.Sparse(count=len(moving),
                                  indices=g.AccessorSparseIndices(bufferView=self.view(moving),
                                                                  componentType=g.UNSIGNED_INT),
                                  values=g.AccessorSparseValues(bufferView=self.view(delta[moving].astype(np.float32))))
        self.accessors.append(acc)
        return len(self.accessors) - 1
