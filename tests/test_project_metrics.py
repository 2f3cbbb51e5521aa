"""The field's metrics on real data and other tools' files: a FACEGOOD capture through the ICT rig,
delayed by known frames, recovered exactly by the lip-sync offset; the rig's own tracks measured
by ``python -m analysis metrics --rig``; FaceFormer's BIWI.ply template (the model's and the
rendering's dependencies: the rig, soundfile, trimesh)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from analysis.metrics.lipsync import envelope, mouth_opening, offset
from analysis.metrics.sequences import read_sequence
from analysis.metrics.vertex import metrics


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
