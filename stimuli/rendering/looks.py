"""What each part of a rig looks like when rendered: its draw groups (one concept per module: the
renderer, :mod:`stimuli.rendering.render`, only draws them).

A :class:`DrawGroup` is a set of triangles over the rig's render vertices with a base colour and
alpha per vertex (linear RGB), a roughness per vertex, optionally a base-colour texture and a
normal map, and whether it is transparent (drawn after every opaque group, blended, in the order
of its triangles) and double-sided.

**ICT-FaceKit** (materials named ``M_*``): skin, teeth, gums and tongue opaque, as before. The
eyes are drawn as ICT draws them, with their transparent layers, without ICT's textures:

- the eyeball (``M_Iris*``, the inner ball that carries ICT's eye texture) is coloured from its
  geometry: the flat iris disc in front (found from the ball's shape) gets a pupil, an iris
  gradient and a dark limbal ring; the rest is sclera, but for the ball's far side, dark, which
  shows through the pupil's opening;
- the outer shell (``M_Sclera*``: cornea and sclera, transparent in front) is a clear layer that
  shows only its specular highlight (the catchlight);
- the lacrimal fluid (the wet line on the lower lid), the eye blend (skin fading into the eye's
  corners), the eye occlusion (a soft shadow of the lids over the eye, strongest just inside the
  lids; its rim, which lies on the lid margin and would show through a closed lid, stays clear) and
  the eyelashes (dark at their roots, fading to transparent tips) are transparent layers, drawn in
  that order over the eyes. Drawn opaque, the lash cards showed as a dark grey band around each eye.

**Any other rig** (glTF): one group per material, with the file's base colour factor, base-colour
texture and normal map (``Rig.material_props``, ``Rig.textures``); materials without textures share
one opaque group (one draw call), ``alphaMode = BLEND`` ones are transparent; a rig without
materials is drawn in one skin colour.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

#: Base colour (linear RGB) and roughness per ICT material; any other material is skin.
ICT_LOOK = {
    "M_Face": ((0.70, 0.48, 0.38), 0.6),
    "M_BackHead": ((0.70, 0.48, 0.38), 0.6),
    "M_GumsTongue": ((0.55, 0.22, 0.22), 0.5),
    "M_Teeth": ((0.85, 0.83, 0.76), 0.35),
}
SKIN = ICT_LOOK["M_Face"]
SCLERA = (0.80, 0.78, 0.76)
PUPIL = (0.015, 0.012, 0.012)
IRIS_INNER, IRIS_OUTER, LIMBUS = (0.30, 0.19, 0.09), (0.17, 0.11, 0.06), (0.07, 0.05, 0.04)
LASH = (0.035, 0.028, 0.025)
LASH_REACH = 0.5  # cm (ICT): how far from the lid margin an upper lash fades out
OCCLUSION = (0.10, 0.06, 0.05)
LACRIMAL = (0.78, 0.58, 0.55)
EYE_LAYERS = ("M_LacrimalFluid", "M_EyeBlend", "M_EyeOcclusion", "M_EyeLashes")


@dataclass(frozen=True, eq=False)
class DrawGroup:
    name: str
    faces: np.ndarray  # (F, 3) int: render-vertex indices
    color: np.ndarray  # (R, 4) float32: linear RGB and alpha per render vertex
    roughness: np.ndarray  # (R,) float32
    transparent: bool = False
    coat: np.ndarray | None = None  # (R,) float32 in [0, 1]: a clear coat's highlight shows through alpha
    double_sided: bool = True
    texture: np.ndarray | None = None  # (H, W, 3 or 4) uint8 sRGB base colour
    normal_texture: np.ndarray | None = None  # (H, W, 3) uint8 tangent-space normals


def is_ict(rig) -> bool:
    """An ICT-FaceKit rig as its OBJ folder gives it (a glTF export of it carries its own look)."""
    return not rig.material_props and "M_Face" in rig.materials and "M_IrisLeft" in rig.materials


def draw_groups(rig, *, eye_layers: bool = True) -> list[DrawGroup]:
    """The rig's draw groups, opaque first (module docstring). ``eye_layers=False`` leaves ICT's
    transparent eye layers out (for the benchmark of what they cost)."""
    return _ict_groups(rig, eye_layers) if is_ict(rig) else _material_groups(rig)


def _faces_by_material(rig) -> tuple[np.ndarray, list[str]]:
    render = rig.render
    groups = rig.face_groups if len(rig.face_groups) == len(render.faces) else np.zeros(len(render.faces), int)
    names = [rig.materials[g] if g < len(rig.materials) else "" for g in range(int(groups.max(initial=0)) + 1)]
    return groups, names


def _ict_groups(rig, eye_layers: bool) -> list[DrawGroup]:
    render = rig.render
    groups, names = _faces_by_material(rig)
    n = len(render.vertex)
    color, rough = np.zeros((n, 4), np.float32), np.full(n, 0.6, np.float32)
    coat = np.zeros(n, np.float32)
    opaque, clear = [], []
    # skin first, so that the mouth's and eyes' hidden fragments fail the depth test early
    for g in sorted(set(groups.tolist()), key=lambda g: names[g] not in ("M_Face", "M_BackHead")):
        name, faces = names[g], render.faces[groups == g]
        used = np.unique(faces)
        if name.startswith("M_Iris"):
            color[used, :3], rough[used] = _eyeball_colors(rig, used), 0.3
            color[used, 3] = 1.0
            opaque.append(faces)
        elif name.startswith("M_Sclera"):  # the clear shell: its highlight only
            color[used], rough[used], coat[used] = (1.0, 1.0, 1.0, 0.0), 0.07, 1.0
            clear.append(faces)
        elif name not in EYE_LAYERS:
            base, r = ICT_LOOK.get(name, SKIN)
            color[used], rough[used] = (*base, 1.0), r
            opaque.append(faces)
    # ICT's opaque surfaces are closed or seen from outside only: their back faces are culled (a
    # render with them drawn differs by at most 1 level in a handful of pixels across extreme
    # expressions and head turns; tests/test_stimuli_render.py), which saves 12% of a frame
    out = [DrawGroup("opaque", np.concatenate(opaque), color, rough, double_sided=False)]
    layers = list(clear)
    if eye_layers:
        layers += _ict_eye_layers(rig, groups, names, color, rough, coat)
    if layers:
        out.append(DrawGroup("eye layers", np.concatenate(layers), color, rough, transparent=True, coat=coat))
    return out


def _eyeball_colors(rig, used: np.ndarray) -> np.ndarray:
    """Per render vertex of one or both eyeballs: pupil, iris, limbus or sclera, from where the
    vertex lies relative to its eye's flat iris disc."""
    render = rig.render
    pos = rig.neutral[render.vertex[used]].astype(np.float64)
    out = np.tile(np.array(SCLERA, np.float32), (len(used), 1))
    for side in (pos[:, 0] >= 0, pos[:, 0] < 0):  # the two eyes lie either side of x = 0
        if side.sum() < 20:
            continue
        p = pos[side]
        centre, axis, radius = _iris_disc(p)
        q = p - centre
        h = q @ axis
        d = np.linalg.norm(q - np.outer(h, axis), axis=1) / radius  # 1 at the iris's edge
        front = h > 0
        c = out[side]
        t = np.clip(d, 0, 1)[:, None]
        iris = (1 - t) * np.array(IRIS_INNER) + t * np.array(IRIS_OUTER)
        c[front & (d < 1.0)] = iris[front & (d < 1.0)]
        ring = front & (d >= 0.86) & (d < 1.06)
        w = (1 - np.abs(d[ring] - 0.96) / 0.10)[:, None].clip(0, 1)
        c[ring] = (1 - w) * c[ring] + w * np.array(LIMBUS)
        c[front & (d < 0.34)] = PUPIL
        c[h < -0.2 * radius] = PUPIL  # the inside of the ball, seen only through the pupil's opening
        out[side] = c
    return out


