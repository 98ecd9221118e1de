#!/usr/bin/env bash
# The dense-tracking benchmark behind reports/dense-synth/: on each benchmark video
# (configs/track-video-*.toml), facetrack landmark-only, --dense --dense-iterations 1 and 2, and 2 with
# the occlusion test (configs/dense-occlusion.toml; all
# from the ground-truth boxes at the start and after a loss), scored by faceeval track (NME,
# mesh, expression change) and examples/dense_scores.rs (occlusion precision / recall against
# masks/, texture error).
#   bash scripts/make-benchmark-videos.sh    # data/videos/track-video-*
#   bash scripts/bench-dense.sh [track-video-1 ...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p facecap-cli --bin facetrack --bin faceeval
cargo build --release -p facecap --example dense_scores
B=target/release
[ -f models/gsdm-sc-track.bin ] || { echo "models/gsdm-sc-track.bin: see scripts/bench-track.sh" >&2; exit 1; }
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(track-video-1 track-video-2 track-video-3 track-video-4 track-video-5)
R=reports/dense-synth
mkdir -p $R
for name in "${names[@]}"; do
    v=data/videos/$name
    o=out/dense-synth/$name
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --boxes-from "$v" --out $o/landmarks
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --boxes-from "$v" --out $o/dense-1 --dense --dense-iterations 1
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --boxes-from "$v" --out $o/dense-2 --dense --dense-iterations 2
    # The occlusion test (off by default) measured on its own row.
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --boxes-from "$v" --out $o/dense-2-occlusion \
        --dense --dense-iterations 2 --dense-config configs/dense-occlusion.toml
    $B/faceeval track --dataset "$v" --pred landmarks=$o/landmarks --pred dense-1=$o/dense-1 \
        --pred dense-2=$o/dense-2 --pred dense-2-occlusion=$o/dense-2-occlusion --out $R/$name > /dev/null
    $B/examples/dense_scores "$v" landmarks=$o/landmarks dense-1=$o/dense-1 dense-2=$o/dense-2 \
        dense-2-occlusion=$o/dense-2-occlusion > $R/$name/dense_scores.json
    cp $o/dense-2/dense/summary.json $R/$name/dense_summary.json
    cp $o/dense-2/dense/texture.png $R/$name/texture.png
    echo "$name done"
done
python3 scripts/dense_summary.py $R > $R/summary.md
cat $R/summary.md
