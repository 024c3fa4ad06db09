#!/usr/bin/env bash
# On a machine with an NVIDIA GPU and torch 2.11.0 at /opt/torch/.venv: iterations/s of RPM-2S
# (w=64) and CPM-2S at batch 10, 444×368, on CUDA. Builds nothing: run
#   cargo build --release --features train --example bench_train
# here first and carry target/release/examples/bench_train (or set BENCH=path).
set -euo pipefail
cd "$(dirname "$0")/.."
torch_lib=${TORCH_LIB:-/opt/torch/.venv/lib/python3.12/site-packages/torch/lib}
bench=${BENCH:-${CARGO_TARGET_DIR:-target}/release/examples/bench_train}
[ -x "$bench" ] || { echo "gpu-check: no binary at $bench (build it with --features train)" >&2; exit 1; }
[ -f "$torch_lib/libtorch_cuda.so" ] || { echo "gpu-check: no libtorch at $torch_lib" >&2; exit 1; }
export LD_LIBRARY_PATH="$torch_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
"$bench" --arch rpm --stages 2 --width 64 --batch 10 --iterations 20 --device cuda
"$bench" --arch cpm --stages 2 --batch 10 --iterations 20 --device cuda

# FPS of Table I on CUDA (the paper's protocol: forward pass only, median over 2,000 frames at
# 444×368, batch 1, after 20 warm-up passes) for RPM-1S/2S/3S (w=64) and CPM-1S/2S, randomly
# initialised. Needs a dihgen binary built with `cargo build --release --features train`
# (carry target/release/dihgen, or set DIHGEN=path). FRAMES overrides the frame count.
dihgen=${DIHGEN:-${CARGO_TARGET_DIR:-target}/release/dihgen}
[ -x "$dihgen" ] || { echo "gpu-check: no dihgen binary at $dihgen (build it with --features train)" >&2; exit 1; }
frames=${FRAMES:-2000}
for model in "rpm 1 64" "rpm 2 64" "rpm 3 64" "cpm 1 64" "cpm 2 64"; do
  set -- $model
  "$dihgen" bench fps --arch "$1" --stages "$2" --width "$3" --device cuda --frames "$frames" --warmup 20
done
