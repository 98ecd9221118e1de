#!/usr/bin/env bash
# Measurement only (never run by tests): does GSDM-SC trained on real LFPW faces plus faces
# profiled from them (facesynth profile) beat the same method trained on the real faces alone?
#
#   scripts/synth-to-real.sh [--dataset DIR] [--work DIR] [--out DIR] [--threads N]
#                            [--profile-config FILE] [--train-config FILE]
#
# One seeded 80/20 split of the LFPW folder (fraction 0.8, seed 7) and the landmark box x1.10
# for every training and test face:
#   1. profile the training share (--profile-config, default configs/profile-lfpw.toml: 3 views
#      per photo, yaw -75..75);
#   2. a manifest joining the real training share (the sources listed in quality.csv) and the
#      profiled faces;
#   3. train --train-config (default configs/gsdm-sc-lfpw.toml) on the real share only, and on the joined manifest
#      (same keys; only the dataset, split and box rule differ), timed with /usr/bin/time;
#   4. score both on the real held-out 20 % (faceeval ced), and on large-pose faces profiled
#      from that held-out share at yaw 45-75 degrees (configs/profile-lfpw-test-45-75.toml).
# Report: OUT/{real-test,large-pose-test}/ (faceeval's tables and CED plots), OUT/facts.csv.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
dataset="${FACECAP_DATA:-$root/../shared/data}/lfpw/trainset"
work="$root/runs/synth-to-real"
out="$root/reports/synth-to-real"
threads=2
profile_config="$root/configs/profile-lfpw.toml"
train_config="$root/configs/gsdm-sc-lfpw.toml"
while [ $# -gt 0 ]; do
  case "$1" in
    --dataset) dataset="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --profile-config) profile_config="$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"; shift 2 ;;
    --train-config) train_config="$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"; shift 2 ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "synth-to-real.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
. "$here/release-bins.sh"
release_bins "$root" facesynth facetrain faceeval
dataset="$(cd "$dataset" && pwd)"
mkdir -p "$work" "$out"
rule="landmark-box-x1.10"
facts="$out/facts.csv"
[ -f "$facts" ] || echo "step,seconds,peak_mb,items" > "$facts"
timed() { # timed NAME ITEMS CMD... : runs CMD under /usr/bin/time, appends a facts row
  local name="$1" items="$2"; shift 2
  /usr/bin/time -f "%e %M" -o "$work/$name.time" "$@"
  read -r s kb < "$work/$name.time"
  echo "$name,$s,$((kb / 1024)),$items" >> "$facts"
}

# 1. Profiled faces from the training share only.
if [ ! -f "$work/profiled-train/manifest.csv" ]; then
  timed profile-train 644 "$bin/facesynth" profile --quiet --dataset "$dataset" \
    --config "$profile_config" --out "$work/profiled-train" 2> "$work/profile-train.log"
fi
# 2. The joined training manifest: every real training photo (the sources quality.csv lists,
#    dropped or not; boxes by the rule) and every profiled image (its manifest row and box).
mkdir -p "$work/joined"
python3 "$here/join-manifests.py" "$work/joined/manifest.csv" \
  --real-from "$work/profiled-train" --rows "$work/profiled-train"
real_n=$(awk -F, 'NR > 1 && $4 == "real"' "$work/joined/manifest.csv" | wc -l)
joined_n=$(($(wc -l < "$work/joined/manifest.csv") - 1))

# 3. The two models: the shipped GSDM-SC config with this run's dataset, split and box rule.
cfg() { # cfg SPLIT PATH > file
  awk -v rule="$rule" -v sp="$1" -v path="$2" '
    /^[[:space:]]*(box_rule|split|path)[[:space:]]*=/ { next }
    { print }
    /^\[dataset\]/ { printf "box_rule = \"%s\"\nsplit = %s\npath = \"%s\"\n", rule, sp, path }
  ' "$train_config"
}
cfg '{ fraction = 0.8, seed = 7 }' "$dataset" > "$work/real.toml"
cfg '"train"' "$work/joined/manifest.csv" > "$work/joined.toml"
if [ ! -f "$work/real.bin" ]; then
  RAYON_NUM_THREADS="$threads" timed train-real "$real_n" "$bin/facetrain" --quiet gsdm \
    --config "$work/real.toml" --dataset "$dataset" --out "$work/real.bin" 2> "$work/train-real.log"
fi
if [ ! -f "$work/joined.bin" ]; then
  RAYON_NUM_THREADS="$threads" timed train-joined "$joined_n" "$bin/facetrain" --quiet gsdm \
    --config "$work/joined.toml" --dataset "$work/joined/manifest.csv" --out "$work/joined.bin" \
    2> "$work/train-joined.log"
fi

# 4. Scores on the real held-out 20 %, then on large-pose faces profiled from it.
"$bin/faceeval" ced --quiet --dataset "$dataset" --holdout-fraction 0.8 --seed 7 --box-rule "$rule" \
  --model "real-only=$work/real.bin" --model "real+profiled=$work/joined.bin" \
  --out "$out/real-test" --title "GSDM-SC on the real LFPW held-out 20 % (seed 7, landmark box x1.10)"
if [ ! -f "$work/profiled-test/manifest.csv" ]; then
  timed profile-test 161 "$bin/facesynth" profile --quiet --dataset "$dataset" \
    --config "$root/configs/profile-lfpw-test-45-75.toml" --out "$work/profiled-test" 2> "$work/profile-test.log"
fi
"$bin/faceeval" ced --quiet --dataset "$work/profiled-test" --box-rule "$rule" \
  --model "real-only=$work/real.bin" --model "real+profiled=$work/joined.bin" \
  --out "$out/large-pose-test" \
  --title "GSDM-SC on faces profiled from the held-out 20 % at yaw 45-75 degrees"
# At 45-75 degrees the pupils close up in the image, so inter-pupil errors blow up; the box
# normaliser (sqrt of the landmark box area) stays meaningful there.
"$bin/faceeval" ced --quiet --dataset "$work/profiled-test" --box-rule "$rule" --norm bbox \
  --model "real-only=$work/real.bin" --model "real+profiled=$work/joined.bin" \
  --out "$out/large-pose-test-bbox" \
  --title "GSDM-SC on faces profiled from the held-out 20 % at yaw 45-75 degrees (box-normalised)"
