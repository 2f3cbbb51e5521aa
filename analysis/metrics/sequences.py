"""Vertex sequences on a template mesh, as the field's systems save them (FaceFormer, CodeTalker,
SelfTalk, FaceDiffuser, UniTalker: their ``demo.py`` writes a ``.npy`` of shape (frames, 3V)).
The format is read here; nothing is written.

- ``.npy``: (frames, 3V) or (frames, V, 3) floats, in the template's units (VOCASET's FLAME head
  in metres, BIWI in millimetres); it holds no frame rate, so the caller must give one (the
  command's ``--fps``), never guessed. Read memory-mapped, so a 2-minute BIWI sequence (0.84 GB)
  is streamed, not loaded.
- ``.npz``: ``vertices`` as above and ``fps`` (frames/s); a given fps that differs is refused.
- **Template** (the neutral face the motion is measured from): ``.npy`` of (V, 3) or (3V,),
  ``.npz`` with ``vertices``, or a mesh (``.ply``, binary or ASCII, or ``.obj``; through trimesh,
  which the rendering already needs).
- **Regions** (lip and upper-face vertex indices): a text file of 0-based indices separated by
  commas and/or whitespace, as CodeTalker's and FaceDiffuser's ``regions/lve.txt`` and
  ``fdd.txt`` are written (``1, 2, 3``).

Every problem is one :class:`SequenceError` naming the file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from conventions.errors import InputError


class SequenceError(InputError):
    """A vertex sequence, template or region file that cannot be used (the message names it)."""


@dataclass(frozen=True)
class VertexSequence:
    """``vertices``: (frames, V, 3), possibly a read-only memory map; ``fps``: frames/s."""

    path: Path
    vertices: np.ndarray
    fps: float

    @property
    def frames(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[1])


def _as_frames(arr: np.ndarray, path: Path, n_vertices: int | None) -> np.ndarray:
    if arr.ndim == 3 and arr.shape[2] == 3:
        out = arr
    elif arr.ndim == 2 and arr.shape[1] % 3 == 0:
        out = arr.reshape(arr.shape[0], arr.shape[1] // 3, 3)
    else:
        raise SequenceError(f"{path}: shape {arr.shape}; a vertex sequence is (frames, 3V) or (frames, V, 3)")
    if not np.issubdtype(out.dtype, np.floating):
        raise SequenceError(f"{path}: dtype {out.dtype}; vertex positions are floats")
    if out.shape[0] < 2:
        raise SequenceError(f"{path}: {out.shape[0]} frame(s); a sequence needs at least 2")
    if n_vertices is not None and out.shape[1] != n_vertices:
        raise SequenceError(f"{path}: {out.shape[1]} vertices per frame, but the template has {n_vertices}")
    return out


def read_sequence(path, fps: float | None = None, n_vertices: int | None = None) -> VertexSequence:
    """A vertex sequence (module docstring); ``fps``: frames/s (needed for ``.npy``);
    ``n_vertices``: the template's vertex count, which the sequence must match."""
    path = Path(path)
    if fps is not None and not (np.isfinite(fps) and 0 < fps <= 240):
        raise SequenceError(f"{path}: fps = {fps!r}; a frame rate in (0, 240] frames/s")
    try:
        if path.suffix == ".npy":
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
            if fps is None:
                raise SequenceError(f"{path}: a .npy holds no frame rate; give it (--fps)")
            return VertexSequence(path, _as_frames(arr, path, n_vertices), float(fps))
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                if "vertices" not in z:
                    raise SequenceError(f"{path}: no 'vertices' array (it holds {', '.join(z.files) or 'nothing'})")
                arr = z["vertices"]
                own = float(z["fps"]) if "fps" in z else None
            if own is None and fps is None:
                raise SequenceError(f"{path}: no 'fps' in the file; give it (--fps)")
            if own is not None and fps is not None and abs(own - fps) > 1e-9:
                raise SequenceError(f"{path}: the file says {own:g} frames/s, not the {fps:g} given")
            return VertexSequence(path, _as_frames(arr, path, n_vertices), own if own is not None else float(fps))
    except (OSError, ValueError) as exc:
        raise SequenceError(f"{path}: not a readable vertex sequence ({exc})") from None
    raise SequenceError(f"{path}: a vertex sequence is a .npy or .npz file")


def read_template(path) -> np.ndarray:
    """The template's vertices, (V, 3) float64 (module docstring)."""
    path = Path(path)
    try:
        if path.suffix in (".npy", ".npz"):
            if path.suffix == ".npy":
                arr = np.load(path, allow_pickle=False)
            else:
                with np.load(path, allow_pickle=False) as z:
                    if "vertices" not in z:
                        raise SequenceError(f"{path}: no 'vertices' array")
                    arr = z["vertices"]
            arr = np.asarray(arr, float)
            arr = arr.reshape(-1, 3) if arr.ndim == 1 and arr.size % 3 == 0 else arr
        elif path.suffix in (".ply", ".obj"):
            try:
                import trimesh
            except ImportError:
                raise SequenceError(f"{path}: reading a .ply or .obj needs trimesh (pip install trimesh), or give "
                                    "the template as a .npy of (V, 3)") from None
            mesh = trimesh.load(path, process=False, force="mesh")
            arr = np.asarray(mesh.vertices, float)
        else:
            raise SequenceError(f"{path}: a template is a .npy, .npz, .ply or .obj file")
    except (OSError, ValueError) as exc:
        raise SequenceError(f"{path}: not a readable template ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3 or not len(arr) or not np.isfinite(arr).all():
        raise SequenceError(f"{path}: shape {arr.shape}; a template is (V, 3) finite positions")
    return arr


def read_regions(path, n_vertices: int) -> np.ndarray:
    """The 0-based vertex indices of a region file (module docstring), each below ``n_vertices``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SequenceError(f"{path}: not a readable region file ({exc})") from None
    tokens = [t for t in re.split(r"[,\s]+", text.strip()) if t]
    bad = [t for t in tokens if not t.isdigit()]
    if bad or not tokens:
        raise SequenceError(f"{path}: a region file holds vertex indices separated by commas or spaces"
                            + (f"; found {bad[0]!r}" if bad else "; it is empty"))
    idx = np.array(sorted(set(int(t) for t in tokens)), dtype=np.int64)
    if idx[-1] >= n_vertices:
        raise SequenceError(f"{path}: index {idx[-1]} is beyond the template's {n_vertices} vertices")
    return idx
