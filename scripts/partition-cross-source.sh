#!/usr/bin/env bash
# The descent-domain partition trained on one source of faces and tested on another (issue 14,
# docs/landmark-accuracy.md section 10): first-stage yaw-sign accuracy of GSDM-SC (as shipped,
# and with `remove_similarity = false`) against GSDM-PCA, by |yaw| (`faceeval partition
# --min-yaw`), each face with its mirror image.
#
#   bash scripts/partition-cross-source.sh [--out DIR] [--work DIR] [--synth-seeds "1 2 3"]
#
# * synthetic -> real: procedural faces (configs/synth-to-real.toml, 3000 per render seed; also
#   rendered with yaw +-50 and +-75 degrees) train stage-1 models from
#   configs/gsdm-sc-synth-to-real.toml; tested on all 805 LFPW faces (landmark box x1.10 and the
#   project's derived boxes).
# * real -> synthetic: the LFPW seed-7 80 % trains stage-1 models from configs/gsdm-sc-lfpw.toml
#   and configs/gsdm-pca-lfpw.toml (landmark box x1.10); tested on 800 procedural faces (render
#   seed 99, yaw +-20 and +-60 degrees, exact yaw from the sidecars) and, in-source, on the LFPW
#   20 %.
# * 5 points (scripts/five-point.sh): the same, with eye centres, nose tip and mouth corners and
#   the 5-point box x2.0.
# `-sc` models set `remove_similarity = true` (the LFPW configs' setting), `-sc-nosim` false
# (configs/gsdm-sc-synth-to-real.toml's), `-sc-anti` keeps the most correlated canonical pair
# that is antisymmetric under the mirror (`canonical_component`; 5 points only). Stage 1 is the
# only partitioned stage of the shipped configs, and its fit does not depend on the
# later stages, so the models here have one stage. About 10 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out=reports/partition-cross-source
work=${TMPDIR:-/tmp}/facecap-partition-cross-source
synth_seeds="1 2 3"
while [[ $# -gt 0 ]]; do
  case $1 in
    --out) out=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    --synth-seeds) synth_seeds=$2; shift 2 ;;
    *) echo "partition-cross-source.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
lfpw=${FACECAP_DATA:-../shared/data}/lfpw/trainset
[[ -d $lfpw ]] || { echo "partition-cross-source.sh: no LFPW folder at $lfpw" >&2; exit 2; }
cargo build --release --quiet -p facecap-cli --bin facesynth --bin facetrain --bin faceeval
bin=target/release
mkdir -p "$work" "$out"

