"""The locks setup.sh and CI install (requirements/, made by requirements/lock.sh with uv) agree
with pyproject.toml: every declared dependency is locked, inside its range, with a hash; torch is
the release requirements/torch.txt names; the lowest lock holds the analysis at the lower bounds."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def _locked(name: str) -> dict[str, tuple[Version, int]]:
    """package -> (its version, how many hashes) in requirements/NAME."""
    text = (ROOT / "requirements" / name).read_text()
    out = {}
    for block in re.split(r"\n(?=[A-Za-z0-9])", text):
        m = re.match(r"([A-Za-z0-9_.\-]+)==(\S+)", block)
        if m:
            out[canonicalize_name(m.group(1))] = (Version(m.group(2)), block.count("--hash=sha256:"))
    return out


def _project():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _declared(extras) -> list[Requirement]:
    project = _project()
    reqs = [Requirement(r) for r in project["dependencies"]]
    for extra in extras:
        reqs += [Requirement(r) for r in project["optional-dependencies"][extra]]
    return [r for r in reqs if canonicalize_name(r.name) != "facestudy"]


def test_the_lock_holds_every_dependency_in_range_with_hashes():
    locked = _locked("py311-linux.txt")
    extras = ["model", "stimuli", "app", "online", "analysis", "test"]
    for req in _declared(extras):
        name = canonicalize_name(req.name)
        assert name in locked, f"{req.name} is declared in pyproject.toml but not locked: bash requirements/lock.sh"
        version, hashes = locked[name]
        assert req.specifier.contains(version, prereleases=True), f"{req.name} {version} is outside {req.specifier}"
        assert hashes >= 1, f"{req.name} has no hash in the lock"
    assert all(h >= 1 for _, h in locked.values())


def test_torch_is_the_pinned_cpu_build():
    pin = next(Requirement(line) for line in (ROOT / "requirements" / "torch.txt").read_text().splitlines()
               if line.strip() and not line.startswith("#"))
    version, _ = _locked("py311-linux.txt")["torch"]
    assert pin.specifier.contains(version) and version.local == "cpu"
    assert "requirements/torch.txt" in (ROOT / "setup.sh").read_text()


@pytest.mark.parametrize("name", ["numpy", "scipy", "pandas", "matplotlib", "statsmodels", "threadpoolctl",
                                  "platformdirs", "tqdm", "lazy-loader", "nlopt"])
def test_the_lowest_lock_is_at_the_lower_bounds(name):
    """The analysis' CI run on the lowest versions tests what pyproject.toml claims: each direct
    dependency at its lower bound."""
    req = next(r for r in _declared(["analysis"]) if canonicalize_name(r.name) == name)
    lower = next(Version(s.version) for s in req.specifier if s.operator == ">=")
    version, hashes = _locked("py311-lowest.txt")[name]
    assert version.release[:len(lower.release)] == lower.release and hashes >= 1, (name, version, lower)
