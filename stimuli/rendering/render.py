"""Offscreen rendering of a blendshape rig with pyrender (EGL or OSMesa, no display needed).

:class:`FaceRenderer` owns one OpenGL context and one scene: the rig's render mesh as one
primitive (one draw call) whose per-vertex colours give each material (skin, teeth, gums, eyes,
lashes) its look, a perspective camera framing head and neck, soft three-point lighting (key,
fill, rim: :data:`LIGHTS`) over a neutral background, a plain skin shader (``stimuli/rendering/shaders``:
wrapped Lambert plus a broad highlight, cheaper than pyrender's PBR shader on a CPU rasteriser,
with the lights compiled in as constants, :func:`lights_glsl`), and
anti-aliasing by supersampling (render ``supersample`` times larger, then an area-weighted box
filter down, :mod:`stimuli.rendering.kernels`) and/or MSAA. pyrender always asks for 4x MSAA, which Mesa's
llvmpipe runs 3x slower than no MSAA; ``msaa`` sets the sample count it gets. Per frame it
evaluates the rig, recomputes smooth vertex normals on the welded mesh (:mod:`stimuli.rendering.kernels`)
and writes positions and normals into the primitive's existing GPU vertex buffer: pyrender
itself uploads a mesh only once. Every use of pyrender's private names is in
:mod:`stimuli.rendering.pyrender_adapter`.

:class:`RenderPool` renders clips in worker processes (``workers``, 2 by default: one context
and one rasteriser thread each) or in this process (``workers = 1``: Mesa's llvmpipe then
spreads the rasterising over the cores itself), and yields each clip's frames in order with a
bounded number in flight, so memory does not grow with the clip's length. A build keeps one
pool for all its clips, so the workers' start-up (about 2 s) is paid once.

Head pose: a (frames, 4, 4) rigid transform in the rig's units, applied about :data:`PIVOT`.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from conventions.errors import InputError
from conventions.settings import problems, setting

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

log = logging.getLogger(__name__)

SHADER_DIR = os.path.join(os.path.dirname(__file__), "shaders")

@dataclass(frozen=True)
class RenderSettings:
    """Image size (pixels), frame rate (frames/s) and look of the rendered clips (ranges checked by
    :mod:`conventions.settings`; H.264 yuv420p needs even sizes)."""

    width: int = setting(1280, ge=16, le=7680, even=True, unit="pixels")
    height: int = setting(720, ge=16, le=7680, even=True, unit="pixels")
    fps: float = setting(30.0, gt=0, le=240, unit="frames/s")
    supersample: float = setting(1.5, ge=1, le=4)  # render at this multiple of the size, then box-filter down
    msaa: int = setting(0, choices=(0, 2, 4, 8))  # multisample anti-aliasing samples (0: off; pyrender's is 4)
    background: tuple[float, float, float] = setting((0.42, 0.44, 0.47), ge=0, le=1, unit="linear RGB")
    yfov_deg: float = setting(22.0, ge=5, le=90, unit="degrees")  # vertical field of view
    # framing and pivot: derived from the avatar (stimuli.rendering.framing) unless given here, in rig units
    frame_top: float | None = setting(None, ge=-1e4, le=1e4, unit="rig units")  # rig y at the frame's top
    frame_bottom: float | None = setting(None, ge=-1e4, le=1e4, unit="rig units")  # rig y at its bottom
    pivot: tuple[float, float, float] | None = setting(None, ge=-1e4, le=1e4, unit="rig units")  # head turns here
    # rendering processes, one GL context and one rasteriser thread each, started once per build;
    # 1 renders in the calling process, where llvmpipe spreads the rasterising over the cores
    # itself (bench/render_scaling.py, 2 cores: 33 frames/s with 2 workers against 27 in-process);
    # set it to the number of cores on a bigger machine
    workers: int = setting(2, ge=1, le=64)

    def validate(self, where: str = "render") -> None:
        """Raise InputError naming every setting out of its type or range."""
        bad = problems(self, where)
        if self.frame_top is not None and self.frame_bottom is not None and self.frame_top <= self.frame_bottom:
            bad.append(f"{where}: frame_top ({self.frame_top:g}) must be above frame_bottom ({self.frame_bottom:g})")
        if bad:
            raise InputError("; ".join(bad))


def rotation_about(pose: np.ndarray, pivot) -> np.ndarray:
    """The 4x4 transform that applies ``pose``'s rotation about ``pivot`` plus its translation."""
    out = np.array(pose, dtype=np.float64)
    r = out[:3, :3]
    pivot = np.asarray(pivot, np.float64)
    out[:3, 3] = pose[:3, 3] + pivot - r @ pivot
    return out


