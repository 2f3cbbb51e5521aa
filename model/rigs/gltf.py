"""Rigs from glTF 2.0 (``.gltf`` / ``.glb``) morph targets and VRM avatars (``.vrm``), the formats
VR avatars ship in, and a writer of them (:func:`write_gltf`). The file's data (container,
buffers, accessors, quantized and compressed geometry, required extensions) is read by
:mod:`model.rigs.gltf_data`; VRM expressions by :mod:`model.rigs.vrm`.

Every mesh primitive (triangles) of the default scene becomes part of one rig, with its node's
world transform applied (to positions, and the linear part to morph deltas), so several meshes
(head, eyes, teeth) and nested node transforms come out where the file puts them. Units are the
file's, metres by the glTF specification. Morph targets are named, in this order of precedence, by
``mesh.extras.targetNames`` (Blender, three.js and most avatar tools), the first primitive's
``extras.targetNames`` or the names of the targets' POSITION accessors; names that are not ARKit
names (or known extensions, see :mod:`model.shapes`) are skipped and listed in the log. A VRM
avatar's shapes come from its ARKit-named expressions instead (:mod:`model.rigs.vrm`: VRM 0.x
``blendShapeMaster``, VRM 1.0 ``expressions``; a "Perfect Sync" avatar). A target missing from one
primitive is zero there. Sparse, quantized (``KHR_mesh_quantization``), meshopt- and
Draco-compressed data are read.

Appearance is kept: each glTF material becomes one of the rig's materials (its ``face_groups``),
with ``Rig.material_props`` (base colour factor, roughness, metallic, alpha mode, double-sidedness
and its base-colour and normal textures, decoded into ``Rig.textures`` with row 0 the image's
top); MToon and unlit materials are drawn with their base colour and texture. Vertex colours
(``COLOR_0``) are kept in the render mesh. Named nodes' world positions are kept in ``Rig.joints``
(the framing of :mod:`stimuli.rendering.framing` looks for a neck there).

**Texture coordinates**, as the specification says: glTF's origin is the image's top-left corner;
the rig's (``RenderMesh.uv``) is the bottom-left, as OpenGL samples an image uploaded bottom row
first and as OBJ files store them, so the reader turns v into 1 - v (and the writer back). A
material's coordinates are its textures' ``TEXCOORD_n`` set, with ``KHR_texture_transform``
(offset, rotation, scale, texCoord) applied before the turn.

glTF vertices are already split at UV seams, so the rig's vertex order is the file's (primitives
concatenated in node order) and the render mesh maps each vertex to itself. Parts: one per mesh,
named by the mesh (or ``mesh<i>``).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from model.provenance import fingerprint_files
from model.shapes import UnknownShapeError, canonical_name

from . import vrm
from .gltf_data import Primitive, container, parse
from .rig import RenderMesh, Rig, RigError, cached

log = logging.getLogger(__name__)

_TRIANGLES = 4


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


def _scene_nodes(gltf, root: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(node index, world matrix) for every node of the default scene, depth first; ``root``: a
    transform applied above the scene (a VRM 0.x avatar's half turn)."""
    scene_index = gltf.scene if gltf.scene is not None else 0
    roots = gltf.scenes[scene_index].nodes if gltf.scenes else range(len(gltf.nodes))
    out, seen = [], set()
    stack = [(n, root) for n in reversed(list(roots or []))]
    while stack:
        n, parent = stack.pop()
        if n in seen:
            raise RigError("the scene's node hierarchy has a cycle")
        seen.add(n)
        world = parent @ _node_matrix(gltf.nodes[n])
        out.append((n, world))
        stack.extend((c, world) for c in reversed(gltf.nodes[n].children or []))
    return out


