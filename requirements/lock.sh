#!/usr/bin/env bash
# Refreshes the locks of exact versions, with hashes, for Python 3.11 on x86-64 Linux
# (manylinux_2_36: glibc 2.36, Debian 12), made by uv (https://docs.astral.sh/uv/, `pip install uv`):
#   requirements/py311-linux.txt    the project with all its extras and the test tools: what
#                                   setup.sh installs by default;
#   requirements/py311-lowest.txt   the analysis at the lowest versions pyproject.toml allows
#                                   (uv's --resolution lowest-direct): CI runs the analysis on it.
#
#     bash requirements/lock.sh --upgrade   # every package to the newest version the ranges allow
#     bash requirements/lock.sh --upgrade-package pandas    # one package only
#     bash requirements/lock.sh             # keep the locked versions; lock only what pyproject.toml added
#
# (uv's options pass through; without --upgrade uv keeps what the lock already pins.)
#
# torch is held at the CPU build that setup.sh has always installed (requirements/torch.txt); uv
# finds it in $PIP_FIND_LINKS (a local wheel folder) when that is set, otherwise on PyTorch's CPU
# index. Then run the tests on the new lock (bash setup.sh && .venv/bin/python -m pytest) and
# update README.md's "last tested" line.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
UV=${UV:-uv}
if ! command -v "$UV" >/dev/null; then
    echo "requirements/lock.sh: uv is needed (pip install uv)" >&2
    exit 1
fi
if [ -n "${PIP_FIND_LINKS:-}" ]; then
    SOURCE=(--find-links "$PIP_FIND_LINKS")
else
    SOURCE=(--extra-index-url https://download.pytorch.org/whl/cpu --index-strategy unsafe-best-match)
fi
COMMON=(--python-version 3.11 --python-platform x86_64-manylinux_2_36 --generate-hashes
        --custom-compile-command "bash requirements/lock.sh")
"$UV" pip compile pyproject.toml --extra all --extra test --constraint requirements/torch.txt "${COMMON[@]}" \
    "${SOURCE[@]}" "$@" --output-file requirements/py311-linux.txt
# The analysis alone at the lowest versions pyproject.toml says it supports (CI runs the analysis'
# tests on it, so that a lower bound that no longer works fails there)
"$UV" pip compile pyproject.toml --extra analysis --extra test --resolution lowest-direct "${COMMON[@]}" "$@" \
    --output-file requirements/py311-lowest.txt
echo "requirements/lock.sh: wrote requirements/py311-linux.txt and requirements/py311-lowest.txt"
