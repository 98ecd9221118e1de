#!/usr/bin/env bash
# Benchmark only (never run by tests): GSDM-SC training time and peak memory against the
# training-set size, on the 300W-LP-sized synthetic set (61,225 faces, mirrored, 10 perturbations
# each: 1.22 M training samples at full size).
#
#   scripts/train-scale.sh [--sizes "1000 10000 61225"] [--threads N] [--out DIR]
#
# Renders data/synth-scale (configs/synth-scale.toml, about 15 min and 6 GB) unless it exists,
# trains configs/gsdm-sc-scale.toml on a seeded share of it per size (its `split` rewritten to
# { fraction = size / 61225 }; the full size takes "all"), timing each run with /usr/bin/time
# (wall time, peak resident memory), and writes DIR/scale.csv, DIR/time.png, DIR/memory.png and
# the training logs (default DIR: reports/train-scale).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"
sizes="1000 10000 61225"
threads=""
out="reports/train-scale"
while [ $# -gt 0 ]; do
  case "$1" in
    --sizes) sizes="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n 2,12p "$0"; exit 0 ;;
    *) echo "train-scale.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -x /usr/bin/time ] || { echo "train-scale.sh: needs /usr/bin/time (GNU time) for the peak memory" >&2; exit 2; }
total=61225
# Checked before any build or rendering.
for n in $sizes; do
  [[ "$n" =~ ^[0-9]+$ ]] && [ "$n" -ge 100 ] && [ "$n" -le "$total" ] \
    || { echo "train-scale.sh: sizes must be whole numbers in 100..=$total, got '$n'" >&2; exit 2; }
done
data="data/synth-scale"
cargo build --release -p facecap-cli >&2
cargo build --release -p facecap --example scale_plot >&2
bin="target/release"
if [ ! -f "$data/manifest.csv" ]; then
  "$bin/facesynth" dataset --config configs/synth-scale.toml --out "$data" >&2
fi
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
csv="$work/scale.csv"
echo "faces,samples,threads,train_s,peak_mb" > "$csv"
for n in $sizes; do
  if [ "$n" -eq "$total" ]; then
    split='split = "all"'
  else
    split="split = { fraction = $(awk -v n="$n" -v t="$total" 'BEGIN { printf "%.6f", n / t }'), seed = 7 }"
  fi
  cfg="$work/scale-$n.toml"
  sed "s|^split = .*|$split|" configs/gsdm-sc-scale.toml > "$cfg"
  echo "== $n faces: $split" >&2
  env ${threads:+RAYON_NUM_THREADS=$threads} /usr/bin/time -f '%e %M' -o "$work/time-$n" \
    "$bin/facetrain" gsdm --config "$cfg" --out "$work/model-$n.bin" 2> "$out/train-$n.log"
  read -r secs peak_kb < "$work/time-$n"
  # The log's first line counts the faces the share really holds (mirrors included).
  faces=$(sed -n 's/^\([0-9]*\) training faces (\([0-9]*\) images.*/\2/p' "$out/train-$n.log" | head -1)
  per=$(sed -n 's/.*; \([0-9]*\) perturbations each.*/\1/p' "$out/train-$n.log" | head -1)
  samples=$(( $(sed -n 's/^\([0-9]*\) training faces.*/\1/p' "$out/train-$n.log" | head -1) * per ))
  used=${threads:-$(nproc)}
  echo "$faces,$samples,$used,$secs,$((peak_kb / 1024))" >> "$csv"
  tail -1 "$out/train-$n.log" >&2
done
mv "$csv" "$out/scale.csv.tmp" && mv "$out/scale.csv.tmp" "$out/scale.csv"
"$bin/examples/scale_plot" "$out/scale.csv" "$out"
column -s, -t "$out/scale.csv"
