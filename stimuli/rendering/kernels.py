"""The renderer's per-frame CPU work as compiled kernels (numba, ``nogil``): smooth vertex
normals, the gather of positions and normals into a vertex buffer, and the area-weighted box
filter that brings a supersampled frame down to its size.

Kept apart so that importing :mod:`stimuli` does not import numba; compiled on first use and
cached on disk. All are serial loops in a fixed order, so their results do not depend on the
machine's threads (a frame is a pure function of its weights and pose).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _normals(v, faces, out):
    out[:] = 0.0
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        e1x, e1y, e1z = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
        e2x, e2y, e2z = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        for k in (a, b, c):
            out[k, 0] += nx
            out[k, 1] += ny
            out[k, 2] += nz
    for i in range(out.shape[0]):
        n = np.sqrt(out[i, 0] * out[i, 0] + out[i, 1] * out[i, 1] + out[i, 2] * out[i, 2])
        n = max(n, 1e-12)
        out[i, 0] /= n
        out[i, 1] /= n
        out[i, 2] /= n


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals (V, 3) float32 of a triangle mesh (vertices (V, 3),
    faces (F, 3) indices); a vertex in no face, or only in degenerate ones, gets (0, 0, 0)."""
    out = np.empty((len(vertices), 3), np.float32)
    _normals(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(faces, np.int32), out)
    return out


@numba.njit(cache=True, nogil=True)
def _gather(vertices, normals, ids, data):
    for k in range(ids.shape[0]):
        i = ids[k]
        for c in range(3):
            data[k, c] = vertices[i, c]
            data[k, 3 + c] = normals[i, c]


def gather_vertices(data: np.ndarray, vertices: np.ndarray, normals: np.ndarray, ids: np.ndarray) -> None:
    """Write ``vertices[ids]`` and ``normals[ids]`` (float32 (V, 3)) into columns 0-2 and 3-5 of
    ``data`` (an interleaved (len(ids), C) float32 vertex buffer), in place."""
    if data.dtype != np.float32 or data.ndim != 2 or data.shape[0] != len(ids) or data.shape[1] < 6:
        raise ValueError(f"a vertex buffer of {len(ids)} rows and at least 6 float32 columns is needed, "
                         f"not {data.shape} {data.dtype}")
    if vertices.shape != normals.shape or (len(ids) and not 0 <= ids.min() <= ids.max() < len(vertices)):
        raise ValueError(f"vertex ids must index the {len(vertices)} vertices and normals")  # numba does not check
    _gather(np.ascontiguousarray(vertices, np.float32), np.ascontiguousarray(normals, np.float32),
            np.ascontiguousarray(ids), data)


@dataclass(frozen=True)
class BoxTaps:
    """One axis of an area-weighted box filter from ``n_in`` to ``n_out`` samples: output ``i``
    is the mean of the input over the span ``[i * s, (i + 1) * s)``, ``s = n_in / n_out``;
    ``index[i, t]`` and ``weight[i, t]`` are its taps (weights sum to 1; unused taps weigh 0)."""

    index: np.ndarray  # (n_out, taps) int32
    weight: np.ndarray  # (n_out, taps) float32


def box_taps(n_in: int, n_out: int) -> BoxTaps:
    """The taps of one axis (:class:`BoxTaps`), from the exact overlap of each output span with
    each input sample."""
    if not 0 < n_out <= n_in:
        raise ValueError(f"a box filter reduces {n_in} samples to between 1 and {n_in}, not {n_out}")
    s = n_in / n_out
    spans = [range(int(np.floor(i * s)), min(int(np.ceil((i + 1) * s)), n_in)) for i in range(n_out)]
    index = np.zeros((n_out, max(map(len, spans))), np.int32)
    weight = np.zeros(index.shape, np.float32)
    for i, span in enumerate(spans):
        lo, hi = i * s, (i + 1) * s
        for t, k in enumerate(span):
            index[i, t] = k
            weight[i, t] = (min(hi, k + 1) - max(lo, k)) / s
    return BoxTaps(index, weight)


@numba.njit(cache=True, nogil=True)
def _box(img, flip, yi, yw, xi, xw, tmp, out):
    h_in, w_in, ch = img.shape
    row = w_in * ch
    flat = img.reshape(h_in, row)
    for i in range(out.shape[0]):
        # along y, a whole row at a time (every channel, so the loop runs over contiguous memory),
        # into float32: the first tap sets the row, the others add to it
        src = flat[h_in - 1 - yi[i, 0] if flip else yi[i, 0]]
        w = yw[i, 0]
        for m in range(row):
            tmp[m] = w * np.float32(src[m])
        for t in range(1, yi.shape[1]):
            src = flat[h_in - 1 - yi[i, t] if flip else yi[i, t]]
            w = yw[i, t]
            for m in range(row):
                tmp[m] += w * np.float32(src[m])
        o = out[i]
        for j in range(out.shape[1]):  # then along x, the three colour channels at once, rounded
            r = g = b = np.float32(0.0)
            for t in range(xi.shape[1]):
                w, k = xw[j, t], xi[j, t] * ch
                r += w * tmp[k]
                g += w * tmp[k + 1]
                b += w * tmp[k + 2]
            o[j, 0] = np.uint8(min(np.float32(255.0), r + np.float32(0.5)))
            o[j, 1] = np.uint8(min(np.float32(255.0), g + np.float32(0.5)))
            o[j, 2] = np.uint8(min(np.float32(255.0), b + np.float32(0.5)))


class BoxFilter:
    """Area-weighted box filter of (H_in, W_in, 3 or 4) uint8 images down to (height, width, 3);
    ``flip`` also turns the image upside down (OpenGL's rows run bottom to top). One instance
    serves one thread (it reuses a buffer)."""

    def __init__(self, size_in: tuple[int, int], size_out: tuple[int, int]):
        (w_in, h_in), (w, h) = size_in, size_out
        self.x, self.y = box_taps(w_in, w), box_taps(h_in, h)
        self._tmp: np.ndarray | None = None  # one row, (W_in * channels,) float32, reused frame to frame
        self.shape = (h, w, 3)

    def __call__(self, image: np.ndarray, flip: bool = False) -> np.ndarray:
        out = np.empty(self.shape, np.uint8)
        if self._tmp is None or len(self._tmp) != image.shape[1] * image.shape[2]:
            self._tmp = np.empty(image.shape[1] * image.shape[2], np.float32)
        y, x = self.y, self.x
        _box(np.ascontiguousarray(image), flip, y.index, y.weight, x.index, x.weight, self._tmp, out)
        return out
