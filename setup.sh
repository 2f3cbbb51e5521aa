#!/usr/bin/env bash
# Installs everything the project needs on a fresh Debian/Ubuntu machine: the system libraries
# (headless OpenGL for pyrender, Qt's runtime libraries, Xvfb for screenshots of real windows)
# and a virtual environment in .venv with the project, all its extras and the test tools.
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

if [ ! -x .venv/bin/python ]; then
    "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --upgrade pip
# The CPU build of torch (the machine's wheel when it has one); pinned here, not in pyproject,
# so that a GPU machine can install its own build of a compatible version.
.venv/bin/python -m pip install "torch==2.13.0"
# pyrender (0.1.45) and its fork pyrender2 install the same module: drop the old one if present
.venv/bin/python -m pip uninstall -y -q pyrender 2>/dev/null || true
.venv/bin/python -m pip install -e ".[all,test]"
echo "setup.sh: done; the environment is .venv (activate with: source .venv/bin/activate)"
