#!/usr/bin/env bash
# The main job on an embedded default: render a small synthetic 300-W-style set, train SDM,
# GSDM-SC and SCDM on its trainset, evaluate them on its testset (landmarks, and SCDM's mesh
# against GSDM-SC followed by the 3D fit), write reports and a contact sheet.
#   bash scripts/quickstart.sh [OUT_DIR]        (default out/quickstart)
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/quickstart}"
mkdir -p "$out"
cargo build --release -p facecap-cli
bin=target/release

echo "== 1/5 rendering a small synthetic dataset (configs/synth-small.toml) into $out/data"
"$bin/facesynth" dataset --config configs/synth-small.toml --out "$out/data"
"$bin/facesynth" sheet --dataset "$out/data" --out "$out/sheet.png"

echo "== 2/5 training SDM, GSDM-SC and SCDM (configs/{sdm,gsdm-sc,scdm}-synth.toml)"
for method in sdm gsdm-sc scdm; do
  # The shipped configs point at the 300-W-sized set; only the dataset path changes here.
  sed -e "s#^path = .*#path = \"$out/data\"#" "configs/$method-synth.toml" > "$out/$method.toml"
done
"$bin/facetrain" sdm --config "$out/sdm.toml" --out "$out/sdm.bin"
"$bin/facetrain" gsdm --config "$out/gsdm-sc.toml" --out "$out/gsdm-sc.bin"
"$bin/facetrain" scdm --config "$out/scdm.toml" --out "$out/scdm.bin"

echo "== 3/5 evaluating on the test split"
"$bin/faceeval" ced --dataset "$out/data" --split test \
  --model "SDM=$out/sdm.bin" --model "GSDM-SC=$out/gsdm-sc.bin" --out "$out/report"

echo "== 4/5 descent-domain partition of the GSDM-SC model (yaw sign, thesis Table 3.1)"
"$bin/faceeval" partition --model "$out/gsdm-sc.bin" --dataset "$out/data" --split test

echo "== 5/5 3D: landmark and mesh error of SCDM and of GSDM-SC + fit (thesis Table 3.3)"
"$bin/faceeval" mesh --scdm "$out/scdm.bin" --model "$out/gsdm-sc.bin" --dataset "$out/data" --split test --out "$out/mesh"

echo "Done: $out/report/summary.md, $out/report/ced.png, $out/mesh/mesh.md, $out/sheet.png"