# A copy of config $1 at $work/$2.toml with top-level keys set ("key=value" ...), one stage,
# written to $work/$2.bin; `path=` and `box_rule=` set the [dataset] keys.
configure() {
  local base=$1 name=$2; shift 2
  local cfg=$work/$name.toml
  cp "$base" "$cfg"
  sed -i "s#^output = .*#output = \"$work/$name.bin\"#; s#^stages = .*#stages = 1#; s#^stage_scales = .*#stage_scales = [1.0]#" "$cfg"
  local kv k v
  for kv in "$@"; do
    k=${kv%%=*}; v=${kv#*=}
    if grep -q "^$k = " "$cfg"; then sed -i "s#^$k = .*#$k = $v#" "$cfg"; else sed -i "1i $k = $v" "$cfg"; fi
  done
  echo "$cfg"
}
train() {
  local cfg
  cfg=$(configure "$@")
  "$bin/facetrain" --quiet gsdm --config "$cfg" > "$work/$2.log" 2>&1 \
    || { echo "training $2 failed:" >&2; tail -5 "$work/$2.log" >&2; exit 1; }
}
# Renders configs/synth-to-real.toml with [dataset]/[pose] keys set to $work/$1.
render() {
  local name=$1; shift
  [[ -f $work/$name/manifest.csv ]] && return
  local cfg=$work/synth-$name.toml kv
  cp configs/synth-to-real.toml "$cfg"
  for kv in "$@"; do sed -i "s#^${kv%%=*} = [^\#]*#${kv%%=*} = ${kv#*=}  #" "$cfg"; done
  "$bin/facesynth" dataset --config "$cfg" --out "$work/$name" > "$work/$name.log" 2>&1
}
partition() {
  local dest=$1; shift
  "$bin/faceeval" partition "$@" --mirror --min-yaw 0,10,20,40 --out "$out/$dest" > /dev/null
  echo "wrote $out/$dest/partition.md"
}

s2r=configs/gsdm-sc-synth-to-real.toml
models=()
# SC, SC without similarity removal and PCA, stage 1, named $1, on the procedural folder $work/$2.
train_procedural() {
  local name=$1 d=$work/$2/trainset
  train $s2r "$name-sc" "path=\"$d\"" remove_similarity=true
  train $s2r "$name-sc-nosim" "path=\"$d\"" remove_similarity=false
  train $s2r "$name-pca" "path=\"$d\"" 'partition="pca"'
  models+=(--model "$work/$name-sc.bin" --model "$work/$name-sc-nosim.bin" --model "$work/$name-pca.bin")
}
for s in $synth_seeds; do
  render "synth-seed$s" "seed=$s"
  train_procedural "synth$s" "synth-seed$s"
done
s1=$(echo "$synth_seeds" | awk '{print $1}')
for y in 50 75; do
  render "synth-yaw$y" "seed=$s1" "yaw=[-$y.0, $y.0]"
  train_procedural "synth-yaw$y" "synth-yaw$y"
done
partition synth-to-lfpw "${models[@]}" --dataset "$lfpw" --box-rule landmark-box-x1.10
partition synth-to-lfpw-derived "${models[@]}" --dataset "$lfpw" --box-rule derived

split='{ fraction = 0.8, seed = 7 }'
box='"landmark-box-x1.10"'
train configs/gsdm-sc-lfpw.toml lfpw-sc "split=$split" "box_rule=$box" remove_similarity=true
train configs/gsdm-sc-lfpw.toml lfpw-sc-nosim "split=$split" "box_rule=$box" remove_similarity=false
train configs/gsdm-pca-lfpw.toml lfpw-pca "split=$split" "box_rule=$box"
real=(--model "$work/lfpw-sc.bin" --model "$work/lfpw-sc-nosim.bin" --model "$work/lfpw-pca.bin")
partition lfpw-to-lfpw "${real[@]}" --dataset "$lfpw" --holdout-fraction 0.8 --seed 7 --box-rule landmark-box-x1.10
for y in 20 60; do
  render "synth-test-yaw$y" seed=99 train=10 test=800 "yaw=[-$y.0, $y.0]"
  partition "lfpw-to-synth-yaw$y" "${real[@]}" --dataset "$work/synth-test-yaw$y/testset"
done

# 5 points: eye centres, nose tip, mouth corners; boxes from the 5-point box x2.0.
bash scripts/five-point.sh "$lfpw" "$work/lfpw5" > /dev/null
bash scripts/five-point.sh --no-sidecars "$work/synth-seed$s1/trainset" "$work/synth5" > /dev/null
box5='"landmark-box-x2.0"'
anti='canonical_component="antisymmetric"'
train $s2r synth5-sc "path=\"$work/synth5\"" "box_rule=$box5" remove_similarity=true
train $s2r synth5-sc-nosim "path=\"$work/synth5\"" "box_rule=$box5" remove_similarity=false
train $s2r synth5-sc-anti "path=\"$work/synth5\"" "box_rule=$box5" remove_similarity=true "$anti"
train $s2r synth5-pca "path=\"$work/synth5\"" "box_rule=$box5" 'partition="pca"'
partition synth-to-lfpw-5pt --model "$work/synth5-sc.bin" --model "$work/synth5-sc-nosim.bin" \
  --model "$work/synth5-sc-anti.bin" --model "$work/synth5-pca.bin" --dataset "$work/lfpw5" \
  --box-rule landmark-box-x2.0
train configs/gsdm-sc-lfpw.toml lfpw5-sc "path=\"$work/lfpw5\"" "split=$split" "box_rule=$box5" remove_similarity=true
train configs/gsdm-sc-lfpw.toml lfpw5-sc-nosim "path=\"$work/lfpw5\"" "split=$split" "box_rule=$box5" remove_similarity=false
train configs/gsdm-sc-lfpw.toml lfpw5-sc-anti "path=\"$work/lfpw5\"" "split=$split" "box_rule=$box5" remove_similarity=true "$anti"
train configs/gsdm-pca-lfpw.toml lfpw5-pca "path=\"$work/lfpw5\"" "split=$split" "box_rule=$box5"
partition lfpw-to-lfpw-5pt --model "$work/lfpw5-sc.bin" --model "$work/lfpw5-sc-nosim.bin" \
  --model "$work/lfpw5-sc-anti.bin" --model "$work/lfpw5-pca.bin" --dataset "$work/lfpw5" --holdout-fraction 0.8 --seed 7 \
  --box-rule landmark-box-x2.0
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')" > "$out/machine.txt"
echo "partition-cross-source.sh: done ($out)"
