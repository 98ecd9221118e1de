#!/usr/bin/env bash
# The tracking benchmark behind reports/track-synth/: on each benchmark video
# (configs/track-video-*.toml), facetrack from the ground-truth boxes, facetrack started and
# re-started by the face detector, and the per-frame baseline (same landmark model, boxes from
# the ground truth, cold fit per frame), all scored by faceeval track.
#   bash scripts/make-benchmark-videos.sh     # renders data/videos/track-video-*
#   bash scripts/bench-track.sh               # trains the model if absent, then the table
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p facecap-cli
B=target/release
if [ ! -f models/gsdm-sc-track.bin ]; then
    [ -d data/synth-track ] || $B/facesynth dataset --config configs/synth-track.toml --out data/synth-track --quiet
    $B/facetrain gsdm --config configs/gsdm-sc-track.toml --quiet
fi
# the detector's boxes mapped to the boxes the model was trained with (learned on its training faces)
[ -f configs/face-box-synth-track.json ] || $B/faceeval detect --dataset data/synth-track --write-mapping configs/face-box-synth-track.json --out reports/face-detect/synth-track
R=reports/track-synth
mkdir -p $R
for v in data/videos/track-video-*; do
    name=$(basename "$v")
    o=out/track-synth/$name
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --boxes-from "$v" --out $o/tracked --overlay-every 50
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --face-box configs/face-box-synth-track.json --out $o/detector
    $B/facetrack --quiet --video "$v" --model models/gsdm-sc-track.bin --boxes-from "$v" --out $o/per-frame --per-frame
    $B/faceeval track --dataset "$v" --pred tracked=$o/tracked --pred tracked-from-detector=$o/detector \
        --pred per-frame=$o/per-frame --out $R/$name --mesh-every 10 > /dev/null
    mkdir -p $R/$name/overlay && cp $o/tracked/overlay/frame_00100.png $o/tracked/overlay/frame_00200.png $R/$name/overlay/ 2>/dev/null || true
    echo "$name done"
done
python3 scripts/track_summary.py $R > $R/summary.md
cat $R/summary.md