def _iris_disc(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre of the ball, axis through the iris, iris radius) of one eyeball's vertices: the ball
    is fitted as a sphere; the iris is the flat disc at its front (where the surface stops
    following the sphere)."""
    a = np.c_[2 * p, np.ones(len(p))]
    sol = np.linalg.lstsq(a, (p ** 2).sum(axis=1), rcond=None)[0]
    centre = sol[:3]
    axis = np.array([0.0, 0.0, 1.0])
    for _ in range(3):  # the disc's centre, found from the front-most vertices
        h = (p - centre) @ axis
        front = p[h > h.max() - 0.05 * np.ptp(h)]
        axis = front.mean(axis=0) - centre
        axis /= np.linalg.norm(axis)
    q = p - centre
    h = q @ axis
    d = np.linalg.norm(q - np.outer(h, axis), axis=1)
    top = h.max()
    flat = d[(h > 0) & (h > top - 0.04 * np.ptp(h))]
    ring = d[(h > 0) & (h < top - 0.12 * np.ptp(h))]
    radius = float(max(flat.max() if len(flat) else 0.0, 0.0))
    if len(ring):
        radius = 0.5 * (radius + float(ring.min()))
    return centre, axis, max(radius, 1e-6)


def _ict_eye_layers(rig, groups, names, color, rough, coat) -> list[np.ndarray]:
    """The transparent eye layers' triangles, in drawing order, with their colours and alphas set."""
    from scipy.spatial import cKDTree

    render = rig.render
    margin = cKDTree(rig.neutral[_lid_margin(rig, groups, names)])
    out = []
    for name in EYE_LAYERS:
        if name not in names:
            continue
        faces = render.faces[groups == names.index(name)]
        used = np.unique(faces)
        if name == "M_EyeLashes":  # roots at the lid margin, fading along the lash to a clear tip
            p = rig.neutral[render.vertex[used]]
            dist, nearest = margin.query(p)
            lower = p[:, 1] < margin.data[nearest, 1] - 1e-6  # cards that hang below the margin
            reach = np.where(lower, LASH_REACH * 0.5, LASH_REACH) * _scale(rig)
            alpha = np.where(lower, 0.45, 0.9) * (1 - _smoothstep(0.0, 1.0, dist / reach))
            color[used], rough[used] = np.c_[np.tile(LASH, (len(used), 1)), alpha], 0.7
        elif name == "M_EyeOcclusion":  # darkest at its rim (under the lids), clear over the eye
            rings = _rings_from_boundary(faces, used)
            # the rim itself lies on the lid margin: kept clear, or it z-fights with the closed lid
            alpha = np.select([rings == 0, rings == 1, rings == 2], [0.0, 0.4, 0.28], 0.22)
            color[used], rough[used] = np.c_[np.tile(OCCLUSION, (len(used), 1)), alpha], 0.9
        elif name == "M_EyeBlend":  # skin fading into the corners of the eye
            alpha = np.where(_rings_from_boundary(faces, used) == 0, 0.8, 0.0)
            color[used], rough[used] = np.c_[np.tile(SKIN[0], (len(used), 1)), alpha], 0.6
        else:  # lacrimal fluid: a wet, glossy line
            color[used], rough[used], coat[used] = (*LACRIMAL, 0.25), 0.15, 0.5
        out.append(faces)
    return out


