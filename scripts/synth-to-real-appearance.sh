#!/usr/bin/env bash
# Measurement only (never run by tests): what the training faces' appearance does to
# synthetic-to-real transfer (issue 15, reports/synth-to-real/appearance.md). GSDM-SC
# (configs/gsdm-sc-synth-to-real.toml, only the dataset path and lambda change) trained on
#   * procedural faces (configs/synth-to-real.toml: 3,000 faces about the 300-W mean face) with
#     the procedural background or the LFPW training photos behind them, hair on or off, the
#     ridge penalty chosen by the trainer ("auto") or fixed at 1.0, at generator seeds 1 and 2;
#   * real skin on varied heads (configs/profile-lfpw-varied.toml: the 644 training photos'
#     skin on heads with stepped identity and expression, the model's landmarks) at view seeds
#     1 and 2, and the decomposition towards plain profiling (fitted head, then annotated
#     landmarks);
#   * the union of procedural faces with photos and real skin on varied heads;
# all scored on the held-out 161 faces of the seed-7 80/20 split of LFPW with the landmark box
# x1.10 (faceeval ced). No test photo feeds any training face (backgrounds and skins come from
# the training share).
#
#   scripts/synth-to-real-appearance.sh [--dataset DIR] [--work DIR] [--out DIR]
#
# Report: OUT/appearance-test/ (faceeval's tables and CED plot), OUT/sheet-*.png.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
dataset="${FACECAP_DATA:-$root/../shared/data}/lfpw/trainset"
work="$root/runs/synth-to-real-appearance"
out="$root/reports/synth-to-real"
while [ $# -gt 0 ]; do
  case "$1" in
    --dataset) dataset="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "synth-to-real-appearance.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
. "$here/release-bins.sh"
release_bins "$root" facesynth facetrain faceeval
dataset="$(cd "$dataset" && pwd)"
mkdir -p "$work" "$out"
cd "$root"

# synth NAME SEED PHOTOS(yes|no) HAIR(yes|no): a procedural dataset from configs/synth-to-real.toml.
synth() {
  local name="$1" seed="$2" photos="$3" hair="$4" cfg="$work/$1.toml"
  sed -e "s/^seed = 1 /seed = $seed /" \
      -e "s#^photos = .*#photos = \"$dataset\"#" configs/synth-to-real.toml > "$cfg"
  if [ "$photos" = no ]; then sed -i '/^\[background\]/,$d' "$cfg"; fi
  if [ "$hair" = yes ]; then
    sed -i -e 's/^hair_probability = 0.0 /hair_probability = 0.8 /' \
           -e 's/^fringe_probability = 0.0/fringe_probability = 0.4/' "$cfg"
  fi
  [ -f "$work/$name/manifest.csv" ] || "$bin/facesynth" dataset --quiet --config "$cfg" --out "$work/$name" > "$work/$name.log" 2>&1
}
# skin NAME SEED IDENTITY EXPRESSION ANCHOR MEAN_FACE: real skin from the training photos.
skin() {
  local name="$1" seed="$2" cfg="$work/$1.toml"
  sed -e "/^\[views\]/,/^\[texture\]/s/^seed = 1$/seed = $seed/" \
      -e "s/^identity_jitter = .*/identity_jitter = $3/" \
      -e "s/^expression_jitter = .*/expression_jitter = $4/" \
      -e "s/^anchor_landmarks = .*/anchor_landmarks = $5/" \
      -e "s/^mean_face = .*/mean_face = \"$6\"/" configs/profile-lfpw-varied.toml > "$cfg"
  [ -f "$work/$name/manifest.csv" ] || "$bin/facesynth" profile --quiet --dataset "$dataset" --config "$cfg" --out "$work/$name" > "$work/$name.log" 2>&1
}
# train NAME DATA LAMBDA: GSDM-SC on DATA (a trainset folder or a manifest).
models=()
train() {
  local name="$1" data="$2" lambda="$3" cfg="$work/train-$1.toml"
  sed -e "s#^output = .*#output = \"$work/$name.bin\"#" -e "s#^path = .*#path = \"$data\"#" \
      -e "s/^lambda = .*/lambda = $lambda/" configs/gsdm-sc-synth-to-real.toml > "$cfg"
  [ -f "$work/$name.bin" ] || "$bin/facetrain" --quiet gsdm --config "$cfg" > "$work/train-$name.log" 2>&1
  models+=(--model "$name=$work/$name.bin")
}

