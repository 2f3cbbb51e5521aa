"""Offscreen rendering of a blendshape rig with pyrender (EGL or OSMesa, no display needed).

:class:`FaceRenderer` owns one OpenGL context and one scene: the rig's render mesh as one
primitive (one draw call) whose per-vertex colours give each material (skin, teeth, gums, eyes,
lashes) its look, a perspective camera framing head and neck, soft three-point lighting (key,
fill, rim) over a neutral background, a plain skin shader (``stimuli/shaders``: wrapped Lambert
plus a broad highlight, cheaper than pyrender's PBR shader on a CPU rasteriser), and
anti-aliasing by supersampling (render ``supersample`` times larger, box-filter down) and/or
MSAA. pyrender always asks for 4x MSAA, which Mesa's llvmpipe runs 3x slower than no MSAA;
``msaa`` sets the sample count it gets. Per frame it evaluates the rig, recomputes
smooth vertex normals on the welded mesh and writes positions and normals into the primitive's
existing GPU vertex buffer: pyrender itself uploads a mesh only once. Every use of pyrender's
private names is in :mod:`stimuli.pyrender_adapter`.

:func:`render_frames` renders a whole clip in worker processes (one context each) and yields the
frames in order with a bounded number in flight, so memory does not grow with the clip's length.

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
import scipy.sparse as sp

from conventions.errors import InputError
from conventions.settings import problems, setting

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

log = logging.getLogger(__name__)

#: Materials (ICT-FaceKit names) that are not drawn: thin blending/occlusion layers meant for a
#: transparency pass; drawn opaque they would cover the eyes.
HIDDEN_MATERIALS = ("M_LacrimalFluid", "M_EyeBlend", "M_EyeOcclusion")

#: Base colour (linear RGB) and roughness per material name; any other material is skin.
MATERIAL_LOOK = {
    "M_Face": ((0.70, 0.48, 0.38), 0.6),
    "M_BackHead": ((0.70, 0.48, 0.38), 0.6),
    "M_GumsTongue": ((0.55, 0.22, 0.22), 0.5),
    "M_Teeth": ((0.85, 0.83, 0.76), 0.35),
    "M_ScleraLeft": ((0.88, 0.86, 0.84), 0.3),
    "M_ScleraRight": ((0.88, 0.86, 0.84), 0.3),
    "M_IrisLeft": ((0.22, 0.14, 0.09), 0.3),
    "M_IrisRight": ((0.22, 0.14, 0.09), 0.3),
    "M_EyeLashes": ((0.06, 0.05, 0.05), 0.8),
}
SKIN = MATERIAL_LOOK["M_Face"]

SHADER_DIR = os.path.join(os.path.dirname(__file__), "shaders")

#: Point the head rotates about (top of the neck), in the rig's units (ICT: cm).
PIVOT = np.array([0.0, -6.0, -2.0])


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
    frame_top: float = setting(15.0, ge=-1e4, le=1e4, unit="rig units")  # rig y at the top of the frame
    frame_bottom: float = setting(-14.5, ge=-1e4, le=1e4, unit="rig units")  # rig y at the bottom: head and neck
    workers: int = setting(2, ge=1, le=64)  # rendering processes

    def validate(self, where: str = "render") -> None:
        """Raise InputError naming every setting out of its type or range."""
        bad = problems(self, where)
        if self.frame_top <= self.frame_bottom:
            bad.append(f"{where}: frame_top ({self.frame_top:g}) must be above frame_bottom ({self.frame_bottom:g})")
        if bad:
            raise InputError("; ".join(bad))


def vertex_normal_operator(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sparse (V, F) incidence matrix A: A @ face_normals sums each vertex's adjacent faces."""
    f = np.asarray(faces, np.int64)
    rows = f.ravel()
    cols = np.repeat(np.arange(len(f)), 3)
    return sp.csr_matrix((np.ones(len(rows), np.float32), (rows, cols)), shape=(n_vertices, len(f)))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, operator: sp.csr_matrix) -> np.ndarray:
    """Unit area-weighted vertex normals (V, 3) float32 of a triangle mesh."""
    v = vertices
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    n = operator @ fn
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n.astype(np.float32)


