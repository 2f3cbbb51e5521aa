#!/usr/bin/env bash
# The main job, headless, on the default data: each stage's output goes under OUT (default
# demo-output/). Stages so far: the rig and one recorded take, summarised and plotted.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"
OUT=${1:-demo-output}
PY=${PYTHON:-.venv/bin/python}
export MPLBACKEND=Agg QT_QPA_PLATFORM=offscreen PYOPENGL_PLATFORM=egl

stage() {  # stage NAME COMMAND...: run one stage, report its wall time
    local name=$1; shift
    local start=$SECONDS
    echo "== $name"
    "$@"
    echo "== $name: done in $((SECONDS - start)) s"
}

stage "rig and take summary" "$PY" -m model summary --take 1114_2_01 --out "$OUT/take-summary"

echo
echo "Outputs:"
echo "  $OUT/take-summary/summary.json   what the rig and the take hold"
echo "  $OUT/take-summary/weights.png    the take's blendshape weights over time"