# The reference: the same trainer on the real 80 % (the 300-W annotation offset for mirroring).
for lambda in '"auto"' 1.0; do
  name="real-$(echo "$lambda" | tr -d '"')"
  sed -e "s#^output = .*#output = \"$work/$name.bin\"#" -e "s#^path = .*#path = \"$dataset\"#" \
      -e 's/^split = "all"/split = { fraction = 0.8, seed = 7 }/' -e 's/^annotation_dx = 0.0/annotation_dx = 0.87/' \
      -e "s/^lambda = .*/lambda = $lambda/" configs/gsdm-sc-synth-to-real.toml > "$work/train-$name.toml"
  [ -f "$work/$name.bin" ] || "$bin/facetrain" --quiet gsdm --config "$work/train-$name.toml" > "$work/train-$name.log" 2>&1
  models+=(--model "$name=$work/$name.bin")
done
for seed in 1 2; do
  synth "procedural-s$seed" "$seed" no no
  synth "photos-s$seed" "$seed" yes no
  train "procedural-s$seed-auto" "$work/procedural-s$seed/trainset" '"auto"'
  train "procedural-s$seed-l1" "$work/procedural-s$seed/trainset" 1.0
  train "photos-s$seed-auto" "$work/photos-s$seed/trainset" '"auto"'
  train "photos-s$seed-l1" "$work/photos-s$seed/trainset" 1.0
done
synth photos-hair-s1 1 yes yes
train photos-hair-s1-l1 "$work/photos-hair-s1/trainset" 1.0
skin skin-varied-300w-s1 1 0.5 0.3 false 300w
skin skin-varied-300w-s2 2 0.5 0.3 false 300w
skin skin-varied-template-s1 1 0.5 0.3 false template
skin skin-varied-template-s2 2 0.5 0.3 false template
skin skin-varied-more-template-s1 1 1.0 0.6 false template
skin skin-fitted-head-300w-s1 1 0.0 0.0 false 300w
skin skin-fitted-head-template-s1 1 0.0 0.0 false template
skin skin-annotated-s1 1 0.0 0.0 true template
for s in skin-varied-300w-s1 skin-varied-300w-s2 skin-varied-template-s1 skin-varied-template-s2 \
         skin-varied-more-template-s1 skin-fitted-head-300w-s1 skin-fitted-head-template-s1 skin-annotated-s1; do
  train "$s-l1" "$work/$s/trainset" 1.0
done
# Joined training sets (manifests with absolute paths): procedural faces with photos plus real
# skin on varied heads; and the real training photos plus profiled faces (the issue's "real +
# profiled" question), the real rows boxed by the config's rule.
join="$here/join-manifests.py"
python3 "$join" "$work/union.csv" --rows "$work/photos-s1" --rows "$work/skin-varied-300w-s1"
python3 "$join" "$work/real+annotated.csv" --real-from "$work/skin-annotated-s1" --rows "$work/skin-annotated-s1"
python3 "$join" "$work/real+varied.csv" --real-from "$work/skin-varied-300w-s1" --rows "$work/skin-varied-300w-s1"
train union-photos-skin-l1 "$work/union.csv" 1.0
# The real rows need the 300-W annotation offset for mirroring, as the real reference.
for j in real+annotated real+varied; do
  sed -e "s#^output = .*#output = \"$work/$j-l1.bin\"#" -e "s#^path = .*#path = \"$work/$j.csv\"#" \
      -e "s/^lambda = .*/lambda = 1.0/" -e 's/^annotation_dx = .*/annotation_dx = 0.87/' \
      configs/gsdm-sc-synth-to-real.toml > "$work/train-$j-l1.toml"
  [ -f "$work/$j-l1.bin" ] || "$bin/facetrain" --quiet gsdm --config "$work/train-$j-l1.toml" > "$work/train-$j-l1.log" 2>&1
  models+=(--model "$j-l1=$work/$j-l1.bin")
done

"$bin/faceeval" ced --quiet --dataset "$dataset" --holdout-fraction 0.8 --seed 7 \
  --box-rule landmark-box-x1.10 "${models[@]}" --out "$out/appearance-test" \
  --title "GSDM-SC trained on synthetic faces only: appearance (real LFPW held-out 20 %, seed 7, landmark box x1.10)"
"$bin/facesynth" sheet --dataset "$work/photos-s1" --n 12 --cols 6 --out "$out/sheet-photo-backgrounds.png"
"$bin/facesynth" sheet --dataset "$work/skin-varied-300w-s1" --n 12 --cols 6 --out "$out/sheet-real-skin-varied.png"
"$bin/facesynth" sheet --dataset "$dataset" --n 12 --cols 6 --out "$out/sheet-real-lfpw.png"
echo "report: $out/appearance-test/summary.md"
