#!/usr/bin/env bash
# The synthetic benchmark behind the README's headline table (issue: thesis Tables 3.1, 3.2):
# renders the 300-W-sized set, trains SDM, GSDM-PCA and GSDM-SC with the same settings, and
# writes reports/synth-300w/ (tables by subset, CED, model sizes, training and detection times)
# and reports/synth-300w/partition.md (yaw-sign accuracy of the descent domains).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p facecap-cli
bin=target/release
[ -d data/synth-300w/testset ] || "$bin/facesynth" dataset --config configs/synth-300w.toml --out data/synth-300w
"$bin/facetrain" sdm --config configs/sdm-synth.toml
"$bin/facetrain" gsdm --config configs/gsdm-pca-synth.toml
"$bin/facetrain" gsdm --config configs/gsdm-sc-synth.toml
"$bin/faceeval" report --config configs/report-synth.toml
"$bin/faceeval" partition --model models/gsdm-pca-synth.bin --model models/gsdm-sc-synth.bin \
  --dataset data/synth-300w --split test --out reports/synth-300w/partition
# SCDM and the thesis Table 3.3 analogue (mesh error against GSDM-SC followed by the 3D fit).
"$bin/facetrain" scdm --config configs/scdm-synth.toml
"$bin/faceeval" mesh --scdm models/scdm-synth.bin --model models/gsdm-sc-synth.bin \
  --dataset data/synth-300w --split test --out reports/scdm-synth