def load_gltf(path: str | os.PathLike, *, cache=True) -> Rig:
    """Load a glTF 2.0 / GLB / VRM file's morph targets as a :class:`Rig` (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"glTF file not found: {path}")
    sources = [path]
    if path.suffix.lower() == ".gltf":  # external .bin buffers and images are sources too
        doc, _ = container(path)
        uris = [b.get("uri", "") for b in doc.get("buffers", []) if isinstance(b, dict)]
        uris += [i.get("uri", "") for i in doc.get("images", []) if isinstance(i, dict)]
        sources += [path.parent / u for u in uris if isinstance(u, str) and u and not u.startswith("data:")
                    and (path.parent / u).is_file()]
    fingerprint = fingerprint_files(sources, root=path.parent)
    return cached("gltf", fingerprint, lambda: _parse(path, fingerprint), cache)


def _parse(path: Path, fingerprint) -> Rig:
    gltf, data = parse(path)
    try:
        return _assemble(path, fingerprint, gltf, data)
    except (IndexError, KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, RigError):
            raise
        raise RigError(f"{path}: a glTF reference or value that does not fit the file ({type(exc).__name__}: "
                       f"{str(exc)[:160]})") from exc


def _assemble(path: Path, fingerprint, gltf, data) -> Rig:
    kind = vrm.version(gltf)
    world_root = vrm.TURN_VRM0 if kind == "0" else np.eye(4)
    scene = _scene_nodes(gltf, world_root)
    nodes = [(gltf.nodes[n].mesh, w) for n, w in scene if gltf.nodes[n].mesh is not None]
    if not nodes:
        raise RigError(f"{path}: the scene has no meshes")
    if kind is not None:
        shape_names, source_names, binds = _vrm_shapes(gltf, nodes, path)
    else:
        shape_names, source_names, binds = _shape_names(gltf, nodes, path)
    uv_maps = [_uv_mapping(m, path) for m in gltf.materials or []]
    g = _Geometry(len(shape_names))
    for mesh_index, world in nodes:
        mesh = gltf.meshes[mesh_index]
        start = g.offset
        for prim in mesh.primitives:
            g.add(data, prim, mesh, mesh_index, world, binds.get(mesh_index, {}), uv_maps, path)
        g.parts[mesh.name or f"mesh{mesh_index}"] = np.arange(start, g.offset, dtype=np.int32)
    if not g.positions:
        raise RigError(f"{path}: no triangle primitives")
    faces_arr = np.concatenate(g.faces).astype(np.int32)
    uv, nrm, col = np.concatenate(g.uvs), np.concatenate(g.normals), np.concatenate(g.colors)
    render = RenderMesh(np.arange(g.offset, dtype=np.int32), faces_arr,
                        None if np.isnan(uv).all() else np.nan_to_num(uv),
                        None if np.isnan(nrm).all() else np.nan_to_num(nrm),
                        None if np.isnan(col).all() else np.nan_to_num(col, nan=1.0))
    materials, props, textures = _materials(gltf, data, path)
    joints = {gltf.nodes[n].name: tuple(float(c) for c in w[:3, 3]) for n, w in scene if gltf.nodes[n].name}
    return Rig(name=path.stem, neutral=np.concatenate(g.positions).astype(np.float32),
               deltas=np.concatenate(g.deltas, axis=1).astype(np.float32), shape_names=tuple(shape_names),
               source_names=tuple(source_names), faces=faces_arr, render=render,
               face_groups=np.concatenate(g.groups).astype(np.int16), materials=materials, parts=g.parts,
               units="m", fingerprint=fingerprint, material_props=props, textures=textures, joints=joints)


def _texture_info(material):
    """The texture reference whose coordinates the rig's UVs follow: the base colour's, else the normal map's."""
    pbr = material.pbrMetallicRoughness
    return (pbr.baseColorTexture if pbr is not None else None) or material.normalTexture


def _uv_mapping(material, path: Path) -> tuple[int, np.ndarray | None]:
    """(the TEXCOORD set a material's textures use, the KHR_texture_transform matrix or None)."""
    info = _texture_info(material)
    if info is None:
        return 0, None
    n = int(info.texCoord or 0)
    ext = (info.extensions or {}).get("KHR_texture_transform")
    matrix = None
    if ext is not None:
        n = int(ext.get("texCoord", n))
        ox, oy = (ext.get("offset") or [0.0, 0.0])
        sx, sy = (ext.get("scale") or [1.0, 1.0])
        r = float(ext.get("rotation", 0.0))
        c, s = np.cos(r), np.sin(r)
        t = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]], np.float64)
        rot = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]], np.float64)
        matrix = t @ rot @ np.diag([sx, sy, 1.0])
    normal = material.normalTexture
    if normal is not None and info is not normal:
        own = (normal.extensions or {}).get("KHR_texture_transform")
        if own != ext or int(normal.texCoord or 0) != int(info.texCoord or 0):
            log.warning("%s: material %s maps its normal texture differently from its base colour; the normal map "
                        "is drawn with the base colour's texture coordinates", path, material.name)
    return n, matrix


