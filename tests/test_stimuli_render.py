"""Offscreen rendering of the ICT rig and MP4 encoding (real rig, EGL/Mesa, PyAV)."""

from __future__ import annotations

import numpy as np
import pytest

from stimuli.rendering.encode import EncodeSettings, decode_frames, probe_mp4, write_mp4
from stimuli.rendering.render import FaceRenderer, RenderPool, RenderSettings

SMALL = RenderSettings(width=160, height=120, supersample=1.0, workers=1, frame_top=2.0, frame_bottom=-12.0)


@pytest.fixture(scope="module")
def renderer(ict_rig):
    r = FaceRenderer(ict_rig, SMALL)
    yield r
    r.close()


def assert_same_picture(a: np.ndarray, b: np.ndarray) -> None:
    """Equal up to llvmpipe's rare single-level pixel flips (it is not bit-reproducible across
    contexts and thread counts)."""
    d = np.abs(a.astype(int) - b)
    assert a.shape == b.shape and d.max() <= 2 and (d > 0).mean() < 1e-3


def _weights(rig, **named):
    w = np.zeros(rig.n_shapes, np.float32)
    for name, value in named.items():
        for j in rig.resolve(name):
            w[j] = value
    return w


def test_vertex_updates_reach_the_gpu(ict_rig, renderer):
    neutral = renderer.render(_weights(ict_rig))
    open_ = renderer.render(_weights(ict_rig, jawOpen=0.8))
    back = renderer.render(_weights(ict_rig))
    again = renderer.render(_weights(ict_rig, jawOpen=0.8))
    assert neutral.shape == (120, 160, 3) and neutral.dtype == np.uint8
    changed = np.abs(open_.astype(int) - neutral).max(axis=2) > 10
    assert changed.sum() > 200  # the open jaw shows
    # the mouth opens (the image's lower middle); the area between the eyes stays as it was
    assert changed[55:100, 55:105].sum() > 500
    assert changed[0:10, 65:95].sum() < 5
    np.testing.assert_array_equal(neutral, back)  # the buffer is overwritten, not accumulated
    np.testing.assert_array_equal(open_, again)


def test_frames_are_not_blank_and_show_the_face(ict_rig, renderer):
    img = renderer.render(_weights(ict_rig)).astype(int)
    bg = np.array(SMALL.background) ** (1 / 2.2) * 255  # pyrender's clear colour, shown as given
    corner = img[:5, :5].reshape(-1, 3).mean(axis=0)
    center = img[50:70, 70:90].reshape(-1, 3).mean(axis=0)
    assert np.abs(corner - img[0, 0]).max() < 2  # plain background
    assert np.abs(center - corner).max() > 20  # the face differs from it
    assert center[0] > center[2]  # skin is warmer than blue
    assert bg.shape == (3,)


def test_head_pose_moves_the_head(ict_rig, renderer):
    from scipy.spatial.transform import Rotation

    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("y", 8, degrees=True).as_matrix()
    a = renderer.render(_weights(ict_rig))
    b = renderer.render(_weights(ict_rig), pose)
    assert np.abs(a.astype(int) - b).max(axis=2).astype(bool).sum() > 300


