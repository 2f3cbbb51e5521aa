"""The field's objective metrics (analysis.metrics): LVE, MVE and FDD against values worked out by
hand from the definitions (CodeTalker's and FaceDiffuser's evaluation code), streamed in chunks
as loaded whole, the files other tools write (.npy of (frames, 3V), region lists "1, 2, 3"), the
lip-sync offset recovering a known delay of a real capture exactly, and the command's output."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from analysis.metrics.lipsync import envelope, mouth_opening, offset
from analysis.metrics.sequences import SequenceError, read_regions, read_sequence
from analysis.metrics.vertex import metrics

TEMPLATE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
# frame 0 is the template; frame 1 moves v0 up by 1 and v2 up by 2
CAPTURED = np.array([TEMPLATE, [[0, 0, 1], [1, 0, 0], [0, 1, 2]]], float)
# frame 0 moves v1 by 1; frame 1 moves v0 up by 3 (2 above the capture) and leaves v2 at rest
PREDICTED = np.array([[[0, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 0, 3], [1, 0, 0], [0, 1, 0]]], float)
LIPS, UPPER = np.array([0, 1]), np.array([0, 2])


def test_metrics_by_hand():
    """Squared errors, frame 0: v0 0, v1 1, v2 0; frame 1: v0 (3-1)^2 = 4, v1 0, v2 (0-2)^2 = 4.
    LVE: max over the lips (v0, v1): frame 0 -> 1, frame 1 -> 4; mean 2.5.
    MVE: L2 errors, frame 0: 0, 1, 0 (mean 1/3); frame 1: 2, 0, 2 (mean 4/3); mean 5/6.
    FDD over the upper face (v0, v2): squared displacement from the template over time, captured
    v0: 0, 1 (std 0.5), v2: 0, 4 (std 2) -> mean 1.25; predicted v0: 0, 9 (std 4.5), v2: 0, 0 (0)
    -> 2.25; FDD = 1.25 - 2.25 = -1."""
    m = metrics(CAPTURED, PREDICTED, TEMPLATE, LIPS, UPPER)
    assert (m.frames, m.cut) == (2, 0)
    assert m.lve == pytest.approx(2.5) and m.lve_root == pytest.approx(math.sqrt(2.5))
    assert m.mve == pytest.approx(5 / 6)
    assert m.fdd == pytest.approx(-1.0) and m.fdd_abs == pytest.approx(1.0)


def test_chunks_give_the_whole_arrays_figures_and_longer_sequences_are_cut():
    rng = np.random.default_rng(3)
    tpl = rng.normal(size=(50, 3))
    gt = tpl + rng.normal(scale=0.1, size=(301, 50, 3))
    pred = tpl + rng.normal(scale=0.1, size=(300, 50, 3))
    lips, upper = np.arange(10), np.arange(20, 50)
    whole = metrics(gt, pred, tpl, lips, upper, chunk_frames=10_000)
    for chunk in (1, 7, 128):
        m = metrics(gt, pred, tpl, lips, upper, chunk_frames=chunk)
        for k in ("lve", "mve", "fdd"):
            assert getattr(m, k) == pytest.approx(getattr(whole, k), rel=1e-12)
    assert (whole.frames, whole.cut) == (300, 1)
    # against the definitions written out on the whole arrays (numpy's own std)
    err = ((gt[:300] - pred) ** 2).sum(axis=2)
    assert whole.lve == pytest.approx(err[:, lips].max(axis=1).mean())
    assert whole.mve == pytest.approx(np.sqrt(err).mean())
    std = lambda s: (((s[:, upper] - tpl[upper]) ** 2).sum(axis=2)).std(axis=0).mean()  # noqa: E731
    assert whole.fdd == pytest.approx(std(gt[:300]) - std(pred))


def test_files_as_other_tools_write_them(tmp_path):
    """A FaceFormer-style .npy of (frames, 3V) (reshaped as their evaluation code does), an .npz
    with its fps, and region files as CodeTalker's regions/lve.txt ("i, j, k")."""
    flat = tmp_path / "pred.npy"
    np.save(flat, PREDICTED.reshape(2, -1).astype(np.float32))
    seq = read_sequence(flat, fps=25, n_vertices=3)
    assert seq.vertices.shape == (2, 3, 3) and np.array_equal(seq.vertices, PREDICTED)
    with pytest.raises(SequenceError, match="holds no frame rate"):
        read_sequence(flat)
    with pytest.raises(SequenceError, match="3 vertices per frame, but the template has 5023"):
        read_sequence(flat, fps=30, n_vertices=5023)
    np.savez(tmp_path / "gt.npz", vertices=CAPTURED, fps=30.0)
    assert read_sequence(tmp_path / "gt.npz").fps == 30.0
    with pytest.raises(SequenceError, match="says 30 frames/s, not the 25 given"):
        read_sequence(tmp_path / "gt.npz", fps=25)
    (tmp_path / "lve.txt").write_text("2, 0, 1")
    assert read_regions(tmp_path / "lve.txt", 3).tolist() == [0, 1, 2]
    with pytest.raises(SequenceError, match="index 7 is beyond the template's 3 vertices"):
        (tmp_path / "bad.txt").write_text("1, 7")
        read_regions(tmp_path / "bad.txt", 3)


