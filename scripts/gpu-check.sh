#!/usr/bin/env bash
# CUDA figures on a machine with an NVIDIA GPU and torch 2.11.0 at /opt/torch/.venv: training
# iterations/s of RPM-2S (w=64) and CPM-2S at batch 10, 444×368, and single-frame forward speed
# (median over 500 frames, FPS, network only). Builds nothing there: on the build machine run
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
"$dihgen" bench train --arch rpm --stages 2 --width 64 --batch 10 --timed 20 --fps-frames 500 --device cuda
"$dihgen" bench train --arch cpm --stages 2 --batch 10 --timed 20 --fps-frames 500 --device cuda
