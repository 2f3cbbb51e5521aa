#!/usr/bin/env bash
# The main job, headless, on the default data: each stage's output goes under OUT (default
# demo-output/). Stages: the rig and one recorded take, summarised and plotted; a simulated
# Kinect-like capture of 20 s of that take, fitted back to blendshapes (Fig. 8-style figure); the
# bundled audio-to-face model predicting face tracks for unseen speech (English and Mandarin); a small
# blinded study (3 clips x 2 versions, one a dialogue, + practice; two conditions: the model and a
# mismatched-speech control) rendered headless into a bundle and its key; 12 simulated observers
# with known parameters (a predicted interval noticed with probability 0.35, 0.45 when repeated;
# the control's with 0.9 and 0.95) run through the real participant app,
# offscreen, writing its logs; 2 more through the online server and page in headless Chromium; the
# analysis plan (before the sessions) and the report. A second run reuses the rendered clips and the
# completed sessions. DEMO_TESTS=1 adds the field's other tests (examples/ab-demo.toml: A/B, ratings,
# real-or-generated on the model and the control against captured motion): 8 simulated judges with
# known qualities through the app, 1 through the page, and their report.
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
stage "simulate a capture" "$PY" -m model simulate-capture --take 1114_2_01 --start 30 --seconds 20 \
    --shapes paper22 --seed 0 --out "$OUT/capture"
stage "fit the capture" "$PY" -m model fit "$OUT/capture/capture.npy" --index-map "$OUT/capture/index_map.txt" \
    --shapes paper22 --out "$OUT/fit/track.csv" --truth "$OUT/capture/truth.csv" --figure "$OUT/fit/fig8.png"
DATA=$("$PY" -m model data-dir | cut -f1)
stage "predict from unseen speech" "$PY" -m model predict "$DATA/librispeech/198-209-0000.ogg" \
    --out "$OUT/predict/198-209-0000.csv"
stage "predict from unseen speech (same speaker)" "$PY" -m model predict "$DATA/facegood/wav/1114_2_06.wav" \
    --out "$OUT/predict/1114_2_06.csv"
# the analysis plan, before any data (never overwritten: a second run keeps the first plan)
if [ ! -e "$OUT/plan.json" ]; then
    stage "the analysis plan, before any data" "$PY" -m analysis plan examples/demo-study.toml \
        --out "$OUT/plan.json" --participants 14 --include-silent \
        --rule "the demo: 12 app sessions and 2 browser sessions of simulated observers"
fi
stage "build the demo study (3 clips x 2 versions + practice; renders about 4,100 frames)" \
    "$PY" -m stimuli build examples/demo-study.toml --out "$OUT/study"
stage "input plans of 12 simulated observers with known parameters" "$PY" -m analysis simulate --plans \
    --key "$OUT/study/key" --bundle "$OUT/study/bundle" --participants 12 --prefix P --seed 1 \
    --hit-prob 0.35 --hit-prob-repeated 0.45 --condition-hit control=0.9,0.95 --out "$OUT/plans"
stage "12 simulated participants through the participant app (offscreen, clips at 8x speed)" \
    "$PY" -m study_app "$OUT/study/bundle" --logs "$OUT/sessions" --simulate P0{01..12} --plans "$OUT/plans" --rate 8
stage "input plans of 2 simulated browser participants" "$PY" -m analysis simulate --plans \
    --key "$OUT/study/key" --bundle "$OUT/study/bundle" --participants 2 --prefix B --seed 2 \
    --hit-prob 0.35 --hit-prob-repeated 0.45 --condition-hit control=0.9,0.95 --out "$OUT/browser-plans"
if [ -z "$(ls "$OUT/sessions"/W* 2>/dev/null)" ]; then
    stage "2 simulated participants online: the real server and page in headless Chromium (real time)" \
        "$PY" -m study_app simulate-online "$OUT/study/bundle" --logs "$OUT/sessions" --plans "$OUT/browser-plans" --n 2
fi
# --include-silent: the app's simulated sessions run without sound (a real study leaves such sessions out)
stage "analysis report" "$PY" -m analysis report --key "$OUT/study/key" --bundle "$OUT/study/bundle" \
    --logs "$OUT/sessions" --out "$OUT/report" --include-silent --plan "$OUT/plan.json"
if [ "${DEMO_TESTS:-0}" = 1 ]; then
    stage "build the judged tests' study (examples/ab-demo.toml: A/B, ratings, real-or-generated)" \
        "$PY" -m stimuli build examples/ab-demo.toml --out "$OUT/ab"
    stage "input plans of 9 simulated judges (qualities: captured 1.5, lstm 0.5, control -1)" \
        "$PY" -m analysis simulate --plans --key "$OUT/ab/key" --bundle "$OUT/ab/bundle" --participants 9 \
        --prefix J --seed 3 --quality captured=1.5,lstm=0.5,control=-1 --out "$OUT/ab-plans"
    stage "8 simulated judges through the participant app (offscreen, clips at 8x speed)" \
        "$PY" -m study_app "$OUT/ab/bundle" --logs "$OUT/ab-sessions" --simulate J00{1..8} --plans "$OUT/ab-plans" \
        --rate 8
    if [ -z "$(ls "$OUT/ab-sessions"/W* 2>/dev/null)" ]; then
        mkdir -p "$OUT/ab-browser-plans" && cp "$OUT/ab-plans/J009.json" "$OUT/ab-browser-plans/"
        stage "1 simulated judge online: the real server and page in headless Chromium (real time)" \
            "$PY" -m study_app simulate-online "$OUT/ab/bundle" --logs "$OUT/ab-sessions" \
            --plans "$OUT/ab-browser-plans" --n 1
    fi
    stage "report of the judged tests" "$PY" -m analysis report --key "$OUT/ab/key" --bundle "$OUT/ab/bundle" \
        --logs "$OUT/ab-sessions" --out "$OUT/ab-report" --include-silent
fi

echo
echo "Outputs:"
echo "  $OUT/take-summary/summary.json   what the rig and the take hold"
echo "  $OUT/take-summary/weights.png    the take's blendshape weights over time"
echo "  $OUT/capture/                    simulated capture (capture.npy, index_map.txt, truth.csv)"
echo "  $OUT/fit/track.csv               fitted weights (Live Link Face CSV); track.fit.json: report, error"
echo "  $OUT/fit/fig8.png                captured face, fitted face, per-vertex error"
echo "  $OUT/predict/*.csv               face tracks predicted from speech (Live Link Face CSV, 30 fps)"
echo "  $OUT/study/bundle/               blinded bundle for participant machines (manifest.json, clips/*.mp4)"
echo "  $OUT/study/key/                  the hidden key (key.json), schedules.csv, previews/*.png"
echo "  $OUT/plans/P0NN.json             what each simulated observer marks (model and seed inside)"
echo "  $OUT/sessions/P0NN/*.jsonl       the app's session logs (format: study_app/protocol/log.py)"
echo "  $OUT/sessions/W000N/*.jsonl      two browser sessions (python -m study_app serve, headless Chromium)"
echo "  $OUT/plan.json                    the analysis plan, written before the sessions"
echo "  $OUT/report/report.html          the analysis report; tables/*.csv and stats.json beside it"
if [ "${DEMO_TESTS:-0}" = 1 ]; then
    echo "  $OUT/ab-report/report.html       DEMO_TESTS=1: the A/B, rating and real-or-generated tests' report"
fi
