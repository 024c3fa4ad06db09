#!/usr/bin/env bash
# CUDA figures on a machine with an NVIDIA GPU and torch 2.11.0 at /opt/torch/.venv: training
# iterations/s of RPM-2S (w=64) and CPM-2S at batch 10, 444×368 (the training loop on 200
# rendered samples), then the FPS of Table I. Builds
# nothing there: on the build machine run
#   cargo build --release --features train
# and carry the binary (target/release/dihgen, or set DIHGEN=path). The binary's baked-in rpath
# points at the build machine's libtorch; here it links against the same torch 2.11.0 wheel's
# libraries through LD_LIBRARY_PATH. A few minutes in all.
set -euo pipefail
cd "$(dirname "$0")/.."
torch_lib=${TORCH_LIB:-/opt/torch/.venv/lib/python3.12/site-packages/torch/lib}
dihgen=${DIHGEN:-${CARGO_TARGET_DIR:-target}/release/dihgen}
[ -x "$dihgen" ] || { echo "gpu-check: no binary at $dihgen (build it with --release --features train)" >&2; exit 1; }
[ -f "$torch_lib/libtorch_cuda.so" ] || { echo "gpu-check: no CUDA libtorch at $torch_lib" >&2; exit 1; }
export LD_LIBRARY_PATH="$torch_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
# Fail early (and clearly) when the binary does not resolve its libraries here.
ldd "$dihgen" | grep -E "not found" && { echo "gpu-check: unresolved libraries" >&2; exit 1; }
ldd "$dihgen" | grep -E "libtorch_cuda|libc10_cuda" || echo "gpu-check: warning: binary not linked to libtorch_cuda" >&2
# The training loop as `dihgen train` runs it (loader, data path, step) on a small rendered set.
data=$(mktemp -d)
trap 'rm -rf "$data"' EXIT
"$dihgen" render --out "$data" --count 200 --renderer cpu --no-progress
"$dihgen" bench train --data "$data" --arch rpm --stages 2 --width 64 --batch 10 --timed 20 --device cuda
"$dihgen" bench train --data "$data" --arch cpm --stages 2 --batch 10 --timed 20 --device cuda

# FPS of Table I on CUDA (the paper's protocol: forward pass only, median over 2,000 frames at
# 444×368, batch 1, after 20 warm-up passes) for RPM-1S/2S/3S (w=64) and CPM-1S/2S, randomly
# initialised. FRAMES overrides the frame count.
frames=${FRAMES:-2000}
for model in "rpm 1 64" "rpm 2 64" "rpm 3 64" "cpm 1 64" "cpm 2 64"; do
  set -- $model
  "$dihgen" bench fps --arch "$1" --stages "$2" --width "$3" --device cuda --frames "$frames" --warmup 20
done
