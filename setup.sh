#!/usr/bin/env bash
# Installs everything the project needs on a fresh Debian/Ubuntu machine: the system libraries
# (headless OpenGL for pyrender, Qt's runtime libraries, Xvfb for screenshots of real windows)
# and a virtual environment in .venv with the project, all its extras and the test tools, at the
# exact versions of the lock (FACESTUDY_LATEST=1: the newest ones; see below and README.md).
# Run as root or as a user with sudo. Re-running it is harmless.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

PYTHON=${PYTHON:-python3}
if ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
    echo "setup.sh: Python >= 3.11 is needed; $PYTHON is $("$PYTHON" --version 2>&1)" >&2
    exit 1
fi

APT_PACKAGES=(
    python3-venv
    # pyrender offscreen through EGL (Mesa renders on the CPU where there is no GPU)
    libegl1 libgl1 libgl1-mesa-dri libgles2
    # Qt 6 (PyQt6 wheels) and its FFmpeg multimedia backend
    libglib2.0-0 libfontconfig1 libfreetype6 libxkbcommon0 libxkbcommon-x11-0 libdbus-1-3
    libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1 libxcb-shape0 libxcb-xinerama0 libxcb-randr0
    libxcb-render-util0 libxcb-image0 libva2 libva-drm2 libva-x11-2 libvdpau1 libpulse0
    # a virtual screen for screenshots of real windows
    xvfb xauth xdotool
    # Node.js for the test tools in tests/tools (the Khronos glTF validator) and the page's JS tests
    nodejs
    # a real headless browser for the online sessions' tests (driven through chromedriver)
    chromium chromium-driver
)
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; fi
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${APT_PACKAGES[@]}"
# Debian's nodejs comes without npm; NodeSource's includes it (and conflicts with Debian's npm)
if ! command -v npm >/dev/null; then
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends npm
fi
(cd tests/tools && npm ci --no-audit --no-fund --loglevel=error)

# The Python environment: by default the lock's exact versions, checked against their hashes
# (requirements/py311-linux.txt, made by requirements/lock.sh); FACESTUDY_LATEST=1 instead takes
# the newest releases that pyproject.toml's ranges allow (what a new user's pip would choose),
# FACESTUDY_VENV another folder than .venv (CI keeps both side by side).
VENV=${FACESTUDY_VENV:-.venv}
LOCK=requirements/py311-linux.txt
LATEST=${FACESTUDY_LATEST:-0}
if [ "$LATEST" != 1 ] && ! "$PYTHON" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
    echo "setup.sh: the lock ($LOCK) is for Python 3.11; $PYTHON is $("$PYTHON" --version 2>&1):" \
         "installing the newest versions pyproject.toml allows instead (as FACESTUDY_LATEST=1 does)" >&2
    LATEST=1
fi
if [ ! -x "$VENV/bin/python" ]; then
    "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --upgrade pip
# pyrender (0.1.45) and its fork pyrender2 install the same module: drop the old one if present
"$VENV/bin/python" -m pip uninstall -y -q pyrender 2>/dev/null || true
if [ "$LATEST" = 1 ]; then
    # torch stays at the CPU build of requirements/torch.txt (an unpinned torch is a CUDA build of
    # several GB); everything else is upgraded to its newest release
    "$VENV/bin/python" -m pip install -c requirements/torch.txt torch
    "$VENV/bin/python" -m pip install --upgrade --upgrade-strategy eager -c requirements/torch.txt -e ".[all,test]"
else
    "$VENV/bin/python" -m pip install --require-hashes -r "$LOCK"
    "$VENV/bin/python" -m pip install --no-deps -e .
fi
"$VENV/bin/python" -m pip check
echo "setup.sh: done ($([ "$LATEST" = 1 ] && echo "newest versions" || echo "the lock, $LOCK")):" \
     "$("$VENV/bin/python" .ci/versions.py)"
echo "setup.sh: the environment is $VENV (activate with: source $VENV/bin/activate)"
