"""python -m model simulate-capture and fit: the files a fit writes."""

import json
import subprocess
import sys

import numpy as np


def test_fit_cli(data_dir, tmp_path):
    sim = tmp_path / "sim"
    run = lambda *a: subprocess.run([sys.executable, "-m", "model", *a], capture_output=True, text=True, timeout=600)
    out = run("simulate-capture", "--take", "1114_2_02", "--start", "10", "--seconds", "8", "--seed", "3",
              "--out", str(sim))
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
    assert report["format"] == "facestudy.fit-report" and report["schema_version"] == 1
    simulation = json.loads((sim / "simulation.json").read_text())
    assert simulation["format"] == "facestudy.simulated-capture" and simulation["noise"]["seed"] == 3
    bad = run("fit", str(sim / "capture.npy"), "--out", str(tmp_path / "x.csv"))
    assert bad.returncode == 1 and "needs an index map" in bad.stderr
