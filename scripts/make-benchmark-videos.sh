#!/usr/bin/env bash
# Renders the benchmark videos (configs/track-video-*.toml: 640x360, 300 frames;
# configs/depth-video-*.toml: 600x800, 120 frames) into data/videos/<name>, and a contact sheet
# of every 30th frame of each into reports/videos/<name>.png. Release binaries.
#   bash scripts/make-benchmark-videos.sh            # all of them
#   bash scripts/make-benchmark-videos.sh track-video-5   # just these
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p facecap-cli --bin facesynth
B=target/release/facesynth
names=("$@")
if [ ${#names[@]} -eq 0 ]; then
    names=()
    for c in configs/track-video-*.toml configs/depth-video-*.toml; do
        names+=("$(basename "$c" .toml)")
    done
fi
mkdir -p data/videos reports/videos
for name in "${names[@]}"; do
    cfg="configs/$name.toml"
    [ -f "$cfg" ] || { echo "no such config: $cfg" >&2; exit 1; }
    out="data/videos/$name"
    rm -rf "$out"
    start=$(date +%s.%N)
    "$B" video --config "$cfg" --out "$out" --quiet
    end=$(date +%s.%N)
    frames=$(ls "$out"/frame_*.png | wc -l)
    echo "$name: $frames frames in $(echo "$end - $start" | bc) s"
    # One tile per 30 frames (10 for 300 frames, 4 for 120).
    "$B" sheet --dataset "$out" --out "reports/videos/$name.png" --n $(( (frames + 29) / 30 )) --cols 5 --cell 320
done