def _materials(gltf, data, path: Path) -> tuple[tuple[str, ...], tuple[dict, ...], tuple[np.ndarray, ...]]:
    """(names, properties, decoded textures) of the file's materials, plus a last default one for
    primitives without a material."""
    textures: list[np.ndarray] = []
    index: dict[int, int] = {}

    def texture(info) -> int:
        if info is None or info.index is None:
            return -1
        if info.index not in index:
            image = _image(gltf, data, gltf.textures[info.index].source, path)
            if image is None:
                return -1
            index[info.index] = len(textures)
            textures.append(image)
        return index[info.index]

    names, props = [], []
    for k, m in enumerate(gltf.materials or []):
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


def _image(gltf, data, source: int | None, path: Path) -> np.ndarray | None:
    """A glTF image decoded to (H, W, C) uint8, row 0 the image's top (PNG or JPEG, from a buffer
    view, a data URI or a file)."""
    import base64
    import io

    from PIL import Image

    if source is None:
        return None
    img = gltf.images[source]
    try:
        if img.bufferView is not None:
            raw, _ = data.view(img.bufferView)
        elif img.uri and img.uri.startswith("data:"):
            raw = base64.b64decode(img.uri.split(",", 1)[1])
        elif img.uri:
            raw = (path.parent / img.uri).read_bytes()
        else:
            return None
        with Image.open(io.BytesIO(raw)) as im:
            return np.asarray(im.convert("RGBA" if "A" in im.mode else "RGB"))
    except (OSError, ValueError) as exc:
        log.warning("%s: image %d cannot be read (%s); its material is drawn without it", path, source, exc)
        return None


def _target_names(gltf, mesh) -> list | None:
    """A mesh's morph-target names from the places exporters put them (module docstring)."""
    for extras in (mesh.extras, *(p.extras for p in mesh.primitives[:1])):
        if isinstance(extras, dict) and isinstance(extras.get("targetNames"), list):
            return extras["targetNames"]
    targets = mesh.primitives[0].targets if mesh.primitives else None
    if targets:
        names = [gltf.accessors[_position(t)].name if _position(t) is not None else None for t in targets]
        if all(names):
            return names
    return None


def _position(target):
    return target.get("POSITION") if isinstance(target, dict) else getattr(target, "POSITION", None)


def _n_targets(mesh) -> int:
    return max((len(p.targets or []) for p in mesh.primitives), default=0)


def _shape_names(gltf, nodes, path: Path):
    """(canonical shape names in order of first appearance, their source names, per mesh
    ``{morph target: [(shape index, 1.0)]}`` for the targets with ARKit names)."""
    shape_names: list[str] = []
    source_names: list[str] = []
    binds: dict[int, dict[int, list[tuple[int, float]]]] = {}
    skipped: set[str] = set()
    for mesh_index, _ in nodes:
        mesh = gltf.meshes[mesh_index]
        raw = _target_names(gltf, mesh)
        n_targets = _n_targets(mesh)
        if n_targets and (raw is None or len(raw) != n_targets):
            raise RigError(f"{path}: mesh {mesh.name or mesh_index} has {n_targets} morph targets but "
                           f"{'no' if raw is None else len(raw)} names (mesh.extras.targetNames, the primitives' "
                           "extras or the targets' accessor names)")
        for k, t in enumerate(raw or []):
            try:
                canon = canonical_name(str(t))
            except UnknownShapeError:
                skipped.add(str(t))
                continue
            if canon not in shape_names:
                shape_names.append(canon)
                source_names.append(str(t))
            binds.setdefault(mesh_index, {})[k] = [(shape_names.index(canon), 1.0)]
    if skipped:
        log.info("%s: skipped morph targets that are not ARKit shapes: %s", path, ", ".join(sorted(skipped)))
    if not shape_names:
        raise RigError(f"{path}: no morph target has an ARKit name (targetNames: {sorted(skipped)})")
    return shape_names, source_names, binds


def _vrm_shapes(gltf, nodes, path: Path):
    """As :func:`_shape_names`, from a VRM avatar's ARKit-named expressions (:mod:`model.rigs.vrm`):
    each shape the weighted sum of the morph targets its expression binds."""
    shapes = vrm.arkit_shapes(gltf, path)
    meshes = {m for m, _ in nodes}
    binds: dict[int, dict[int, list[tuple[int, float]]]] = {}
    for s, (name, (_, expr)) in enumerate(shapes.items()):
        for mesh_index, target, weight in expr:
            if mesh_index not in meshes or not 0 <= target < _n_targets(gltf.meshes[mesh_index]):
                raise RigError(f"{path}: VRM expression {name} binds morph target {target} of mesh {mesh_index}, "
                               "which the scene does not have")
            binds.setdefault(mesh_index, {}).setdefault(target, []).append((s, weight))
    return list(shapes), [own for own, _ in shapes.values()], binds