def test_culling_the_icts_back_faces_changes_nothing_a_viewer_sees(ict_rig, monkeypatch):
    """ICT's opaque surfaces are drawn with their back faces culled (stimuli.rendering.looks): against the
    same frames with both sides drawn, open-mouthed and pursed, with the head turned and tilted
    (the inside of the mouth and the neck in view), at most a handful of edge pixels move by 1 level."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    import stimuli.rendering.looks as looks

    st = RenderSettings(width=320, height=240, workers=1)
    faces = [_weights(ict_rig, jawOpen=1.0), _weights(ict_rig, jawOpen=0.6, mouthFunnel=1.0),
             _weights(ict_rig, mouthStretchLeft=1.0, mouthRollLower=1.0)]
    poses = []
    for axis, deg in (("y", 35), ("y", -35), ("x", -25), ("x", 25)):
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_euler(axis, deg, degrees=True).as_matrix()
        poses.append(pose)

    groups = looks._ict_groups
    assert not looks.draw_groups(ict_rig)[0].double_sided  # the opaque group
    with FaceRenderer(ict_rig, st) as r:
        culled = np.stack([r.render(w, p) for w in faces for p in poses]).astype(int)
    monkeypatch.setattr(looks, "_ict_groups", lambda rig, eye: [replace(g, double_sided=True)
                                                                 for g in groups(rig, eye)])
    with FaceRenderer(ict_rig, st) as r:
        both = np.stack([r.render(w, p) for w in faces for p in poses]).astype(int)
    d = np.abs(culled - both).max(axis=3)
    assert d.max() <= 1 and (d > 0).sum(axis=(1, 2)).max() <= 10


def test_the_shaders_compiled_in_lights_are_the_scenes_lights(ict_rig, renderer):
    """The constants compiled into the shader (stimuli.rendering.render.lights_glsl) are pyrender's lights
    in the same scene: a unit vector toward each (a directional light shines along its node's -z,
    in pyrender's convention) and its intensity, the lights white."""
    import re

    import stimuli.rendering.render as render

    text = render.lights_glsl(render.LIGHTS)
    arrays = {name: [float(x) for x in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", body)]
              for name, body in re.findall(r"const \w+ (\w+)\[\d+\] = \w+\[\d+\]\((.*)\);", text)}
    toward = np.array(arrays["LIGHT_TOWARD"]).reshape(-1, 3)
    scene = sorted(((renderer.scene.get_pose(n)[:3, 2], n.light.color, n.light.intensity)
                    for n in renderer.scene.directional_light_nodes), key=lambda t: -t[2])
    ours = sorted(zip(toward, arrays["LIGHT_INTENSITY"], strict=True), key=lambda t: -t[1])
    assert f"N_LIGHTS = {len(scene)};" in text and len(ours) == len(scene) == 3
    for (z, rgb, i), (t, j) in zip(scene, ours, strict=True):
        assert np.allclose(t, z, atol=1e-6) and np.allclose(rgb, 1.0) and abs(i - j) < 1e-6


@pytest.mark.parametrize("yaw, lit", [(-70.0, "left"), (70.0, "right")])
def test_a_light_from_one_side_lights_that_side_of_the_face(ict_rig, monkeypatch, yaw, lit):
    """One light, from the viewer's left (yaw < 0) or right: that half of the face is the
    brighter, and the face is far darker lit from behind (a flipped direction would swap them)."""
    import stimuli.rendering.render as render

    st = RenderSettings(width=160, height=120, workers=1)

    def face_halves(lights):
        monkeypatch.setattr(render, "LIGHTS", lights)
        with FaceRenderer(ict_rig, st) as r:
            img = r.render(_weights(ict_rig)).astype(float).mean(axis=2)
        head = np.abs(img - img[0, 0]) > 4
        cols = np.indices(img.shape)[1]
        mid = cols[head].mean()
        return img[head & (cols < mid - 5)].mean(), img[head & (cols > mid + 5)].mean()

    left, right = face_halves(((2.5, yaw, 0.0),))
    assert (left > right + 15) if lit == "left" else (right > left + 15), (left, right)
    front = np.mean(face_halves(((2.5, 0.0, 0.0),)))
    behind = np.mean(face_halves(((2.5, 180.0, 0.0),)))
    assert front > behind + 40, (front, behind)


def test_supersampling_renders_at_the_configured_size(ict_rig):
    from dataclasses import replace

    with FaceRenderer(ict_rig, replace(SMALL, supersample=1.5)) as r:
        img = r.render(_weights(ict_rig))
    assert img.shape == (120, 160, 3)


def test_worker_pool_gives_the_same_frames_in_order(ict_rig, renderer):
    from dataclasses import replace

    rng = np.random.default_rng(0)
    w = np.zeros((20, ict_rig.n_shapes), np.float32)
    w[:, list(ict_rig.resolve("jawOpen"))] = rng.uniform(0, 1, (20, 1))
    poses = np.repeat(np.eye(4)[None], 20, axis=0)
    with RenderPool(ict_rig, replace(SMALL, workers=2)) as pool:
        frames = list(pool.frames(w, poses, chunk=3))
    local = [renderer.render(wi, p) for wi, p in zip(w, poses, strict=True)]
    assert len(frames) == 20
    for a, b in zip(frames, local, strict=True):
        assert_same_picture(a, b)


def test_vertices_do_not_depend_on_threads_or_alignment(ict_rig, renderer):
    """The same weights give bit-identical vertices with one BLAS thread or many and from a
    misaligned copy (a BLAS product did not: every one of 50 random frames differed in some ulp,
    which llvmpipe and then the codec turned into frames up to 38 levels apart across builds),
    and they agree with a float64 sum."""
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(3)
    deltas = ict_rig.deltas.reshape(ict_rig.n_shapes, -1).astype(np.float64)
    for _ in range(10):
        w = (rng.random(ict_rig.n_shapes) * (rng.random(ict_rig.n_shapes) < 0.4)).astype(np.float32)
        many = renderer.vertices(w)
        with threadpool_limits(1):
            one = renderer.vertices(w)
        shifted = np.empty(len(w) + 1, np.float32)[1:]
        shifted[:] = w
        assert np.array_equal(many, one) and np.array_equal(many, renderer.vertices(shifted))
        exact = ict_rig.neutral.reshape(-1) + w.astype(np.float64) @ deltas
        np.testing.assert_allclose(many.reshape(-1), exact, atol=1e-4)


def test_settings_are_validated():
    for bad in (dict(width=161), dict(height=0), dict(fps=0), dict(supersample=5), dict(msaa=3), dict(workers=0)):
        with pytest.raises(ValueError):
            RenderSettings(**bad).validate()


# --- encoding ---

def test_mp4_has_exact_frames_and_synchronised_streams(tmp_path):
    fps, n, sr = 30.0, 75, 22050
    frames = [np.full((64, 96, 3), 3 * i, np.uint8) for i in range(n)]
    audio = 0.2 * np.sin(2 * np.pi * 440 * np.arange(int(2.7 * sr)) / sr)  # longer than the video: cut
    path = tmp_path / "clip.mp4"
    write_mp4(path, iter(frames), n, fps, audio, sr, EncodeSettings(crf=10))
    info = probe_mp4(path)
    assert info.frames == n and info.fps == fps
    assert (info.video_codec, info.pix_fmt, info.audio_codec, info.audio_rate) == ("h264", "yuv420p", "aac", 48000)
    assert info.video_start == 0.0 and info.audio_start == 0.0
    assert abs(info.video_duration - n / fps) <= 1 / fps
    assert abs(info.audio_duration - n / fps) <= 1 / fps
    decoded = decode_frames(path, [0, 40, 74])
    for i, img in decoded.items():
        assert abs(float(img.mean()) - 3 * i) < 2.0  # the frame at index i is frame i
    assert set(info.tags) <= {"major_brand", "minor_version", "compatible_brands", "encoder",
                              "video:language", "video:handler_name", "audio:language", "audio:handler_name"}


def test_mp4_frame_count_mismatch_is_an_error(tmp_path):
    frames = [np.zeros((32, 32, 3), np.uint8)] * 5
    with pytest.raises(ValueError, match="5 frames were rendered but 6"):
        write_mp4(tmp_path / "x.mp4", iter(frames), 6, 30.0, np.zeros(8000), 16000)


def test_encoding_is_deterministic(tmp_path):
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(12)]
    audio = rng.uniform(-0.1, 0.1, 8000)
    for name in ("a.mp4", "b.mp4"):
        write_mp4(tmp_path / name, iter(frames), 12, 30.0, audio, 16000)
    assert (tmp_path / "a.mp4").read_bytes() == (tmp_path / "b.mp4").read_bytes()


def test_pool_survives_a_dying_worker(ict_rig, renderer, monkeypatch, caplog):
    """A worker that dies mid-clip is replaced and its frames are rendered again, in order."""
    from dataclasses import replace

    from crashing import die

    import stimuli.rendering.render as sr

    w = np.zeros((24, ict_rig.n_shapes), np.float32)
    w[:, list(ict_rig.resolve("jawOpen"))] = np.linspace(0, 1, 24)[:, None]
    poses = np.repeat(np.eye(4)[None], 24, axis=0)
    with RenderPool(ict_rig, replace(SMALL, workers=2)) as pool:
        real = sr._render_chunk
        calls = {"n": 0}

        def submit_killer(fn, *args):
            calls["n"] += 1
            return original_submit(die if calls["n"] == 3 else fn, *args)

        original_submit = pool._pool.submit
        monkeypatch.setattr(pool._pool, "submit", submit_killer)
        frames = list(pool.frames(w, poses, chunk=4))
        assert real is sr._render_chunk
    assert "a rendering worker died" in caplog.text  # the pool was restarted, the lost chunks redone
    local = [renderer.render(wi, p) for wi, p in zip(w, poses, strict=True)]
    assert len(frames) == 24
    for a, b in zip(frames, local, strict=True):
        assert_same_picture(a, b)