def _take_mouth(frames: slice):
    """A real capture's lip vertices through the ICT rig (FACEGOOD take 1114_2_01), and its audio."""
    from model import load_rig
    from model.data.corpus import FacegoodCorpus

    take = FacegoodCorpus().load("1114_2_01")
    rig = load_rig()
    names = [n for n in take.track.names if rig.supports(n)]
    jaw = np.linalg.norm(rig.deltas[rig.shape_names.index("jawOpen")], axis=1)
    lips = np.argsort(jaw)[-80:]  # the vertices jawOpen moves most
    w = take.track.weights[:, [take.track.names.index(n) for n in names]]
    verts = rig.evaluate(np.clip(w[frames], 0, 1), names, vertices=lips)
    return verts, take


@pytest.mark.parametrize("delay", [-6, 4, 9])
def test_the_lipsync_offset_recovers_a_known_delay_of_a_real_capture_exactly(delay):
    start, n = 300, 600  # 20 s of the take from 10 s
    verts, take = _take_mouth(slice(start - 20, start + n + 20))
    fps = take.track.fps
    audio = np.asarray(take.audio.samples, float)
    rate = take.audio.sr
    seg = audio[int(round(start / fps * rate)):int(round((start + n) / fps * rate))]
    env = envelope(seg, rate, fps, n)
    lips = np.arange(verts.shape[1])
    as_captured = offset(env, mouth_opening(verts[20:20 + n], lips), fps)
    delayed = offset(env, mouth_opening(verts[20 - delay:20 - delay + n], lips), fps)  # the mouth later by delay
    assert delayed.offset_frames - as_captured.offset_frames == delay
    assert abs(as_captured.offset_frames) <= 3 and as_captured.peak_correlation > 0.2


