#!/usr/bin/env bash
# Benchmark only (never run by tests): facecap's cascades against dlib's ERT shape predictor,
# trained and tested in one run on the same seeded split of one folder and the same face boxes.
#
#   scripts/bench-dlib.sh [--box-rule RULE] [--dataset DIR] [--fraction F] [--seed S]
#                         [--threads N] [--rounds R] [--out DIR] CONFIG.toml [CONFIG.toml ...]
#
#   --box-rule  `derived` (the project's jittered square, the default) or `landmark-box-x1.10`
#               (the tight landmark box x1.10 about its centre: the box the published baselines
#               are given). The same boxes train and test every method.
#   --threads   training threads of every method (facecap's rayon pool, dlib's num_threads);
#               detection is always timed on one thread.
#   --rounds    timing rounds after all training (default 3): each round times every facecap
#               model (`facetrain predict`) and dlib on the held-out faces in turn, one thread;
#               the table gives each method's median over the rounds, timing.csv every round.
#               On a shared machine one pass per method, at different times, is not a
#               comparison; interleaved rounds are. 0 keeps the single pass after training.
#   --test-mirror also scores and times every facecap model with test-time mirroring
#               (`facetrain predict --test-mirror`: the cascade on the face and its mirror
#               image, shapes averaged), as a row `NAME+mirror` beside the plain one.
#   --out       report folder (default: a temporary folder, removed at the end).
#
# For each facecap config: `facetrain` trains it on the training share (its `dataset.box_rule`
# replaced by --box-rule, its split replaced by F/S), timed with /usr/bin/time for wall time and
# peak memory; `facetrain predict` runs it on the held-out share on one thread. Then
# scripts/dlib_ert.py trains dlib on the same faces and boxes (faces.csv from predict) and writes
# its predictions as .pts, `faceeval ced` scores every method on the held-out share (table and
# CED plot), and scripts/dlib_ert.py --table joins the scores with the run facts into
# table.md / table.csv.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"

box_rule="derived"
dataset="${FACECAP_DATA:-$root/../shared/data}/lfpw/trainset"
fraction="0.8"
seed="7"
threads="1"
rounds="3"
out=""
test_mirror=0
configs=()
while [ $# -gt 0 ]; do
  case "$1" in
    --box-rule) box_rule="$2"; shift 2 ;;
    --dataset) dataset="$2"; shift 2 ;;
    --fraction) fraction="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --test-mirror) test_mirror=1; shift ;;
    -h|--help) sed -n '2,29p' "$0"; exit 0 ;;
    -*) echo "bench-dlib.sh: unknown option $1" >&2; exit 2 ;;
    *) configs+=("$1"); shift ;;
  esac