def _scale(rig) -> float:
    """The rig's length unit relative to ICT's centimetres (head height over ICT's 33.8 cm)."""
    return float(np.ptp(rig.neutral[:, 1])) / 33.8


def _lid_margin(rig, groups, names) -> np.ndarray:
    """Rig vertices on the eyelids' margins: the face mesh's boundary around each eyeball."""
    from collections import Counter

    render = rig.render
    faces = rig.render.vertex[render.faces[groups == names.index("M_Face")]]
    edges = Counter(tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])))
    boundary = np.array(sorted({v for e, c in edges.items() if c == 1 for v in e}))
    near = np.zeros(len(boundary), bool)
    for part in ("eyeball_left", "eyeball_right"):
        if part in rig.parts:
            ball = rig.neutral[rig.parts[part]]
            centre, radius = ball.mean(axis=0), np.ptp(ball[:, 0]) / 2
            near |= np.linalg.norm(rig.neutral[boundary] - centre, axis=1) < 1.6 * radius
    return boundary[near]


def _smoothstep(a: float, b: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - a) / (b - a), 0, 1)
    return t * t * (3 - 2 * t)


def _rings_from_boundary(faces: np.ndarray, used: np.ndarray) -> np.ndarray:
    """Per vertex in ``used`` (sorted), its edge distance from the mesh's boundary (0 on it)."""
    from collections import Counter

    edges = Counter(tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])))
    nbr: dict[int, set] = {}
    for a, b in edges:
        nbr.setdefault(a, set()).add(b)
        nbr.setdefault(b, set()).add(a)
    dist = {v: 0 for e, c in edges.items() if c == 1 for v in e}
    queue = deque(dist)
    while queue:
        v = queue.popleft()
        for w in nbr.get(v, ()):
            if w not in dist:
                dist[w] = dist[v] + 1
                queue.append(w)
    return np.array([dist.get(int(v), 99) for v in used])