class FaceRenderer:
    """One offscreen OpenGL context rendering the rig's face with given weights and head pose:
    one primitive per draw group (:mod:`stimuli.rendering.looks`), transparent ones after the opaque ones."""

    def __init__(self, rig, settings: RenderSettings = RenderSettings(), *, eye_layers: bool = True):
        import pyrender

        from stimuli.rendering import pyrender_adapter as adapter
        from stimuli.rendering.framing import framing
        from stimuli.rendering.kernels import BoxFilter
        from stimuli.rendering.looks import draw_groups

        adapter.check()
        settings.validate()
        self.rig, self.settings = rig, settings
        self.framing = framing(rig, settings)
        self._deltas = rig.deltas.reshape(rig.n_shapes, -1)
        self.scene = pyrender.Scene(bg_color=(*settings.background, 1.0), ambient_light=(0.12, 0.12, 0.12))
        self._head = pyrender.Node(name="head", matrix=np.eye(4))
        self.scene.add_node(self._head)
        self._parts = [self._primitive(pyrender, g) for g in draw_groups(rig, eye_layers=eye_layers)]
        self.scene.add(pyrender.Mesh([prim for prim, _, _ in self._parts], name="head"), parent_node=self._head)
        self._add_camera_and_lights(pyrender)
        self._size = (int(round(settings.width * settings.supersample)),
                      int(round(settings.height * settings.supersample)))
        self.renderer = pyrender.OffscreenRenderer(*self._size)
        out = (settings.width, settings.height)
        self._downsample = BoxFilter(self._size, out) if self._size != out else None
        adapter.use_shaders(self.renderer, SHADER_DIR, {"SCENE_LIGHTS": lights_glsl(LIGHTS)})
        adapter.read_color_only(self.renderer)
        self._framebuffer_ready = False

    def _primitive(self, pyrender, group):
        """(primitive, rig vertex of each of its vertices, its interleaved vertex data): position,
        normal, texcoord_0 (uv), texcoord_1 (roughness, clear coat), colour_0 (linear RGBA), as pyrender lays
        a primitive's buffer out."""
        render = self.rig.render
        used = np.unique(group.faces)
        local = np.searchsorted(used, group.faces).astype(np.uint32)
        vertex_ids = render.vertex[used]
        data = np.zeros((len(used), 14), np.float32)
        data[:, 0:3] = self.rig.neutral[vertex_ids]
        from stimuli.rendering.kernels import vertex_normals

        data[:, 3:6] = vertex_normals(self.rig.neutral, self.rig.faces)[vertex_ids]
        if render.uv is not None:
            data[:, 6:8] = render.uv[used]
        data[:, 8] = group.roughness[used]
        if group.coat is not None:
            data[:, 9] = group.coat[used]
        data[:, 10:14] = group.color[used]
        material = pyrender.MetallicRoughnessMaterial(
            alphaMode="BLEND" if group.transparent else "OPAQUE", doubleSided=group.double_sided,
            baseColorTexture=_texture(pyrender, group.texture), normalTexture=_texture(pyrender, group.normal_texture))
        prim = pyrender.Primitive(positions=data[:, 0:3], normals=data[:, 3:6], texcoord_0=data[:, 6:8],
                                  texcoord_1=data[:, 8:10], color_0=data[:, 10:14], indices=local, material=material)
        return prim, vertex_ids, data

    def _add_camera_and_lights(self, pyrender) -> None:
        """The camera, and :data:`LIGHTS` as pyrender lights (for pyrender's own shaders: the
        renderer's shader has them compiled in, :func:`lights_glsl`)."""
        cam, pose = _camera(pyrender, self.rig, self.framing, self.settings)
        self.scene.add(cam, pose=pose)
        for intensity, yaw, pitch in LIGHTS:
            self.scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=intensity),
                           pose=_light_pose(yaw, pitch))

    def vertices(self, rig_weights: np.ndarray) -> np.ndarray:
        """Rig vertex positions (V, 3) float32 for rig weights (S,) in [0, 1].

        Summed shape by shape in a fixed order, not by a BLAS product: BLAS rounds differently
        with the threads it uses and the alignment of a copied operand, so the same weights gave
        vertices one ulp apart in a few frames in a hundred, and after the codec frames up to 29
        levels apart across a fresh build."""
        w = np.asarray(rig_weights, np.float32)
        v = self.rig.neutral.reshape(-1).copy()
        scaled = np.empty_like(v)
        for i in np.flatnonzero(w):
            np.multiply(self._deltas[i], w[i], out=scaled)
            v += scaled
        return v.reshape(-1, 3)

    def render(self, rig_weights: np.ndarray, pose: np.ndarray | None = None) -> np.ndarray:
        """One frame, (height, width, 3) uint8 RGB, for rig weights (S,) and a 4x4 head pose."""
        from stimuli.rendering import pyrender_adapter as adapter
        from stimuli.rendering.kernels import gather_vertices, vertex_normals

        v = self.vertices(rig_weights)
        n = vertex_normals(v, self.rig.faces)
        adapter.make_current(self.renderer)
        for prim, vertex_ids, data in self._parts:
            gather_vertices(data, v, n, vertex_ids)
            adapter.upload_vertices(prim, data)
        self.scene.set_pose(self._head, rotation_about(pose, self.framing.pivot) if pose is not None else np.eye(4))
        gl = self._render_scene()  # RGBA, rows bottom to top
        if self._downsample is not None:
            return self._downsample(gl, flip=True)
        return np.ascontiguousarray(gl[::-1, :, :3])

    def _render_scene(self) -> np.ndarray:
        from stimuli.rendering import pyrender_adapter as adapter

        if self._framebuffer_ready:
            return self.renderer.render(self.scene)[0]
        color = adapter.render_with_msaa(self.renderer, self.scene, self.settings.msaa)
        self._framebuffer_ready = True
        return color

    def close(self) -> None:
        """Free this renderer's GL objects (:func:`stimuli.rendering.pyrender_adapter.release`)."""
        from stimuli.rendering import pyrender_adapter as adapter

        adapter.release(self.renderer)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _texture(pyrender, image):
    if image is None:
        return None
    return pyrender.Texture(source=image, source_channels="RGBA"[: image.shape[2]] if image.ndim == 3 else "R")


