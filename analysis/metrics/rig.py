"""Blendshape systems measured by the same metrics: their weight tracks (Live Link Face CSV or a
track ``.npz``, as ``model.data.corpus.load_capture`` reads them) become vertex sequences through
a rig (``model.load_rig``: the ICT-FaceKit folder, a glTF/GLB/VRM file), evaluated chunk by chunk
when the metrics ask for frames, never all at once. The rig and its loaders are imported only
here, when a command names a rig.

The rig's regions come from its shapes, on its ``face`` part (the skin) where it has one:

- lips: the vertices that a lip shape (``mouthFunnel``, ``mouthPucker``, ``mouthRollLower``,
  ``mouthRollUpper``) moves by at least 30% of that shape's largest displacement;
- upper face: the vertices a brow shape (``browDown``, ``browInnerUp``, ``browOuterUp``, both
  sides) moves by at least 10% of its largest displacement.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .sequences import SequenceError

LIP_SHAPES = ("mouthFunnel", "mouthPucker", "mouthRollLower", "mouthRollUpper")
UPPER_SHAPES = ("browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight")
LIP_SHARE, UPPER_SHARE = 0.3, 0.1


def load(source) -> object:
    """The rig at ``source`` (None or "ict": the ICT-FaceKit rig of the data directory)."""
    from model import load_rig

    return load_rig(None if source in (None, "ict") else source)


def regions(rig) -> tuple[np.ndarray, np.ndarray]:
    """(lip vertices, upper-face vertices) of ``rig`` from its shapes (module docstring)."""
    skin = rig.parts.get("face")

    def moved(names, share):
        found = set()
        for name in names:
            if not rig.supports(name):
                continue
            for k in rig.resolve(name):
                d = np.linalg.norm(rig.deltas[k], axis=1)
                if d.max() > 0:
                    found |= set(np.flatnonzero(d >= share * d.max()).tolist())
        idx = np.array(sorted(found), dtype=np.int64)
        return np.intersect1d(idx, skin) if skin is not None and len(skin) else idx

    lips, upper = moved(LIP_SHAPES, LIP_SHARE), moved(UPPER_SHAPES, UPPER_SHARE)
    if not len(lips) or not len(upper):
        raise SequenceError(f"rig {rig.name}: no {'lip' if not len(lips) else 'brow'} shapes to find its regions "
                            "by; give --lip-vertices and --upper-vertices")
    return lips, upper


class _Evaluated:
    """Vertex positions of a weight track through a rig, evaluated for the frames asked for:
    ``[a:b]`` gives (frames, V, 3); ``[a:b, idx, axis]`` only those vertices' coordinate."""

    def __init__(self, rig, weights: np.ndarray, names: tuple[str, ...]):
        self.rig, self.weights, self.names = rig, weights, names
        self.shape = (len(weights), rig.n_vertices, 3)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key):
        if isinstance(key, slice):
            return self.rig.evaluate(self.weights[key], self.names)
        frames, vertices, *rest = key
        out = self.rig.evaluate(self.weights[frames], self.names, vertices=np.asarray(vertices))
        return out[..., rest[0]] if rest else out


@dataclass(frozen=True)
class TrackSequence:
    """A weight track as a vertex sequence (the shape of :class:`.sequences.VertexSequence`)."""

    path: Path
    vertices: _Evaluated
    fps: float

    @property
    def frames(self) -> int:
        return len(self.vertices)

    @property
    def n_vertices(self) -> int:
        return self.vertices.shape[1]


def read_track(rig, path, fps: float | None = None) -> TrackSequence:
    """The weight track at ``path`` through ``rig``; its shapes the rig lacks are left out (their
    names are in the error if none is left)."""
    from model.data.corpus import load_capture

    path = Path(path)
    track = load_capture(path, fps=fps)
    names = tuple(n for n in track.names if rig.supports(n))
    if not names:
        raise SequenceError(f"{path}: none of its shapes ({', '.join(track.names[:8])} ...) is in rig {rig.name}")
    w = track.weights[:, [track.names.index(n) for n in names]]
    return TrackSequence(path, _Evaluated(rig, w, names), float(track.fps))
