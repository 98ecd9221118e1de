#!/usr/bin/env bash
# Measurement only (never run by tests): SCDM trained on real LFPW faces plus faces profiled from
# them, whose 3D truth (pose, expression, identity) the profiled sidecars carry, against SCDM on
# the real faces alone (targets fitted to the 2D annotations) and GSDM-SC (issue 15,
# reports/synth-to-real/scdm.md).
#
#   scripts/synth-to-real-scdm.sh [--dataset DIR] [--work DIR] [--out DIR]
#
# Training: configs/scdm-lfpw.toml with the landmark box x1.10 and `targets = "auto"` (the truth
# of every profiled face, a fit for every real one) on
#   * the 644 real faces of the seed-7 80/20 split;
#   * those plus 1,920 real-skin views on varied heads at yaw +-20 (configs/profile-lfpw-varied.toml
#     with the template model, the one SCDM's default face model is);
#   * those plus 1,885 profiled views at yaw -75..75 (configs/profile-lfpw.toml);
#   * the 1,920 real-skin views alone.
# Tests: the 161 held-out real faces (faceeval ced), and 310 faces profiled from them at
# |yaw| 45-75 (configs/profile-lfpw-test-45-75.toml) with their 3D truth (faceeval mesh: mesh and
# rotation error). Report: OUT/scdm-real-test/, OUT/scdm-large-pose-mesh/.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
dataset="${FACECAP_DATA:-$root/../shared/data}/lfpw/trainset"
work="$root/runs/synth-to-real-scdm"
out="$root/reports/synth-to-real"
while [ $# -gt 0 ]; do
  case "$1" in
    --dataset) dataset="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    *) echo "synth-to-real-scdm.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
. "$here/release-bins.sh"
release_bins "$root" facesynth facetrain faceeval
dataset="$(cd "$dataset" && pwd)"
mkdir -p "$work" "$out"
cd "$root"

profile() { # NAME CONFIG [SED_EXPRESSION]
  local name="$1" cfg="$2" expr="${3:-}"
  sed -e "$expr" "$cfg" > "$work/$name.toml"
  [ -f "$work/$name/manifest.csv" ] || "$bin/facesynth" profile --quiet --dataset "$dataset" \
    --config "$work/$name.toml" --out "$work/$name" > "$work/$name.log" 2>&1
}
profile skin configs/profile-lfpw-varied.toml 's/^mean_face = .*/mean_face = "template"/'
profile wide configs/profile-lfpw.toml
profile large-pose-test configs/profile-lfpw-test-45-75.toml
# Real training photos (the sources quality.csv lists) joined with profiled views.
for part in skin wide; do
  python3 "$here/join-manifests.py" "$work/real+$part.csv" --real-from "$work/$part" --rows "$work/$part"
done
scdm() { # NAME PATH SPLIT
  sed -e "s#^output = .*#output = \"$work/scdm-$1.bin\"#" -e "s#^path = .*#path = \"$2\"#" \
      -e "s/^split = { fraction = 0.8, seed = 7 }/split = $3/" -e 's/^targets = .*/targets = "auto"/' \
      -e 's/^mirror = false/mirror = false\nbox_rule = "landmark-box-x1.10"/' configs/scdm-lfpw.toml > "$work/scdm-$1.toml"
  [ -f "$work/scdm-$1.bin" ] || /usr/bin/time -f "%e s, %M KB peak" -o "$work/scdm-$1.time" \
    "$bin/facetrain" scdm --config "$work/scdm-$1.toml" > "$work/scdm-$1.log" 2>&1
}
scdm real "$dataset" '{ fraction = 0.8, seed = 7 }'
scdm real+skin "$work/real+skin.csv" '"all"'
scdm real+wide "$work/real+wide.csv" '"all"'
scdm skin "$work/skin/trainset" '"all"'
sed -e "s#^output = .*#output = \"$work/gsdm-sc-real.bin\"#" -e "s#^path = .*#path = \"$dataset\"#" \
    -e 's/^split = "all"/split = { fraction = 0.8, seed = 7 }/' -e 's/^annotation_dx = 0.0/annotation_dx = 0.87/' \
    -e 's/^lambda = .*/lambda = "auto"/' -e 's/^remove_similarity = .*/remove_similarity = true/' \
    configs/gsdm-sc-synth-to-real.toml > "$work/gsdm-sc-real.toml"
[ -f "$work/gsdm-sc-real.bin" ] || "$bin/facetrain" --quiet gsdm --config "$work/gsdm-sc-real.toml" > "$work/gsdm-sc-real.log" 2>&1

"$bin/faceeval" ced --quiet --dataset "$dataset" --holdout-fraction 0.8 --seed 7 --box-rule landmark-box-x1.10 \
  --model "GSDM-SC real 80 %=$work/gsdm-sc-real.bin" \
  --model "SCDM real 80 % (fitted targets)=$work/scdm-real.bin" \
  --model "SCDM real 80 % + 1920 real-skin views yaw +-20 (their truth)=$work/scdm-real+skin.bin" \
  --model "SCDM real 80 % + profiled yaw -75..75 (their truth)=$work/scdm-real+wide.bin" \
  --model "SCDM 1920 real-skin views only=$work/scdm-skin.bin" \
  --out "$out/scdm-real-test" --title "SCDM trained on real + profiled faces: real LFPW held-out 20 % (seed 7, landmark box x1.10)"
"$bin/faceeval" mesh --dataset "$work/large-pose-test" --box-rule landmark-box-x1.10 \
  --scdm "$work/scdm-real.bin" --scdm "$work/scdm-real+skin.bin" --scdm "$work/scdm-real+wide.bin" \
  --model "$work/gsdm-sc-real.bin" --out "$out/scdm-large-pose-mesh"
echo "report: $out/scdm-real-test/summary.md, $out/scdm-large-pose-mesh/"