def _material_groups(rig) -> list[DrawGroup]:
    """One group per material (glTF), untextured opaque ones merged (module docstring)."""
    render = rig.render
    groups, names = _faces_by_material(rig)
    n = len(render.vertex)
    color, rough = np.tile(np.array([*SKIN[0], 1.0], np.float32), (n, 1)), np.full(n, SKIN[1], np.float32)
    props = list(rig.material_props) + [{}] * max(0, len(names) - len(rig.material_props))
    plain, out, clear = [], [], []
    for g in sorted(set(groups.tolist())):
        faces = render.faces[groups == g]
        used = np.unique(faces)
        p = props[g] if g < len(props) else {}
        if p:
            color[used] = np.asarray(p.get("base_color", (*SKIN[0], 1.0)), np.float32)
            if render.colors is not None:  # COLOR_0 multiplies the base colour factor
                color[used] *= render.colors[used]
            rough[used] = float(p.get("roughness", 0.6))
        texture = rig.textures[p["texture"]] if p.get("texture", -1) >= 0 else None
        normal = rig.textures[p["normal_texture"]] if p.get("normal_texture", -1) >= 0 else None
        transparent = p.get("alpha_mode") == "BLEND"
        if texture is None and normal is None and not transparent:
            plain.append(faces)
        elif transparent:
            clear.append(DrawGroup(names[g] or f"material {g}", faces, color, rough, transparent=True,
                                   double_sided=bool(p.get("double_sided", True)), texture=texture,
                                   normal_texture=normal))
        else:
            out.append(DrawGroup(names[g] or f"material {g}", faces, color, rough,
                                 double_sided=bool(p.get("double_sided", True)), texture=texture,
                                 normal_texture=normal))
    if plain:
        out.insert(0, DrawGroup("opaque", np.concatenate(plain), color, rough))
    return out + clear


def export_materials(rig, *, eye_layers: bool = True) -> list[dict]:
    """The look of a rig as glTF materials for :func:`model.rigs.gltf.write_gltf`: one per source
    material, its triangles, per-vertex colour and alpha (from the draw groups: ICT's eyes
    included) and roughness, transparent where its group is."""
    groups = draw_groups(rig, eye_layers=eye_layers)
    by_face = {}
    for g in groups:
        for f in map(tuple, g.faces):
            by_face[f] = g
    mat_groups, names = _faces_by_material(rig)
    out = []
    for k in sorted(set(mat_groups.tolist())):
        faces = [f for f in rig.render.faces[mat_groups == k] if tuple(f) in by_face]
        if not faces:
            continue
        faces = np.array(faces)
        g = by_face[tuple(faces[0])]
        used = np.unique(faces)
        out.append({"name": names[k] or f"material{k}", "faces": faces, "color": g.color,
                    "roughness": float(np.mean(g.roughness[used])), "transparent": g.transparent,
                    "double_sided": g.double_sided})
    return out