class _Geometry:
    """Primitives concatenated in node order: positions and deltas in world space, faces, uvs, normals."""

    def __init__(self, n_shapes: int):
        self.n_shapes = n_shapes
        self.positions, self.deltas, self.faces, self.uvs, self.normals = [], [], [], [], []
        self.colors, self.groups = [], []
        self.parts: dict[str, np.ndarray] = {}
        self.offset = 0

    def add(self, data, prim, mesh, mesh_index: int, world: np.ndarray, binds, uv_maps, path: Path) -> None:
        if prim.mode not in (None, _TRIANGLES):
            log.info("%s: skipping a non-triangle primitive (mode %s) of mesh %s", path, prim.mode, mesh.name)
            return
        lin, label = world[:3, :3], mesh.name or mesh_index
        p_data = Primitive(data, prim)
        p = p_data.attribute("POSITION")
        if p is None:
            raise RigError(f"{path}: a primitive of mesh {label} has no POSITION")
        p = p.astype(np.float64)[:, :3]
        n = len(p)
        self.positions.append(p @ lin.T + world[:3, 3])
        d = np.zeros((self.n_shapes, n, 3), np.float64)
        for k, target in enumerate(prim.targets or []):
            pos_acc = _position(target)
            if pos_acc is None or k not in binds:
                continue
            delta = data.accessor(pos_acc).astype(np.float64)[:, :3] @ lin.T
            if len(delta) != n:
                raise RigError(f"{path}: morph target {k} of mesh {label} has {len(delta)} vertices, its primitive {n}")
            for s, weight in binds[k]:
                d[s] += weight * delta
        self.deltas.append(d)
        idx = p_data.indices(n)
        if len(idx) % 3:
            raise RigError(f"{path}: a triangle primitive of mesh {label} has {len(idx)} indices, not a multiple of 3")
        if idx.size and (idx.max() >= n or idx.min() < 0):
            raise RigError(f"{path}: a primitive of mesh {label} indexes vertex {idx.max()} of {n}")
        self.faces.append(idx.reshape(-1, 3) + self.offset)
        n_materials = len(uv_maps)
        material = prim.material if prim.material is not None and prim.material < n_materials else n_materials
        self.groups.append(np.full(len(idx) // 3, material))
        c = p_data.attribute("COLOR_0")
        if c is not None:
            c = c.astype(np.float32)
            self.colors.append(np.c_[c, np.ones(len(c), np.float32)] if c.shape[1] == 3 else c)
        else:
            self.colors.append(np.full((n, 4), np.nan, np.float32))
        self.uvs.append(self._uv(p_data, uv_maps[material] if material < n_materials else (0, None), n))
        nrm = p_data.attribute("NORMAL")
        if nrm is not None:
            nrm = nrm.astype(np.float64)[:, :3] @ np.linalg.inv(lin).T
            self.normals.append((nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)).astype(
                np.float32))
        else:
            self.normals.append(np.full((n, 3), np.nan, np.float32))
        self.offset += n

    @staticmethod
    def _uv(p_data, mapping, n: int) -> np.ndarray:
        """Texture coordinates in the rig's convention (origin at the image's bottom left, as
        OpenGL samples an image uploaded bottom row first): the material's TEXCOORD set, its
        KHR_texture_transform applied, then v turned into 1 - v (glTF's origin is the image's
        top left)."""
        index, matrix = mapping
        uv = p_data.attribute(f"TEXCOORD_{index}")
        if uv is None:
            return np.full((n, 2), np.nan, np.float32)
        uv = uv.astype(np.float64)[:, :2]
        if matrix is not None:
            uv = (np.c_[uv, np.ones(len(uv))] @ matrix.T)[:, :2]
        return np.c_[uv[:, 0], 1.0 - uv[:, 1]].astype(np.float32)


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

    from model.shapes import canonical_names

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
        if render.uv is not None:  # glTF's texture origin is the image's top left: v becomes 1 - v
            uv = render.uv[used]
            attrs.TEXCOORD_0 = w.accessor(np.c_[uv[:, 0], 1.0 - uv[:, 1]], "VEC2", g.ARRAY_BUFFER)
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
    gltf = g.GLTF2(asset=g.Asset(generator="facestudy (model.rigs.gltf.write_gltf)", version="2.0"), scene=0,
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