def _camera(pyrender, rig, f, settings: RenderSettings):
    """The pipeline's perspective camera and its pose: looking down -z at the framed span
    ``f.bottom``..``f.top``, centred on the pivot's x, in front of the rig's nearest point."""
    half = 0.5 * (f.top - f.bottom)
    distance = half / np.tan(np.radians(settings.yfov_deg) / 2)
    cam = pyrender.PerspectiveCamera(yfov=np.radians(settings.yfov_deg), aspectRatio=settings.width / settings.height,
                                     znear=distance / 4, zfar=distance * 4)
    pose = np.eye(4)
    pose[:3, 3] = (float(f.pivot[0]), 0.5 * (f.top + f.bottom), float(rig.neutral[:, 2].max()) + distance)
    return cam, pose


#: Soft three-point lighting, white directional lights (intensity, yaw and pitch in degrees,
#: :func:`_light_pose`): key upper left front, fill right, rim from behind above. They never move.
LIGHTS = ((2.6, -35.0, -25.0), (1.1, 45.0, -5.0), (1.8, 160.0, -35.0))


def lights_glsl(lights) -> str:
    """GLSL constants for the shader's ``SCENE_LIGHTS`` from lights like :data:`LIGHTS`:
    ``N_LIGHTS``, and per light the unit vector toward it (``LIGHT_TOWARD``, world space) and its
    intensity (``LIGHT_INTENSITY``; the lights are white), as float32 literals, in the order given."""
    if not lights:
        raise ValueError("the renderer's shader needs at least one directional light")

    def lit(x) -> str:
        return repr(float(np.float32(x)))

    def vec3(v) -> str:
        return f"vec3({', '.join(lit(x) for x in v)})"

    toward, intensity = [], []
    for i, yaw, pitch in lights:
        z = _light_pose(yaw, pitch)[:3, 2]  # a directional light shines along its -z
        toward.append(vec3(z / np.linalg.norm(z)))
        intensity.append(lit(i))
    n = len(lights)
    return (f"const int N_LIGHTS = {n};\n"
            f"const vec3 LIGHT_TOWARD[{n}] = vec3[{n}]({', '.join(toward)});\n"
            f"const float LIGHT_INTENSITY[{n}] = float[{n}]({', '.join(intensity)});")