def test_the_command_writes_metrics_json_and_its_table(tmp_path):
    np.save(tmp_path / "template.npy", TEMPLATE)
    np.save(tmp_path / "gt.npy", CAPTURED.reshape(2, -1))
    np.save(tmp_path / "pred.npy", np.concatenate([PREDICTED, PREDICTED[:1]]).reshape(3, -1))  # one frame more
    (tmp_path / "lve.txt").write_text("0, 1")
    (tmp_path / "fdd.txt").write_text("0 2")
    r = subprocess.run([sys.executable, "-m", "analysis", "metrics", "--template", tmp_path / "template.npy",
                        "--captured", tmp_path / "gt.npy", "--predicted", f"faceformer={tmp_path / 'pred.npy'}",
                        "--fps", "25", "--lip-vertices", tmp_path / "lve.txt", "--upper-vertices",
                        tmp_path / "fdd.txt", "--out", tmp_path / "out"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "both cut to 2" in r.stderr
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    [s] = doc["systems"]
    assert (s["name"], s["frames"], s["cut"]) == ("faceformer", 2, 1)
    assert (s["lve"], s["mve"], s["fdd"]) == (pytest.approx(2.5), pytest.approx(5 / 6), pytest.approx(-1.0))
    rows = (tmp_path / "out" / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("name,frames,cut,lve") and rows[1].startswith("faceformer,2,1,2.5,")
    bad = subprocess.run([sys.executable, "-m", "analysis", "metrics", "--template", tmp_path / "template.npy",
                          "--captured", tmp_path / "gt.npy", "--predicted", "x", "--fps", "25", "--lip-vertices",
                          tmp_path / "lve.txt", "--upper-vertices", tmp_path / "fdd.txt", "--out", tmp_path / "o2"],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and "--predicted 'x': NAME=FILE" in bad.stderr and "Traceback" not in bad.stderr


def test_the_ict_rigs_own_tracks_give_metrics_through_the_rig(tmp_path):
    """A FACEGOOD capture (Live Link Face CSV) against itself and against itself delayed by 5
    frames, through the ICT rig: zero error for itself, an error for the delay, and the lip-sync
    offset of the delayed track 5 frames after the capture's. The rig's regions come from its lip
    and brow shapes."""
    from dataclasses import replace

    from analysis.metrics.rig import load, regions
    from model.data.corpus import FacegoodCorpus
    from model.tracks.livelink import write_livelink_csv

    take = FacegoodCorpus().load("1114_2_01")
    t = take.track
    part = replace(t, weights=t.weights[300:900])
    delayed = replace(t, weights=t.weights[295:895])  # the same motion 5 frames later
    write_livelink_csv(part, tmp_path / "gt.csv")
    write_livelink_csv(delayed, tmp_path / "late.csv")
    import soundfile

    rate = take.audio.sr
    soundfile.write(tmp_path / "speech.wav", np.asarray(take.audio.samples)[int(10 * rate):int(30 * rate)], rate)
    rig = load("ict")
    lips, upper = regions(rig)
    face = set(rig.parts["face"].tolist())
    assert 50 < len(lips) < 3000 and 50 < len(upper) < 5000 and set(lips) <= face and not set(lips) & set(upper)
    r = subprocess.run([sys.executable, "-m", "analysis", "metrics", "--rig", "ict", "--captured", tmp_path / "gt.csv",
                        "--predicted", f"itself={tmp_path / 'gt.csv'}", f"late={tmp_path / 'late.csv'}",
                        "--audio", tmp_path / "speech.wav", "--out", tmp_path / "out"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    itself, late = doc["systems"]
    assert itself["lve"] == 0 and itself["mve"] == 0 and itself["fdd"] == 0
    assert late["lve"] > 0.01 and late["mve"] > 0  # cm^2 and cm: the lips move between frames
    assert late["lipsync"]["offset_frames"] - doc["captured_lipsync"]["offset_frames"] == 5
    assert doc["lips"]["vertices"] == len(lips) and doc["template"]["vertices"] == rig.n_vertices


def test_faceformers_biwi_template_and_a_sequence_in_its_shape(tmp_path):
    """FaceFormer's BIWI.ply (binary PLY by VCGLIB, MIT; tests/assets/faceformer) read as the
    template: its header's 23,370 vertices. A sequence saved as FaceFormer's demo.py saves one,
    (frames, 70110) float32, with the jaw region moving, against the same motion 3 frames later:
    the lip-sync offset (against an envelope that is the motion itself) moves by exactly 3."""
    from pathlib import Path

    from analysis.metrics.sequences import read_template

    tpl = read_template(Path(__file__).parent / "assets" / "faceformer" / "BIWI.ply")
    assert tpl.shape == (23370, 3)
    jaw = np.flatnonzero(tpl[:, 1] < np.quantile(tpl[:, 1], 0.15))  # the lowest 15% of the face
    rng = np.random.default_rng(1)
    opening = np.convolve(rng.random(260), np.ones(5) / 5, mode="same")  # a smooth opening, 0..1
    frames = np.repeat(tpl[None], 260, axis=0).astype(np.float32)
    depth = (tpl[jaw, 1].max() - tpl[jaw, 1]) / np.ptp(tpl[jaw, 1])  # the chin moves most: the mouth opens
    frames[:, jaw, 1] -= (0.02 * opening[:, None] * depth[None]).astype(np.float32)
    np.save(tmp_path / "gt.npy", frames[3:].reshape(257, -1))
    np.save(tmp_path / "late.npy", frames[:-3].reshape(257, -1))  # the same motion 3 frames later
    gt = read_sequence(tmp_path / "gt.npy", fps=25, n_vertices=len(tpl))
    late = read_sequence(tmp_path / "late.npy", fps=25, n_vertices=len(tpl))
    env = np.abs(np.diff(opening[3:], prepend=opening[3]))  # the sound, as the mouth's own speed
    base = offset(env, mouth_opening(gt.vertices, jaw), 25)
    shifted = offset(env, mouth_opening(late.vertices, jaw), 25)
    assert base.offset_frames == 0 and shifted.offset_frames == 3
    m = metrics(gt.vertices, late.vertices, tpl, jaw, np.flatnonzero(tpl[:, 1] > np.quantile(tpl[:, 1], 0.8)))
    assert m.mve > 0 and m.lve > 0 and m.fdd == pytest.approx(0, abs=1e-12)  # the upper face is still
