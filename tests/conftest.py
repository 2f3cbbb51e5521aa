"""Shared fixtures. Tests read the real data in place (../shared/data beside the checkout, or
$FACESTUDY_DATA_DIR). Without it a test that needs data is skipped, except under CI (CI=true),
where it fails."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


#: The modules whose tests check numbers that numpy, scipy, pandas, statsmodels, librosa or torch
#: compute (marked ``numerical``): CI runs them again on the newest releases, and the analysis'
#: ones on the lowest versions pyproject.toml allows (.ci/run).
NUMERICAL = ("test_analysis_", "test_model_fitting_", "test_model_tracks_", "test_model_speech_")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name.startswith(NUMERICAL):
            item.add_marker(pytest.mark.numerical)


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory):
    """Rig caches and hash memos go to a per-run folder, never the user's cache."""
    if "FACESTUDY_CACHE_DIR" not in os.environ:
        os.environ["FACESTUDY_CACHE_DIR"] = str(tmp_path_factory.mktemp("cache"))
    yield


def unavailable(msg: str) -> None:
    """A test's input or tool is missing: skip, except under CI (CI=true), where it fails."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(msg)
    pytest.skip(msg)


def need_data(path: Path, what: str) -> Path:
    if not path.exists():
        unavailable(f"{what} not found at {path} (set FACESTUDY_DATA_DIR, or place ../shared/data beside the "
                    "checkout)")
    return path


def write_links(logs: Path, n: int, out: Path) -> dict[str, str]:
    """``python -m study_app links`` for ``n`` participants (base URL http://127.0.0.1:0, to be
    replaced by the test server's): {participant code: link}; the file must be private (0600)."""
    import csv
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "study_app", "links", "--logs", str(logs), "--n", str(n), "--out",
                        str(out), "--base-url", "http://127.0.0.1:0"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert oct(os.stat(out).st_mode & 0o777) == "0o600"
    with open(out) as f:
        return {row["participant"]: row["link"] for row in csv.DictReader(f)}


def rewrite(path, edit, *, name=None, folder=None):
    """The log's records edited by ``edit(records)`` and written, re-chained (as a forger who
    knows the format would), under ``name`` in ``folder`` (default: in place)."""
    import json

    from study_app.protocol.log import line_sha256

    recs = [json.loads(line) for line in path.read_text().splitlines()]
    recs = edit(recs) or recs
    target = (folder or path.parent) / (name or path.name)
    target.parent.mkdir(parents=True, exist_ok=True)
    prev, lines = line_sha256(target.name), []
    for k, r in enumerate(recs):
        r["seq"], r["prev_sha256"] = k, prev
        lines.append(json.dumps(r, separators=(",", ":")))
        prev = line_sha256(lines[-1])
    if target != path and path.parent == target.parent:
        path.unlink()
    target.write_text("\n".join(lines) + "\n")
    return target


def log_of(logs, code):
    return next((logs / code).glob("*.jsonl"))


def need_module(name: str):
    """``pytest.importorskip``, except under CI (CI=true), where a missing module fails the test
    module (setup.sh installs every extra the tests use)."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as exc:
        unavailable(f"the module {name} cannot be imported ({exc}); setup.sh installs it")


def need_tool(*names: str) -> None:
    """Skip (fail under CI) unless every program in ``names`` is installed (setup.sh installs them)."""
    import shutil

    missing = [n for n in names if shutil.which(n) is None]
    if missing:
        unavailable(f"{', '.join(missing)} not installed (Debian packages; setup.sh installs them)")


@pytest.fixture
def xscreen():
    """A virtual X screen (Xvfb) with xdotool to type on it (tests/xwindow.py)."""
    import shutil

    from xwindow import XScreen

    if shutil.which("Xvfb") is None or shutil.which("xdotool") is None:
        unavailable("Xvfb and xdotool are needed (Debian packages xvfb, xdotool; setup.sh installs them)")
    screen = XScreen()
    yield screen
    screen.close()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    from model.datadir import data_dir as resolve

    root = resolve()
    need_data(root / "ict-facekit" / "FaceXModel" / "generic_neutral_mesh.obj", "the ICT-FaceKit rig")
    need_data(root / "facegood" / "bs_value" / "bs_value_1114_2_01.npy", "the FACEGOOD corpus")
    return root


@pytest.fixture(scope="session")
def ict_folder(data_dir) -> Path:
    return data_dir / "ict-facekit" / "FaceXModel"


@pytest.fixture(scope="session")
def ict_rig(ict_folder):
    from model.rigs.ict import load_ict_facekit

    return load_ict_facekit(ict_folder)


@pytest.fixture(scope="session")
def corpus(data_dir):
    from model import FacegoodCorpus

    return FacegoodCorpus(data_dir)


@pytest.fixture(scope="session")
def take01(corpus):
    return corpus.load("1114_2_01")


@pytest.fixture(scope="session")
def tiny_build(tmp_path_factory, data_dir) -> Path:
    """The tiny real study (tests/tiny_study.py) built once for the end-to-end tests: OUT with
    bundle/ and key/."""
    from tiny_study import write_study

    from stimuli.build import build

    root = tmp_path_factory.mktemp("tiny-build")
    build(write_study(root), root / "out", progress=False, previews=False)
    return root / "out"


@pytest.fixture(scope="session")
def judged_build(tmp_path_factory, data_dir) -> Path:
    """The tiny real study with the judged tests alone (tests/tiny_study.py: A/B side by side,
    slider ratings, real-or-generated with a confidence), built once: OUT with bundle/ and key/."""
    from tiny_study import judged_study_text, write_study

    from stimuli.build import build

    root = tmp_path_factory.mktemp("judged-build")
    build(write_study(root, judged_study_text()), root / "out", progress=False, previews=False)
    return root / "out"


@pytest.fixture(scope="session")
def three_path(tmp_path_factory):
    """A synthetic key of 6 clips x 3 versions (40 s) with three conditions (lstm, ridge, control),
    one interval of each per version and a catch interval."""
    from stimuli.design.schedule import ScheduleParams
    from stimuli.synthetic import write_key

    path = tmp_path_factory.mktemp("key3") / "key.json"
    write_key(path, n_items=6, versions=3, duration_s=40.0,
              params=ScheduleParams(count=3, catch=1, min_duration=1.5, max_duration=3.0, min_gap=1.5),
              conditions=("lstm", "ridge", "control"))
    return path


@pytest.fixture(scope="session")
def three(three_path):
    from stimuli.bundle.key import read_key

    return read_key(three_path)
