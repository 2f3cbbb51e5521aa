"""CI check: the declared dependencies resolve, from wheels only, for the Python versions users'
fresh machines have (3.12: Ubuntu 24.04; 3.13: Debian 13), with a PyOpenGL that works there
(>= 3.1.9: pyrender 0.1.45's pin, 3.1.0, has no wheel and fails on them). Only Python 3.11 runs on
the development machine, so this uses pip's dry run with --python-version. torch is left out of
the dry run (setup.sh pins the build for the machine; its wheels are gigabytes).

    python .ci/resolve.py [3.12 3.13]
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def requirements() -> list[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        reqs += [r for r in extra if not r.startswith("facestudy")]
    return sorted({r for r in reqs if not r.startswith("torch")})


def version_tuple(v: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", v)[:3])


def main(versions: list[str]) -> int:
    failed = False
    for py in versions:
        with tempfile.TemporaryDirectory() as tmp:
            report = Path(tmp) / "report.json"
            cmd = [sys.executable, "-m", "pip", "install", "--dry-run", "--quiet", "--ignore-installed",
                   "--only-binary=:all:", "--python-version", py, "--target", str(Path(tmp) / "t"),
                   "--report", str(report), *requirements()]
            out = subprocess.run(cmd, capture_output=True, text=True)
            if out.returncode:
                print(f"Python {py}: the dependencies do not resolve from wheels:\n{out.stderr[-3000:]}")
                failed = True
                continue
            chosen = {i["metadata"]["name"].lower(): i["metadata"]["version"]
                      for i in json.loads(report.read_text())["install"]}
        gl = chosen.get("pyopengl")
        ok = gl is not None and version_tuple(gl) >= (3, 1, 9)
        print(f"Python {py}: {len(chosen)} packages resolve; PyOpenGL {gl}, pyrender2 {chosen.get('pyrender2')}, "
              f"numpy {chosen.get('numpy')}, PyQt6 {chosen.get('pyqt6')}{'' if ok else '  <- PyOpenGL too old'}")
        failed |= not ok
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] or ["3.12", "3.13"]))
