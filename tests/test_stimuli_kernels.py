"""The renderer's per-frame CPU kernels (stimuli.rendering.kernels) against references written here
independently: numpy's scatter-add for the normals, pixel replication then block means for the
box filter, and weights worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.rendering.kernels import BoxFilter, box_taps, gather_vertices, vertex_normals


def test_vertex_normals_of_a_flat_grid_point_up_and_match_a_scatter_add():
    xs, ys = np.meshgrid(np.arange(4.0), np.arange(3.0))
    v = np.stack([xs.ravel(), ys.ravel(), np.zeros(12)], 1).astype(np.float32)
    quads = [(r * 4 + c, r * 4 + c + 1, (r + 1) * 4 + c) for r in range(2) for c in range(3)]
    quads += [(r * 4 + c + 1, (r + 1) * 4 + c + 1, (r + 1) * 4 + c) for r in range(2) for c in range(3)]
    n = vertex_normals(v, np.array(quads))
    assert np.allclose(n, [0, 0, 1])

    rng = np.random.default_rng(1)
    v = rng.normal(size=(200, 3)).astype(np.float32)
    faces = rng.integers(0, 190, size=(400, 3))  # vertices 190..199 are in no face
    ref = np.zeros((200, 3), np.float64)
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]]).astype(np.float64)
    for k in range(3):
        np.add.at(ref, faces[:, k], fn)
    length = np.linalg.norm(ref, axis=1, keepdims=True)
    ref = np.divide(ref, length, out=np.zeros_like(ref), where=length > 0)
    n = vertex_normals(v, faces)
    assert n.dtype == np.float32 and np.abs(n - ref).max() < 1e-4
    assert np.all(n[190:] == 0)


def test_box_taps_at_one_and_a_half_are_the_overlaps():
    t = box_taps(6, 4)  # output spans [0, 1.5), [1.5, 3), [3, 4.5), [4.5, 6)
    assert t.index.tolist() == [[0, 1], [1, 2], [3, 4], [4, 5]]
    assert np.allclose(t.weight, [[2 / 3, 1 / 3], [1 / 3, 2 / 3]] * 2)
    with pytest.raises(ValueError, match="reduces 4 samples"):
        box_taps(4, 5)


@pytest.mark.parametrize("up,down", [(3, 2), (2, 1), (5, 4), (1, 1)])
def test_box_filter_is_the_mean_of_the_area_each_output_pixel_covers(up, down):
    """A supersample factor of up/down: replicating every pixel down x down times and averaging
    blocks of up x up gives each output pixel's exact area mean."""
    rng = np.random.default_rng(up * 10 + down)
    h, w = 12 * up, 16 * up
    img = rng.integers(0, 256, size=(h, w, 4), dtype=np.uint8)
    out_h, out_w = h * down // up, w * down // up
    rep = np.repeat(np.repeat(img[:, :, :3].astype(np.float64), down, 0), down, 1)
    ref = rep.reshape(out_h, up, out_w, up, 3).mean(axis=(1, 3))
    f = BoxFilter((w, h), (out_w, out_h))
    out = f(img)
    assert out.shape == (out_h, out_w, 3) and out.dtype == np.uint8
    assert np.abs(out - np.floor(ref + 0.5)).max() <= 1 and np.mean(out != np.floor(ref + 0.5)) < 0.01
    assert np.array_equal(f(img[::-1].copy(), flip=True), out)  # OpenGL's bottom-up rows
    assert np.array_equal(f(np.ascontiguousarray(img[:, :, :3])), out)  # RGB in, the same out


def test_box_filter_weighs_an_impulse_as_its_area():
    img = np.zeros((3, 3, 3), np.uint8)
    img[1, 1] = 90  # the middle input pixel is shared by both output pixels, a third of each
    out = BoxFilter((3, 3), (2, 2))(img)
    assert out[..., 0].tolist() == [[10, 10], [10, 10]]  # 90 * (1/3 * 1/3)


def test_gather_vertices_writes_positions_and_normals_and_leaves_the_other_columns():
    rng = np.random.default_rng(2)
    v, n = rng.normal(size=(50, 3)).astype(np.float32), rng.normal(size=(50, 3)).astype(np.float32)
    ids = np.array([7, 0, 49, 7, 3], np.int32)
    data = rng.normal(size=(5, 14)).astype(np.float32)
    rest = data[:, 6:].copy()
    gather_vertices(data, v, n, ids)
    assert np.array_equal(data[:, 0:3], v[ids]) and np.array_equal(data[:, 3:6], n[ids])
    assert np.array_equal(data[:, 6:], rest)
    with pytest.raises(ValueError, match="index the 50 vertices"):
        gather_vertices(data, v, n, np.array([0, 1, 2, 3, 50]))
    with pytest.raises(ValueError, match="5 rows"):
        gather_vertices(data.astype(np.float64), v, n, ids)
