"""Capture import, missing vertices, alignment and the whole simulator chain on a FACEGOOD take."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from model.align import align_to_rig, kabsch, rigid_subset
from model.capture import CaptureError, HeadPose, VertexCapture, fill_missing, load_capture_vertices, read_index_map
from model.fit_capture import CaptureFitter, fit_npy_file, weight_errors
from model.shapes import SHAPE_SETS
from model.simulate import KinectNoise, observed_vertices, simulate_capture

PAPER22 = SHAPE_SETS["paper22"]


@pytest.fixture(scope="module")
def truth(take01):
    return take01.track.select(PAPER22).slice_frames(300, 900)  # 20 s of speech


@pytest.fixture(scope="module")
def simulated(ict_rig, truth):
    return simulate_capture(ict_rig, truth, noise=KinectNoise(seed=5))


def test_simulator_chain_recovers_the_facegood_weights(ict_rig, simulated):
    """Stated error: filter + align + fit within 0.02 mean absolute weight error (jitter 1 mm,
    spikes, 8 degree head motion, dropped frames); without alignment the fit is useless."""
    fit = CaptureFitter.for_capture(ict_rig, PAPER22, simulated.capture).fit(simulated.capture)
    err = weight_errors(fit.track, simulated.truth)
    assert err["mean_abs"] < 0.02
    assert err["per_shape"]["jawOpen"] < 0.06
    unaligned = CaptureFitter.for_capture(ict_rig, PAPER22, simulated.capture, align=False).fit(simulated.capture)
    assert weight_errors(unaligned.track, simulated.truth)["mean_abs"] > 5 * err["mean_abs"]
    # the removed head motion is the simulated one
    rel = np.einsum("fji,fjk->fik", fit.head_pose.rotation, simulated.head_pose.rotation)
    angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert np.median(angle) < 0.5 and angle.max() < 2.0
    assert np.median(np.abs(fit.head_pose.translation - simulated.head_pose.translation)) < 0.1
    # dropped frames were filled and flagged, never passed on as NaN
    assert set(simulated.dropped.tolist()) <= set(fit.flagged_frames.tolist())
    assert np.isfinite(fit.track.weights).all() and fit.settings["missing"] == "interpolate"


def test_noise_free_simulation_is_fitted_exactly(ict_rig, truth):
    sim = simulate_capture(ict_rig, truth.slice_frames(0, 60), noise=KinectNoise.none())
    fit = CaptureFitter.for_capture(ict_rig, PAPER22, sim.capture, filter=False, align=False).fit(sim.capture)
    assert np.abs(fit.track.weights - sim.truth.weights).max() < 1e-5  # float32 vertices


def test_stream_equals_whole(ict_rig, simulated, tmp_path):
    cap = simulated.capture
    fitter = CaptureFitter.for_capture(ict_rig, PAPER22, cap, chunk=128)
    whole = fitter.fit(cap, missing="hold")
    chunks = [cap.vertices[s:s + 77] for s in range(0, cap.frames, 77)]
    streamed = list(fitter.fit_chunks(chunks, cap.fps))
    weights = np.concatenate([w for w, _, _, _ in streamed])
    assert np.abs(weights - whole.track.weights).max() < 1e-6  # the track holds float32
    assert np.array_equal(np.concatenate([c for *_, c in streamed]), whole.filled_vertices)
    np.save(tmp_path / "cap.npy", cap.vertices)
    from_file = fit_npy_file(fitter, tmp_path / "cap.npy", cap.fps)
    assert np.array_equal(from_file.track.weights, whole.track.weights)
    assert np.allclose(from_file.objective, whole.objective)


def test_missing_vertex_policies():
    v = np.zeros((6, 2, 3), np.float32)
    v[:, 0, 0] = np.arange(6)
    v[2, 0] = np.nan
    v[4:, 1] = np.nan
    v[0, 1] = 7
    filled, counts = fill_missing(v, "interpolate")
    assert filled[2, 0, 0] == 2.0 and np.all(filled[4:, 1, 0] == 0.0) and counts.tolist() == [0, 0, 1, 0, 1, 1]
    held, _ = fill_missing(v, "hold")
    assert held[2, 0, 0] == 1.0
    v[:, 1] = np.nan
    with pytest.raises(CaptureError, match="vertex 1 is never tracked"):
        fill_missing(v)
    with pytest.raises(ValueError, match="'interpolate' or 'hold'"):
        fill_missing(np.where(np.isnan(v), 0, np.nan), "zero")


def test_capture_files(tmp_path, ict_rig):
    obs = observed_vertices(ict_rig, 10)
    frames = np.random.default_rng(0).normal(size=(4, 10, 3)).astype(np.float32)
    frames[1, 3] = np.nan
    np.save(tmp_path / "c.npy", frames)
    np.savetxt(tmp_path / "map.txt", obs, fmt="%d")
    cap = load_capture_vertices(tmp_path / "c.npy", 30, index_map=tmp_path / "map.txt")
    assert np.array_equal(cap.rig_vertices(ict_rig.n_vertices), obs)
    assert set(cap.fingerprint.files) == {"c.npy", "map.txt"}
    rows = ["x0,y0,z0," + ",".join(f"x{i},y{i},z{i}" for i in range(1, 10))]
    for f in frames:
        rows.append(",".join("" if np.isnan(x) else repr(float(x)) for x in f.ravel()))
    (tmp_path / "c.csv").write_text("\n".join(rows) + "\n")
    csv = load_capture_vertices(tmp_path / "c.csv", 30, index_map=obs)
    assert np.array_equal(np.isnan(csv.vertices), np.isnan(frames))
    assert np.allclose(np.nan_to_num(csv.vertices), np.nan_to_num(frames))
    (tmp_path / "bad.csv").write_text("1,2,3,4\n")
    with pytest.raises(CaptureError, match="a multiple of 3"):
        load_capture_vertices(tmp_path / "bad.csv", 30)
    with pytest.raises(CaptureError, match="expected .npy or .csv"):
        load_capture_vertices(tmp_path / "map.txt", 30)
    from model.capture import iter_npy_chunks

    big = np.random.default_rng(1).normal(size=(50, 4, 3)).astype(np.float32)
    np.save(tmp_path / "big.npy", big)
    assert np.array_equal(np.concatenate([c.copy() for c in iter_npy_chunks(tmp_path / "big.npy", 16)]), big)
    (tmp_path / "cut.npy").write_bytes((tmp_path / "big.npy").read_bytes()[:1500])
    with pytest.raises(CaptureError, match="truncated: frame"):
        list(iter_npy_chunks(tmp_path / "cut.npy", 16))


def test_capture_errors(ict_rig):
    v = np.zeros((3, 5, 3))
    with pytest.raises(CaptureError, match="needs an index map"):
        VertexCapture(v, 30).rig_vertices(ict_rig.n_vertices)
    with pytest.raises(CaptureError, match="lists 4 rig vertices but the capture has 5"):
        VertexCapture(v, 30, np.arange(4))
    with pytest.raises(CaptureError, match="names rig vertex 2 more than once"):
        VertexCapture(v, 30, np.array([0, 1, 2, 2, 3]))
    with pytest.raises(CaptureError, match="rig vertex 99999, outside"):
        VertexCapture(v, 30, np.array([0, 1, 2, 3, 99999])).rig_vertices(ict_rig.n_vertices)
    with pytest.raises(CaptureError, match=r"must be \(frames, n, 3\)"):
        VertexCapture(np.zeros((3, 5)), 30)
    fitter = CaptureFitter(ict_rig, PAPER22, observed_vertices(ict_rig), filter=False)
    with pytest.raises(CaptureError, match="5 vertices per frame, but the fitter was set up for 1346"):
        fitter.fit(VertexCapture(v, 30, np.arange(5)))


def test_index_map_files(tmp_path):
    (tmp_path / "m.json").write_text("[3, 1, 2]")
    assert read_index_map(tmp_path / "m.json").tolist() == [3, 1, 2]
    (tmp_path / "f.txt").write_text("1.5\n2\n")
    with pytest.raises(CaptureError, match="must hold integers"):
        read_index_map(tmp_path / "f.txt")


def test_kabsch_and_rigid_subset(ict_rig):
    rng = np.random.default_rng(9)
    ref = rng.normal(size=(40, 3))
    rot = Rotation.random(6, random_state=2).as_matrix()
    t = rng.normal(size=(6, 3))
    src = np.einsum("fij,nj->fni", rot, ref) + t[:, None]
    r, tt = kabsch(src, ref)
    assert np.abs(r - rot).max() < 1e-12 and np.abs(tt - t).max() < 1e-12
    far = t + [3.0, -20.0, 80.0]  # a head 80 cm from the sensor
    r, tt = kabsch(src - t[:, None] + far[:, None], ref + [0.0, 160.0, 10.0])
    assert np.abs(r - rot).max() < 1e-12
    aligned, pose = align_to_rig(src.astype(np.float32), ref, np.arange(40), 30.0)
    into = np.empty_like(aligned)
    again, _ = align_to_rig(src.astype(np.float32), ref, np.arange(40), 30.0, out=into)
    assert again is into and np.array_equal(into, aligned) and np.abs(aligned - ref).max() < 1e-5
    with pytest.raises(ValueError, match="float32 array"):
        align_to_rig(src, ref, np.arange(40), 30.0, out=np.empty(src.shape))
    obs = observed_vertices(ict_rig)
    rigid = rigid_subset(ict_rig, obs)
    motion = np.linalg.norm(ict_rig.deltas[:, obs], axis=2).max(axis=0)
    assert len(rigid) == 135 and motion[rigid].max() <= np.sort(motion)[134]


def test_head_pose_file(tmp_path):
    rot = Rotation.random(5, random_state=1).as_matrix()
    pose = HeadPose(rot, np.arange(15.0).reshape(5, 3), 30)
    back = HeadPose.load(pose.save(tmp_path / "p.npz"))
    assert np.allclose(back.rotation, rot) and np.array_equal(back.translation, pose.translation)
    assert pose.euler_degrees().shape == (5, 3)


def test_fit_cli(data_dir, tmp_path):
    sim = tmp_path / "sim"
    run = lambda *a: subprocess.run([sys.executable, "-m", "model", *a], capture_output=True, text=True, timeout=600)
    out = run("simulate-capture", "--take", "1114_2_02", "--start", "10", "--seconds", "8", "--seed", "3", "--out", str(sim))
    assert out.returncode == 0, out.stderr
    out = run("fit", str(sim / "capture.npy"), "--index-map", str(sim / "index_map.txt"), "--shapes", "paper22",
              "--out", str(tmp_path / "fit" / "track.csv"), "--truth", str(sim / "truth.csv"),
              "--figure", str(tmp_path / "fit" / "fig8.png"))
    assert out.returncode == 0, out.stderr
    report = json.loads((tmp_path / "fit" / "track.fit.json").read_text())
    assert report["error_vs_truth"]["mean_abs"] < 0.02 and report["frames"] == 240
    assert (tmp_path / "fit" / "track.headpose.npz").is_file()
    from PIL import Image

    img = np.asarray(Image.open(tmp_path / "fit" / "fig8.png").convert("L"), dtype=float)
    assert img.std() > 20
    header = (tmp_path / "fit" / "track.csv").read_text().splitlines()[0]
    assert header.startswith("Timecode,BlendShapeCount,JawOpen,MouthClose")
    bad = run("fit", str(sim / "capture.npy"), "--out", str(tmp_path / "x.csv"))
    assert bad.returncode == 1 and "needs an index map" in bad.stderr
