"""Prints the versions of the numerical packages the results depend on, in one line (setup.sh and
CI print it, so that a run's log says which versions its tests ran with).

    python .ci/versions.py
"""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version

PACKAGES = ("numpy", "scipy", "pandas", "statsmodels", "torch")


def line() -> str:
    parts = [f"Python {platform.python_version()}"]
    for name in PACKAGES:
        try:
            parts.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            parts.append(f"{name} (not installed)")
    return ", ".join(parts)


if __name__ == "__main__":
    print(line())