done
[[ "$rounds" =~ ^[0-9]+$ ]] || { echo "bench-dlib.sh: --rounds takes a whole number, got '$rounds'" >&2; exit 2; }
[ ${#configs[@]} -gt 0 ] || { echo "usage: bench-dlib.sh [options] CONFIG.toml [...] (see --help)" >&2; exit 2; }

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
[ -n "$out" ] || out="$work/report"
mkdir -p "$out"

venv="$here/.venv"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet dlib-bin numpy
fi

facetrain="${FACETRAIN:-$root/target/release/facetrain}"
faceeval="${FACEEVAL:-$root/target/release/faceeval}"
if [ ! -x "$facetrain" ] || [ ! -x "$faceeval" ]; then
  (cd "$root" && cargo build --release -p facecap-cli --bin facetrain --bin faceeval)
fi
timer=()
[ -x /usr/bin/time ] && timer=(/usr/bin/time -f "%e %M" -o)

preds=()
facts="$out/facts.csv"
echo "method,config,train_s,peak_mb,threads,model_mb,ms_per_face" > "$facts"
for cfg in "${configs[@]}"; do
  name="$(basename "$cfg" .toml)"
  # The config with this run's box rule and split (any own `box_rule` / `split` line dropped).
  awk -v rule="$box_rule" -v f="$fraction" -v s="$seed" '
    /^[[:space:]]*(box_rule|split)[[:space:]]*=/ { next }
    { print }
    /^\[dataset\]/ { printf "box_rule = \"%s\"\nsplit = { fraction = %s, seed = %s }\n", rule, f, s }
  ' "$cfg" > "$work/$name.toml"
  kind=gsdm
  grep -Eq '^partition[[:space:]]*=[[:space:]]*"none"' "$cfg" && kind=sdm
  model="$work/$name.bin"
  echo "== $name: training ($threads threads, box rule $box_rule)" >&2
  if [ ${#timer[@]} -gt 0 ]; then
    RAYON_NUM_THREADS="$threads" "${timer[@]}" "$work/$name.time" "$facetrain" --quiet "$kind" \
      --config "$work/$name.toml" --dataset "$dataset" --out "$model" 2> "$out/train-$name.log"
    read -r train_s peak_kb < "$work/$name.time"
  else
    t0=$(date +%s.%N)
    RAYON_NUM_THREADS="$threads" "$facetrain" --quiet "$kind" --config "$work/$name.toml" \
      --dataset "$dataset" --out "$model" 2> "$out/train-$name.log"
    train_s=$(echo "$(date +%s.%N) - $t0" | bc); peak_kb=0
  fi
  RAYON_NUM_THREADS=1 "$facetrain" --quiet predict --model "$model" --dataset "$dataset" \
    --holdout-fraction "$fraction" --seed "$seed" --box-rule "$box_rule" --out "$work/pred-$name" \
    | tee "$work/predict-$name.log" >&2
  ms=$(sed -n 's/.*median \([0-9.]*\) ms per face.*/\1/p' "$work/predict-$name.log")
  size=$(stat -c %s "$model")
  echo "$name,$cfg,$train_s,$((peak_kb / 1024)),$threads,$(echo "scale=2; $size / 1000000" | bc),$ms" >> "$facts"
  preds+=(--pred "$name=$work/pred-$name")
  faces="$work/pred-$name/faces.csv"
  if [ "$test_mirror" = 1 ]; then
    RAYON_NUM_THREADS=1 "$facetrain" --quiet predict --model "$model" --dataset "$dataset" --test-mirror \
      --holdout-fraction "$fraction" --seed "$seed" --box-rule "$box_rule" --out "$work/pred-$name+mirror" \
      | tee "$work/predict-$name+mirror.log" >&2
    ms=$(sed -n 's/.*median \([0-9.]*\) ms per face.*/\1/p' "$work/predict-$name+mirror.log")
    echo "$name+mirror,$cfg,$train_s,$((peak_kb / 1024)),$threads,$(echo "scale=2; $size / 1000000" | bc),$ms" >> "$facts"
    preds+=(--pred "$name+mirror=$work/pred-$name+mirror")
  fi
done

echo "== dlib ERT: training ($threads threads, box rule $box_rule)" >&2
"$venv/bin/python" "$here/dlib_ert.py" --faces "$faces" --threads "$threads" \
  --out "$work/pred-dlib" --facts "$facts" --keep-model "$work/dlib_ert.dat" >&2
preds+=(--pred "dlib-ERT=$work/pred-dlib")

timing="$out/timing.csv"
echo "round,method,ms_per_face" > "$timing"
for r in $(seq 1 "$rounds"); do
  echo "== timing round $r of $rounds (1 thread)" >&2
  for cfg in "${configs[@]}"; do
    name="$(basename "$cfg" .toml)"
    ms=$(RAYON_NUM_THREADS=1 "$facetrain" --quiet predict --model "$work/$name.bin" --dataset "$dataset" \
      --holdout-fraction "$fraction" --seed "$seed" --box-rule "$box_rule" --out "$work/time-$name" \
      | sed -n 's/.*median \([0-9.]*\) ms per face.*/\1/p')
    echo "$r,$name,$ms" >> "$timing"
    if [ "$test_mirror" = 1 ]; then
      ms=$(RAYON_NUM_THREADS=1 "$facetrain" --quiet predict --model "$work/$name.bin" --dataset "$dataset" \
        --test-mirror --holdout-fraction "$fraction" --seed "$seed" --box-rule "$box_rule" \
        --out "$work/time-$name+mirror" | sed -n 's/.*median \([0-9.]*\) ms per face.*/\1/p')
      echo "$r,$name+mirror,$ms" >> "$timing"
    fi
  done
  ms=$("$venv/bin/python" "$here/dlib_ert.py" --time "$work/dlib_ert.dat" --faces "$faces" \
    --out "$work" --facts "$facts")
  echo "$r,dlib-ERT,$ms" >> "$timing"
done
[ "$rounds" -gt 0 ] || { rm -f "$timing"; timing=""; }

"$faceeval" ced --quiet --dataset "$dataset" --holdout-fraction "$fraction" --seed "$seed" \
  --box-rule "$box_rule" "${preds[@]}" --out "$out" \
  --title "facecap against dlib ERT: LFPW $fraction/$seed split, box rule $box_rule" >&2
"$venv/bin/python" "$here/dlib_ert.py" --table --facts "$facts" --scores "$out" \
  --box-rule "$box_rule" --out "$out" ${timing:+--timing "$timing"}
