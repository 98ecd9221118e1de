#!/usr/bin/env bash
# The depth benchmark (benches/depth.rs: one 600x800 map, 64 levels, 100 primal-dual
# iterations) on the GPU and on the CPU in one run, for a machine with a real GPU (Vulkan).
# Prints both sets of medians. Without a GPU, wgpu may pick Mesa's lavapipe (CPU Vulkan):
# those GPU numbers are for correctness only.
#   bash scripts/gpu-bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --features gpu --benches
# The kernels must agree with their CPU twins on this device before its timings mean anything.
FACECAP_REQUIRE_GPU=1 cargo test --release --features gpu --test depth_gpu
cargo bench --features gpu --bench depth 2>&1 | tee /tmp/facecap-depth-bench.txt |
    grep -E "GPU adapter|no wgpu adapter|^depth_600x800|time:" || true
