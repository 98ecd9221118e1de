#!/usr/bin/env bash
# Benchmark only (never run by tests): dlib's ERT shape predictor against a facecap model on the
# same seeded LFPW split and the same face boxes.
#   scripts/bench-dlib.sh MODEL.bin [DATASET_DIR] [FRACTION] [SEED]
# 1. `facetrain predict` runs the facecap model on the held-out share and writes faces.csv (every
#    face, its part and its box) beside the predictions;
# 2. scripts/dlib_ert.py trains dlib on the other share with the same boxes, tests on the held-out
#    share, and prints dlib's and facecap's inter-pupil NME, training time, time per face and
#    model size side by side.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
model="${1:?usage: bench-dlib.sh MODEL.bin [DATASET] [FRACTION] [SEED]}"
# Default: lfpw/trainset under $FACECAP_DATA, else under ../shared/data beside the checkout.
dataset="${2:-${FACECAP_DATA:-$root/../shared/data}/lfpw/trainset}"
fraction="${3:-0.8}"
seed="${4:-7}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

venv="$here/.venv"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet dlib-bin numpy
fi

facetrain="${FACETRAIN:-$root/target/release/facetrain}"
[ -x "$facetrain" ] || (cd "$root" && cargo build --release -p facecap-cli --bin facetrain)
RAYON_NUM_THREADS=1 "$facetrain" --quiet predict --model "$model" --dataset "$dataset" \
  --holdout-fraction "$fraction" --seed "$seed" --out "$work/facecap" | tee "$work/facecap.log"

"$venv/bin/python" "$here/dlib_ert.py" --faces "$work/facecap/faces.csv" \
  --facecap-predictions "$work/facecap" --facecap-model "$model" \
  --facecap-log "$work/facecap.log" --work "$work"