def rotation_about(pose: np.ndarray, pivot: np.ndarray = PIVOT) -> np.ndarray:
    """The 4x4 transform that applies ``pose``'s rotation about ``pivot`` plus its translation."""
    out = np.array(pose, dtype=np.float64)
    r = out[:3, :3]
    out[:3, 3] = pose[:3, 3] + pivot - r @ pivot
    return out


class FaceRenderer:
    """One offscreen OpenGL context rendering the rig's face with given weights and head pose."""

    def __init__(self, rig, settings: RenderSettings = RenderSettings()):
        import pyrender

        from . import pyrender_adapter as adapter

        adapter.check()
        settings.validate()
        self.rig, self.settings = rig, settings
        self._normal_op = vertex_normal_operator(rig.faces, rig.n_vertices)
        self._deltas = rig.deltas.reshape(rig.n_shapes, -1)
        render = rig.render
        groups = rig.face_groups if len(rig.face_groups) == len(render.faces) else np.zeros(len(render.faces), int)
        self.scene = pyrender.Scene(bg_color=(*settings.background, 1.0), ambient_light=(0.12, 0.12, 0.12))
        self._head = pyrender.Node(name="head", matrix=np.eye(4))
        self.scene.add_node(self._head)
        neutral = rig.neutral[render.vertex]
        # One primitive for the whole head (one draw call, one buffer upload per frame), skin first
        # so that the mouth's and eyes' hidden fragments fail the depth test early. The material
        # look travels per vertex: colour_0 = opaque base colour, texcoord_0.x = roughness
        # (stimuli/shaders); an alpha below 1 would make pyrender blend the mesh as transparent.
        chosen, colors = [], np.zeros((len(render.vertex), 4), np.float32)
        rough = np.zeros((len(render.vertex), 2), np.float32)
        order = sorted(np.unique(groups), key=lambda g: MATERIAL_LOOK.get(_name(rig, g), SKIN) != SKIN)
        for g in order:
            name = _name(rig, g)
            if name in HIDDEN_MATERIALS:
                continue
            faces = render.faces[groups == g]
            iris = name.replace("Sclera", "Iris")
            if name.startswith("M_Sclera") and iris in rig.materials:
                faces = _without_cornea(faces, neutral, render.faces[groups == rig.materials.index(iris)])
            color, roughness = MATERIAL_LOOK.get(name, SKIN)
            colors[np.unique(faces)] = (*color, 1.0)
            rough[np.unique(faces), 0] = roughness
            chosen.append(faces)
        faces = np.concatenate(chosen)
        self._used = np.unique(faces)
        local = np.searchsorted(self._used, faces)
        self._vertex_ids = render.vertex[self._used]  # rig vertex of each drawn vertex
        # interleaved as pyrender lays it out: position, normal, texcoord_0, colour_0
        self._data = np.empty((len(self._used), 12), np.float32)
        self._data[:, 6:8] = rough[self._used]
        self._data[:, 8:] = colors[self._used]
        normals = vertex_normals(rig.neutral, rig.faces, self._normal_op)
        self._prim = pyrender.Primitive(positions=neutral[self._used], normals=normals[self._vertex_ids],
                                        texcoord_0=rough[self._used], color_0=colors[self._used],
                                        indices=local.astype(np.uint32))
        self.scene.add(pyrender.Mesh([self._prim], name="head"), parent_node=self._head)
        self._add_camera_and_lights(pyrender)
        self._size = (int(round(settings.width * settings.supersample)),
                      int(round(settings.height * settings.supersample)))
        self.renderer = pyrender.OffscreenRenderer(*self._size)
        adapter.use_shaders(self.renderer, SHADER_DIR)
        adapter.read_color_only(self.renderer)
        self._framebuffer_ready = False

    def _add_camera_and_lights(self, pyrender) -> None:
        st = self.settings
        aspect = st.width / st.height
        center_y = 0.5 * (st.frame_top + st.frame_bottom)
        half = 0.5 * (st.frame_top - st.frame_bottom)
        distance = half / np.tan(np.radians(st.yfov_deg) / 2)
        cam = pyrender.PerspectiveCamera(yfov=np.radians(st.yfov_deg), aspectRatio=aspect, znear=distance / 4,
                                         zfar=distance * 4)
        pose = np.eye(4)
        pose[:3, 3] = (0.0, center_y, float(self.rig.neutral[:, 2].max()) + distance)
        self.scene.add(cam, pose=pose)
        # soft three-point lighting: key upper left front, fill right, rim from behind above
        for intensity, yaw, pitch in ((2.6, -35, -25), (1.1, 45, -5), (1.8, 160, -35)):
            self.scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=intensity),
                           pose=_light_pose(yaw, pitch))

    def vertices(self, rig_weights: np.ndarray) -> np.ndarray:
        """Rig vertex positions (V, 3) float32 for rig weights (S,) in [0, 1]."""
        w = np.asarray(rig_weights, np.float32)
        active = np.flatnonzero(w)
        v = self.rig.neutral.reshape(-1).copy()
        if len(active):
            v += w[active] @ self._deltas[active]
        return v.reshape(-1, 3)

    def render(self, rig_weights: np.ndarray, pose: np.ndarray | None = None) -> np.ndarray:
        """One frame, (height, width, 3) uint8 RGB, for rig weights (S,) and a 4x4 head pose."""
        from . import pyrender_adapter as adapter

        v = self.vertices(rig_weights)
        n = vertex_normals(v, self.rig.faces, self._normal_op)
        data = self._data
        data[:, :3] = v[self._vertex_ids]
        data[:, 3:6] = n[self._vertex_ids]
        adapter.make_current(self.renderer)
        adapter.upload_vertices(self._prim, data)
        self.scene.set_pose(self._head, rotation_about(pose) if pose is not None else np.eye(4))
        color = self._render_scene()
        if self._size != (self.settings.width, self.settings.height):
            from PIL import Image

            color = np.asarray(Image.fromarray(color).resize((self.settings.width, self.settings.height),
                                                             Image.Resampling.BOX))
        return color

    def _render_scene(self) -> np.ndarray:
        from . import pyrender_adapter as adapter

        if self._framebuffer_ready:
            return self.renderer.render(self.scene)[0]
        color = adapter.render_with_msaa(self.renderer, self.scene, self.settings.msaa)
        self._framebuffer_ready = True
        return color

    def close(self) -> None:
        """Free this renderer's GL objects (:func:`stimuli.pyrender_adapter.release`)."""
        from . import pyrender_adapter as adapter

        adapter.release(self.renderer)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _name(rig, group: int) -> str:
    return rig.materials[group] if group < len(rig.materials) else ""


def _without_cornea(sclera: np.ndarray, vertices: np.ndarray, iris: np.ndarray | None) -> np.ndarray:
    """Sclera faces minus the clear cornea in front of the iris (ICT's eyeball is one closed mesh
    whose front cap is meant to be transparent; drawn opaque it hides the iris)."""
    if iris is None or not len(iris):
        return sclera
    iv = vertices[np.unique(iris)]
    center = iv[:, :2].mean(axis=0)
    radius = np.linalg.norm(iv[:, :2] - center, axis=1).max()
    c = vertices[sclera].mean(axis=1)
    cornea = (np.linalg.norm(c[:, :2] - center, axis=1) < radius) & (c[:, 2] > iv[:, 2].min())
    return sclera[~cornea]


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


def render_frames(rig, rig_weights: np.ndarray, poses: np.ndarray, settings: RenderSettings, *,
                  chunk: int = 8) -> Iterator[np.ndarray]:
    """Render one clip's frames with a :class:`RenderPool` of its own (see there)."""
    with RenderPool(rig, settings) as pool:
        yield from pool.frames(rig_weights, poses, chunk=chunk)