def _light_pose(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Pose of a directional light shining along -z after rotating by yaw (about y) then pitch."""
    y, p = np.radians(yaw_deg), np.radians(pitch_deg)
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rx = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    pose = np.eye(4)
    pose[:3, :3] = ry @ rx
    return pose


# --- parallel rendering ---

_WORKER: FaceRenderer | None = None


def _init_worker(rig, settings: RenderSettings) -> None:
    global _WORKER
    import faulthandler

    faulthandler.enable()  # a crash in the GL stack prints where it happened
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    # one rasteriser thread per worker: the workers already use the cores (Mesa llvmpipe reads this
    # when the context is created)
    os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER = FaceRenderer(rig, settings)


def _render_chunk(weights: np.ndarray, poses: np.ndarray) -> np.ndarray:
    return np.stack([_WORKER.render(w, p) for w, p in zip(weights, poses, strict=True)])


class RenderPool:
    """Worker processes with one renderer each, kept for many clips (a build starts them once).

    ``workers <= 1`` renders in this process instead. Rendering a frame is a pure function of its
    weights and pose, so when a worker dies (Mesa's llvmpipe has been seen to crash very rarely,
    inside ``glDrawElements``) the pool is restarted and the lost chunks are rendered again, up to
    ``retries`` times per clip.
    """

    def __init__(self, rig, settings: RenderSettings, retries: int = 3):
        self.rig, self.settings, self.retries = rig, settings, retries
        self._pool = self._local = None

    def _start(self) -> None:
        ctx = mp.get_context("spawn")  # a fresh process per context: GL state does not survive fork
        self._pool = ProcessPoolExecutor(self.settings.workers, mp_context=ctx, initializer=_init_worker,
                                         initargs=(self.rig, self.settings))

    def __enter__(self) -> RenderPool:
        if self.settings.workers > 1:
            self._start()
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._local is not None:
            self._local.close()

    def frames(self, rig_weights: np.ndarray, poses: np.ndarray, *, chunk: int = 8) -> Iterator[np.ndarray]:
        """Frames (height, width, 3) uint8, in order, for rig weights (frames, S) and poses
        (frames, 4, 4); ``chunk`` frames per task, at most two tasks per worker in flight."""
        from concurrent.futures.process import BrokenProcessPool

        n = len(rig_weights)
        if poses.shape != (n, 4, 4):
            raise ValueError(f"poses have shape {poses.shape}, expected ({n}, 4, 4)")
        if self._pool is None:
            if self._local is None:
                self._local = FaceRenderer(self.rig, self.settings)
            for w, p in zip(rig_weights, poses, strict=True):
                yield self._local.render(w, p)
            return
        starts = list(range(0, n, chunk))
        limit = 2 * self.settings.workers
        pending: deque = deque()  # (start, future)
        retries = self.retries

        def submit(start):
            pending.append((start, self._pool.submit(_render_chunk, rig_weights[start:start + chunk],
                                                     poses[start:start + chunk])))

        nxt = 0
        while nxt < len(starts) or pending:
            while nxt < len(starts) and len(pending) < limit:
                submit(starts[nxt])
                nxt += 1
            start, future = pending[0]
            try:
                frames = future.result()
            except BrokenProcessPool:
                if retries <= 0:
                    raise
                retries -= 1
                log.warning("a rendering worker died; restarting the workers and rendering frames %d.. again", start)
                self._pool.shutdown(cancel_futures=True)
                self._start()
                lost = [s for s, _ in pending]
                pending.clear()
                for s in lost:
                    submit(s)
                continue
            pending.popleft()
            yield from frames


def render_frame(rig, weights: dict[str, float] | None = None, settings: RenderSettings = RenderSettings(),
                 pose: np.ndarray | None = None) -> np.ndarray:
    """One frame (height, width, 3) uint8 with the study pipeline's camera, lights and shader, for
    ARKit-named weights in [0, 1] (a look at an avatar before a long build)."""
    from model.tracks.track import validate_weights

    names = list(weights or {})
    values = np.array([float(weights[n]) for n in names], np.float32)
    validate_weights(values[None], names, where="render-frame weights")
    rig_w = (values @ rig.shape_matrix(names)) if names else np.zeros(rig.n_shapes, np.float32)
    with FaceRenderer(rig, settings) as r:
        return r.render(rig_w, pose)


@dataclass(frozen=True)
class PartImage:
    """An id render (:func:`visible_parts`): which part of the rig is the nearest opaque surface
    at each pixel. ``labels`` is (H, W) with 0 for background and ``i + 1`` for ``names[i]``."""

    names: tuple[str, ...]
    labels: np.ndarray

    def mask(self, part: str) -> np.ndarray:
        """(H, W) bool: the pixels that show ``part``."""
        return self.labels == self.names.index(part) + 1

    @property
    def head(self) -> np.ndarray:
        """(H, W) bool: every pixel the head covers."""
        return self.labels > 0

    @property
    def counts(self) -> dict[str, int]:
        """Pixels per part."""
        n = np.bincount(self.labels.ravel(), minlength=len(self.names) + 2)
        return {k: int(n[i + 1]) for i, k in enumerate(self.names)}


def visible_parts(rig, settings: RenderSettings = RenderSettings(), rig_weights: np.ndarray | None = None,
                  *, eye_layers: bool = True) -> PartImage:
    """An id render of ``rig`` with the pipeline's camera and framing: per pixel, the part
    (``Rig.parts``, the whole-face ones aside) that is the nearest opaque surface. Transparent draw
    groups (ICT's eye layers) are see-through here, as they are to a viewer's eye where their alpha
    is low."""
    import pyrender
    import trimesh

    from stimuli.rendering.framing import framing
    from stimuli.rendering.looks import draw_groups

    w = np.zeros(rig.n_shapes, np.float32) if rig_weights is None else np.asarray(rig_weights, np.float32)
    v = rig.evaluate(w)
    render = rig.render
    faces = np.concatenate([g.faces for g in draw_groups(rig, eye_layers=eye_layers) if not g.transparent])
    skip = {"face", "narrow_face", "fitting", "rigid", "lap_rigid", "landmarks68"}
    names = tuple(k for k in rig.parts if k not in skip)
    owner = np.full(rig.n_vertices, len(names))
    for i, k in enumerate(names):
        owner[rig.parts[k]] = i
    face_owner = owner[render.vertex[faces[:, 0]]]
    scene = pyrender.Scene(bg_color=(0, 0, 0, 1))
    colors = {}
    for i in range(len(names) + 1):
        f = faces[face_owner == i]
        if len(f):
            used = np.unique(f)
            mesh = trimesh.Trimesh(v[render.vertex[used]], np.searchsorted(used, f), process=False)
            colors[scene.add(pyrender.Mesh.from_trimesh(mesh, smooth=False))] = np.array([i + 1, 0, 0])
    cam, pose = _camera(pyrender, rig, framing(rig, settings), settings)
    scene.add(cam, pose=pose)
    r = pyrender.OffscreenRenderer(settings.width, settings.height)
    try:
        seg, _ = r.render(scene, flags=pyrender.RenderFlags.SEG, seg_node_map=colors)
    finally:
        from stimuli.rendering import pyrender_adapter as adapter

        adapter.release(r)
    return PartImage(names, seg[:, :, 0].astype(int))

