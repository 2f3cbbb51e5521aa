"""The field's objective metrics (analysis.metrics): LVE, MVE and FDD against values worked out by
hand from the definitions (CodeTalker's and FaceDiffuser's evaluation code), streamed in chunks
as loaded whole, the files other tools write (.npy of (frames, 3V), region lists "1, 2, 3") and
the command's output. numpy only, as the analysis' own environment has it (the metrics on real
captures, through the rig and on FaceFormer's template: tests/test_project_metrics.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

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
