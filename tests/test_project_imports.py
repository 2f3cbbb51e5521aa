"""The lab machine runs only the app and the analyst only reports: those packages must import
without torch, pyrender or the rig code; and the model package must not pull torch in on import."""

import subprocess
import sys

import pytest

HEAVY = ["torch", "pyrender", "librosa", "OpenGL", "model.rig", "model.ict", "PyQt6"]


@pytest.mark.parametrize("package,allowed", [
    ("study_app", {"PyQt6"}), ("analysis", set()), ("model", {"model.rig", "model.ict"}), ("stimuli", set()),
    ("stimuli.bundle", set()),  # the manifest/key readers the app and the analysis use
    ("analysis.report", set()), ("analysis.observers", set()), ("analysis.power", set()),
    ("study_app.simulate", set()),  # the input-plan format, without Qt
])
def test_import_is_light(package, allowed):
    code = (f"import sys, {package}; assert 'numpy' not in sys.modules or {package!r} != 'stimuli.bundle'; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(filter(None, out.stdout.strip().split(",")))
    assert loaded <= allowed, f"importing {package} loaded {loaded - allowed}"
