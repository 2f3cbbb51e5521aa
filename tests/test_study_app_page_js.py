"""The participant page's own JavaScript tests (tests/js, Node's built-in test runner)."""

from __future__ import annotations

import subprocess
from pathlib import Path

from conftest import need_tool

ROOT = Path(__file__).resolve().parents[1]


def test_page_logic_passes_its_node_tests():
    need_tool("node")  # skipped without Node.js, and a failure under CI
    r = subprocess.run(["node", "--test", "tests/js/"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "# fail 0" in r.stdout and "# pass 7" in r.stdout
